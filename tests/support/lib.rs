//! Helpers shared by the end-to-end tests.
use std::path::PathBuf;

/// `../shared/data` beside the repository (or `$COSEG_SHARED_DATA`), when present. Tests
/// that need it print why they skip instead of failing on a machine without it.
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os("COSEG_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let path = root.join(sub);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("skipping: {} is not here (set COSEG_SHARED_DATA)", path.display());
        None
    }
}

/// The workspace root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}
