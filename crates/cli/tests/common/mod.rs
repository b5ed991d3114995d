//! Helpers shared by the CLI's integration tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // each test binary uses some of these

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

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

/// Copies the folder `from` to `to`, every file below it.
pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let path = entry.unwrap().path();
        let target = to.join(path.file_name().unwrap());
        if path.is_dir() { copy_tree(&path, &target) } else { std::fs::copy(&path, &target).map(|_| ()).unwrap() }
    }
}

/// Runs the built `coseg` binary.
pub fn coseg(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_coseg"))
        .args(args)
        // The binary must find libtorch by itself (rpath), in a shell with nothing set.
        .env_remove("LD_LIBRARY_PATH")
        .env_remove("LIBTORCH")
        .output()
        .expect("coseg binary runs")
}

/// Runs `coseg`, failing the test (with its stderr) unless it succeeds.
fn succeeded(args: &[&str]) -> Output {
    let out = coseg(args);
    assert!(out.status.success(), "coseg {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    out
}

pub fn ok(args: &[&str]) -> String {
    String::from_utf8_lossy(&succeeded(args).stdout).into_owned()
}

/// Runs `coseg` and returns its stdout then its stderr (a job's stage lines are on stderr).
pub fn ok_with_log(args: &[&str]) -> String {
    let out = succeeded(args);
    format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr))
}

/// A tiny whole job on `shapes` synthetic chairs (256 points, prior-tiny, 2 epochs, chains
/// of 5 overlapping by 2) writing to `out`; `tail` is appended after its `[batches]` lines.
pub fn tiny_job_text(out: &Path, shapes: usize, tail: &str) -> String {
    let repo = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    format!(
        r#"
name = "tiny"
out = "{out}"
[synth]
categories = ["chair"]
shapes = {shapes}
[input]
format = "coseg"
path = "{{out}}/raw/coseg"
points = 256
[prior]
format = "components"
path = "{{out}}/raw/components/{{category}}"
config = "{repo}/crates/prior/tests/fixtures/prior-tiny.toml"
epochs = 1
[cosegment]
config = "{repo}/configs/coseg-fast.toml"
k = 3
epochs = 2
[batches]
strategy = "chain"
size = 5
overlap = 2
{tail}
"#,
        out = out.display()
    )
}

/// Synthetic chairs `from..to` of the built-in generator, in the COSEG layout a tiny job
/// ingests (`<dir>/add/chair/{shapes,gt}`), for `coseg run --add`; returns the `add` folder.
pub fn synth_chairs_from(dir: &Path, from: usize, to: usize) -> PathBuf {
    let extra = dir.join("extra");
    ok(&["synth", "--out", extra.to_str().unwrap(), "--categories", "chair", "--shapes", &to.to_string()]);
    let add = dir.join("add/chair");
    for sub in ["shapes", "gt"] {
        std::fs::create_dir_all(add.join(sub)).unwrap();
        for entry in std::fs::read_dir(extra.join("coseg/chair").join(sub)).unwrap() {
            let path = entry.unwrap().path();
            let id: usize = path.file_stem().unwrap().to_str().unwrap().parse().unwrap();
            if id >= from {
                std::fs::copy(&path, add.join(sub).join(path.file_name().unwrap())).unwrap();
            }
        }
    }
    dir.join("add")
}
