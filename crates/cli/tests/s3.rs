//! Ingest to and from a real S3 server (s3s-fs) on loopback, started by the test.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test

mod common;
use common::walk;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

struct S3Server {
    child: Child,
    port: u16,
    root: tempfile::TempDir,
}

impl Drop for S3Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn s3s_fs() -> Option<PathBuf> {
    let mut candidates: Vec<PathBuf> = std::env::var_os("COSEG_S3S_FS").map(PathBuf::from).into_iter().collect();
    if let Some(home) = std::env::var_os("HOME") {
        candidates.push(Path::new(&home).join(".cache/coseg/tools/bin/s3s-fs"));
        candidates.push(Path::new(&home).join(".cargo/bin/s3s-fs"));
    }
    let found = candidates.into_iter().find(|p| p.is_file());
    if found.is_none() {
        // scripts/test.sh installs it; only a developer machine may lack it.
        assert!(std::env::var_os("CI").is_none(), "s3s-fs is missing in CI");
        eprintln!("skipping S3 test: s3s-fs not installed (cargo install s3s-fs@0.14.1 --features binary --locked)");
    }
    found
}

fn start_server(binary: &Path) -> S3Server {
    let port = TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let root = tempfile::tempdir().unwrap();
    std::fs::create_dir(root.path().join("bucket")).unwrap();
    let child = Command::new(binary)
        .args([
            "--host",
            "127.0.0.1",
            "--port",
            &port.to_string(),
            "--access-key",
            "test",
            "--secret-key",
            "testsecret",
        ])
        .arg(root.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(Instant::now() < deadline, "s3s-fs did not start on port {port}");
        std::thread::sleep(Duration::from_millis(50));
    }
    S3Server { child, port, root }
}

/// `command` with the S3 client's settings for `server` (it reads them from the environment).
fn with_server_env<'a>(command: &'a mut Command, server: &S3Server) -> &'a mut Command {
    command
        .env("AWS_ENDPOINT", format!("http://127.0.0.1:{}", server.port))
        .env("AWS_ALLOW_HTTP", "true")
        .env("AWS_ACCESS_KEY_ID", "test")
        .env("AWS_SECRET_ACCESS_KEY", "testsecret")
        .env("AWS_REGION", "us-east-1")
}

fn coseg(server: &S3Server, args: &[&str]) -> Output {
    with_server_env(Command::new(env!("CARGO_BIN_EXE_coseg")).args(args), server).output().unwrap()
}

fn ok(server: &S3Server, args: &[&str]) -> String {
    let out = coseg(server, args);
    assert!(out.status.success(), "coseg {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn ingest_writes_to_and_reads_from_s3() {
    let Some(binary) = s3s_fs() else { return };
    let server = start_server(&binary);
    let work = tempfile::tempdir().unwrap();
    let raw = work.path().join("raw");
    ok(&server, &["synth", "--out", raw.to_str().unwrap(), "--categories", "chair", "--shapes", "4"]);

    // Write: local collection → s3://bucket/ds.
    let summary = ok(
        &server,
        &[
            "ingest",
            "--format",
            "coseg",
            raw.join("coseg").to_str().unwrap(),
            "--out",
            "s3://bucket/ds",
            "--points",
            "256",
        ],
    );
    assert!(summary.contains("4 shapes"), "{summary}");
    let on_server = server.root.path().join("bucket/ds");
    let dataset =
        coseg_store::Dataset::open(&coseg_store::Location::parse(on_server.to_str().unwrap()).unwrap()).unwrap();
    let via_s3 = dataset.read_shapes("chair").unwrap();
    assert_eq!(via_s3.len(), 4);
    // No staged object is left (s3s-fs may keep the emptied folder on its disk).
    let staged = walk(&on_server.join("_staging"));
    assert!(staged.is_empty(), "{staged:?}");

    // Read: a collection on S3 → local dataset, identical to ingesting it from disk.
    common::copy_tree(&raw.join("coseg/chair"), &server.root.path().join("bucket/raw/chair"));
    let local_out = work.path().join("from-s3");
    ok(
        &server,
        &[
            "ingest",
            "--format",
            "coseg",
            "s3://bucket/raw/chair",
            "--out",
            local_out.to_str().unwrap(),
            "--points",
            "256",
        ],
    );
    let from_s3 = coseg_store::Dataset::open(&coseg_store::Location::parse(local_out.to_str().unwrap()).unwrap())
        .unwrap()
        .read_shapes("chair")
        .unwrap();
    assert_eq!(from_s3.len(), 4);
    for (a, b) in from_s3.iter().zip(&via_s3) {
        assert_eq!((a.shape_id.as_str(), &a.points), (b.shape_id.as_str(), &b.points));
    }

    // A failed ingest leaves no object behind on S3.
    std::fs::write(raw.join("coseg/chair/shapes/1.off"), "OFF\n3 1 0\n0 0 0\n").unwrap();
    let failed = coseg(
        &server,
        &[
            "ingest",
            "--format",
            "coseg",
            raw.join("coseg").to_str().unwrap(),
            "--out",
            "s3://bucket/bad",
            "--points",
            "256",
        ],
    );
    assert!(!failed.status.success());
    assert!(String::from_utf8_lossy(&failed.stderr).contains("1.off:3"));
    let left = walk(&server.root.path().join("bucket/bad"));
    assert!(left.is_empty(), "objects left after a failed ingest: {left:?}");
}

/// The S3 client reads its settings from the environment only, and a test may not set its
/// own (`set_var` is unsafe, which the workspace forbids): the check runs in a copy of this
/// test binary started with the server's settings.
#[test]
fn a_dataset_commit_failing_at_any_step_on_s3_leaves_the_old_or_the_new_dataset() {
    const CHILD: &str = "COSEG_S3_ATOMIC_CHILD";
    if std::env::var_os(CHILD).is_some() {
        let root = coseg_store::Location::parse("s3://bucket/atomic").unwrap();
        let operations = coseg_store::faults::check_atomic_commit(&root).unwrap();
        assert!(operations >= 10, "{operations}");
        println!("checked {operations} failing operations");
        return;
    }
    let Some(binary) = s3s_fs() else { return };
    let server = start_server(&binary);
    let name = "a_dataset_commit_failing_at_any_step_on_s3_leaves_the_old_or_the_new_dataset";
    let mut child = Command::new(std::env::current_exe().unwrap());
    child.args([name, "--exact", "--nocapture"]).env(CHILD, "1");
    let out = with_server_env(&mut child, &server).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && text.contains("checked"), "{text}\n{}", String::from_utf8_lossy(&out.stderr));
}
