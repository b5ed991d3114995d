//! Helpers shared by the end-to-end tests.
use std::path::PathBuf;

/// `../shared/data` beside the repository (or `$COSEG_SHARED_DATA`), when present. Tests
/// that need it print why they skip instead of failing on a machine without it, except
/// under `CI=true`, where CI promises the data: there a missing folder fails the test
/// rather than letting it pass without checking anything.
#[allow(clippy::panic)] // a test helper: failing the test is what it is for
pub fn shared_data(sub: &str) -> Option<PathBuf> {
    let root = std::env::var_os("COSEG_SHARED_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"));
    let path = root.join(sub);
    if path.exists() {
        Some(path)
    } else if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("{} is not here, and CI=true promises ../shared/data (set COSEG_SHARED_DATA)", path.display());
    } else {
        eprintln!("skipping: {} is not here (set COSEG_SHARED_DATA)", path.display());
        None
    }
}

/// The workspace root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}
