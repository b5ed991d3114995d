//! `coseg run` end to end on a tiny job: every stage, the summary, a rerun that reuses every
//! finished batch, and a job killed mid-way (SIGKILL) that resumes to the same final labels.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{coseg, ok, walk};
use std::path::Path;

fn job(dir: &Path) -> std::path::PathBuf {
    let repo = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let text = format!(
        r#"
name = "tiny"
out = "{out}"
[synth]
categories = ["chair"]
shapes = 10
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
"#,
        out = dir.join("job").display()
    );
    let file = dir.join("tiny.toml");
    std::fs::write(&file, text).unwrap();
    file
}

/// The stitched labels, shape by shape (the shapes table names the job's own folder, so
/// files differ between output locations; labels must not).
fn final_labels(out: &Path) -> Vec<(String, Vec<i32>)> {
    let at = coseg_store::Location::parse(out.join("final/chair").to_str().unwrap()).unwrap();
    let ds = coseg_store::Dataset::open(&at).unwrap();
    ds.read_segmentations("chair").unwrap().into_iter().map(|s| (s.shape_id, s.point_labels)).collect()
}

#[test]
fn a_job_runs_reuses_its_batches_and_resumes_after_a_kill() {
    let dir = tempfile::tempdir().unwrap();
    let file = job(dir.path());
    let text = ok(&["run", file.to_str().unwrap()]);
    assert!(text.contains("| chair | 10 | 3 (0) |"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("job/summary.json")).unwrap()).unwrap();
    let chair = &summary["categories"][0];
    assert!(chair["ri_error"].as_f64().is_some() && chair["consistency"].as_f64().is_some(), "{summary}");
    let stitch: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("job/final/chair/stitch.json")).unwrap()).unwrap();
    assert_eq!(stitch["overlaps"].as_array().unwrap().len(), 2, "a chain of 3 batches has 2 overlaps");
    let first = final_labels(&dir.path().join("job"));

    // A rerun recomputes no batch and gives the same labels.
    let again = ok(&["run", file.to_str().unwrap()]);
    assert!(again.contains("| chair | 10 | 3 (3) |"), "{again}");
    assert_eq!(final_labels(&dir.path().join("job")), first);

    // --out elsewhere, killed once its first batch is written, then rerun: it resumes.
    let other = dir.path().join("other");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_coseg"))
        .args(["run", file.to_str().unwrap(), "--out", other.to_str().unwrap()])
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    while !walk(&other.join("batches")).iter().any(|p| p.ends_with("cosegment.json")) {
        assert!(std::time::Instant::now() < deadline, "no batch finished in time");
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let _ = child.kill();
    let _ = child.wait();
    let resumed = ok(&["run", file.to_str().unwrap(), "--out", other.to_str().unwrap()]);
    let reused: usize = resumed
        .lines()
        .find(|l| l.starts_with("| chair"))
        .unwrap()
        .split('(')
        .nth(1)
        .unwrap()
        .split(')')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!(reused >= 1, "{resumed}");
    assert_eq!(final_labels(&other), first, "resumed run equals the uninterrupted one");

    // A plan that cannot be stitched is refused before any batch runs.
    let bad = std::fs::read_to_string(&file).unwrap().replace("overlap = 2", "overlap = 5");
    std::fs::write(dir.path().join("bad.toml"), bad).unwrap();
    let out = coseg(&["run", dir.path().join("bad.toml").to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("overlap < size"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
