//! Helpers shared by the CLI's integration tests.
#![allow(dead_code, clippy::unwrap_used)] // each test binary uses some of these

use std::path::{Path, PathBuf};

/// Every file below `dir` (none when it does not exist).
pub fn walk(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    entries
        .flat_map(|e| {
            let p = e.unwrap().path();
            if p.is_dir() { walk(&p) } else { vec![p] }
        })
        .collect()
}
