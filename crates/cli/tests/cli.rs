//! The `coseg` binary end to end: help without any environment set up, synth → ingest →
//! pyarrow, and bad input that must fail cleanly or be skipped and recorded.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test

mod common;
use common::{coseg, ok, walk};
use std::path::Path;
use std::process::Command;

fn python_with_pyarrow() -> bool {
    let found =
        Command::new("python3").args(["-c", "import pyarrow"]).output().map(|o| o.status.success()).unwrap_or(false);
    if !found {
        // CI installs pyarrow (scripts/test.sh); only a developer machine may lack it.
        assert!(std::env::var_os("CI").is_none(), "pyarrow is missing in CI");
        eprintln!("skipping pyarrow checks: python3 -c 'import pyarrow' failed");
    }
    found
}

#[test]
fn help_and_libtorch_work_without_environment() {
    assert!(ok(&["--help"]).contains("ingest"));
    assert!(ok(&["env", "--threads", "1"]).contains("libtorch: ok"));
}

#[test]
fn the_numerics_fingerprint_repeats_itself_and_changes_with_the_kernels() {
    let fingerprint = |compatible: bool| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_coseg"));
        command.args(["env"]);
        if compatible {
            // MKL's slowest, most portable code path (no FMA): other bits than any host's own.
            command.env("MKL_CBWR", "COMPATIBLE");
        }
        let out = command.output().unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        let line = stdout.lines().find(|l| l.starts_with("libtorch numerics: ")).unwrap().to_string();
        line.split_whitespace().nth(2).unwrap().to_string()
    };
    let own = fingerprint(false);
    assert_eq!(own.len(), 16, "{own}");
    assert_eq!(fingerprint(false), own);
    assert_ne!(fingerprint(true), own);
}

#[test]
fn synth_ingest_and_read_with_pyarrow() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    let ds = dir.path().join("ds");
    ok(&["synth", "--out", raw.to_str().unwrap(), "--categories", "Chair,LAMP", "--shapes", "5", "--seed", "3"]);
    let summary = ok(&[
        "ingest",
        "--format",
        "coseg",
        raw.join("coseg").to_str().unwrap(),
        "--out",
        ds.to_str().unwrap(),
        "--points",
        "512",
    ]);
    assert!(summary.contains("10 shapes × 512 points"), "{summary}");
    let components = dir.path().join("components");
    let summary = ok(&[
        "ingest",
        "--format",
        "components",
        raw.join("components/chair").to_str().unwrap(),
        "--out",
        components.to_str().unwrap(),
        "--points",
        "512",
    ]);
    assert!(summary.contains("5 shapes"), "{summary}");

    // Values as Rust reads them, to compare with pyarrow's reading.
    let dataset = coseg_store::Dataset::open(&coseg_store::Location::parse(ds.to_str().unwrap()).unwrap()).unwrap();
    let chair = dataset.read_shapes("chair").unwrap();
    let first = chair[0].points[0];
    // The synthetic parts keep their names (`part_names.txt`), by their labels (from 1).
    let truth = dataset.read_segmentations("chair").unwrap();
    let names = truth[0].label_names.clone().unwrap();
    assert_eq!(names, ["", "back", "seat", "legs", "arms"]);
    // A malformed names file stops the ingest naming it and its line.
    let names_file = raw.join("coseg/lamp/part_names.txt");
    std::fs::write(&names_file, "1 base\n1 pole\n").unwrap();
    let bad = coseg(&[
        "ingest",
        "--format",
        "coseg",
        raw.join("coseg").to_str().unwrap(),
        "--out",
        dir.path().join("bad").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.contains(&format!("{}:2", names_file.display())) && err.contains("named twice"),
        "{err}"
    );
    if !python_with_pyarrow() {
        return;
    }
    let script = format!(
        r#"
import pyarrow.parquet as pq, pyarrow.compute as pc
shapes = pq.read_table("{ds}/shapes")
segs = pq.read_table("{ds}/segmentations")
assert shapes.num_rows == 10, shapes.num_rows
assert sorted(set(shapes.column("category").to_pylist())) == ["chair", "lamp"]
assert set(shapes.column("num_points").to_pylist()) == {{512}}
assert all(len(p) == 512 for p in shapes.column("points").to_pylist())
assert segs.num_rows == 10 and set(segs.column("kind").to_pylist()) == {{"ground_truth"}}
chair = shapes.filter(pc.equal(shapes.column("category"), "chair")).sort_by("shape_id")
p = chair.column("points")[0].as_py()[0]
expected = [{x}, {y}, {z}]
assert all(abs(a - b) < 1e-6 for a, b in zip(p, expected)), (p, expected)
labels = set(l for row in segs.column("point_labels").to_pylist() for l in row)
assert labels <= {{1, 2, 3, 4}}, labels
print("pyarrow ok")
"#,
        ds = ds.display(),
        x = first[0],
        y = first[1],
        z = first[2]
    );
    let out = Command::new("python3").args(["-c", &script]).output().unwrap();
    assert!(out.status.success(), "pyarrow check failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

fn write_bad_set(root: &Path) {
    coseg_ingest::formats::off::write_off(
        &root.join("shapes/1.off"),
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        &[vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]],
    )
    .unwrap();
    coseg_ingest::formats::seg::write_seg(&root.join("gt/1.seg"), &[1, 1, 2, 2]).unwrap();
    // Truncated mesh, and a label file with the wrong count.
    std::fs::write(root.join("shapes/2.off"), "OFF\n4 4 0\n0 0 0\n1 0 0\n").unwrap();
    coseg_ingest::formats::seg::write_seg(&root.join("gt/2.seg"), &[1, 1, 2, 2]).unwrap();
    std::fs::copy(root.join("shapes/1.off"), root.join("shapes/3.off")).unwrap();
    coseg_ingest::formats::seg::write_seg(&root.join("gt/3.seg"), &[1, 1, 2]).unwrap();
}

#[test]
fn bad_input_fails_cleanly_or_is_skipped_and_recorded() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("tetra");
    write_bad_set(&set);
    let out = dir.path().join("out");
    let out_s = out.to_str().unwrap();

    // An earlier, good dataset at the output location must survive a failed ingest.
    let good = dir.path().join("good");
    coseg_ingest::formats::off::write_off(
        &good.join("shapes/1.off"),
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        &[vec![0, 1, 2]],
    )
    .unwrap();
    coseg_ingest::formats::seg::write_seg(&good.join("gt/1.seg"), &[5]).unwrap();
    ok(&["ingest", "--format", "coseg", good.to_str().unwrap(), "--out", out_s, "--points", "64"]);
    let before = std::fs::read(out.join("_manifest.json")).unwrap();

    let failed = coseg(&["ingest", "--format", "coseg", set.to_str().unwrap(), "--out", out_s, "--points", "64"]);
    assert_eq!(failed.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&failed.stderr);
    assert!(stderr.contains("2.off:4: file ends after 2 of 4 vertices"), "{stderr}");
    assert_eq!(std::fs::read(out.join("_manifest.json")).unwrap(), before);
    assert!(!out.join("_staging").exists());
    assert!(!out.join("shapes/tetra").exists());

    let skipped = ok(&[
        "ingest",
        "--format",
        "coseg",
        set.to_str().unwrap(),
        "--out",
        out_s,
        "--points",
        "64",
        "--on-error",
        "skip",
    ]);
    assert!(skipped.contains("1 shapes") && skipped.contains("skipped 2 inputs"), "{skipped}");
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("_manifest.json")).unwrap()).unwrap();
    let reasons: Vec<String> =
        manifest["skipped"].as_array().unwrap().iter().map(|s| s["reason"].as_str().unwrap().to_string()).collect();
    assert!(reasons[0].contains("2.off:4"), "{reasons:?}");
    assert!(reasons[1].contains("3.seg:3: has 3 labels but the shape has 4 faces"), "{reasons:?}");
    // The earlier category is still there beside the new one.
    assert!(manifest["categories"]["good"].is_object() && manifest["categories"]["tetra"].is_object());
}

#[test]
fn unknown_category_and_missing_input_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(&["synth", "--out", raw.to_str().unwrap(), "--categories", "table", "--shapes", "2"]);
    let out = coseg(&[
        "ingest",
        "--format",
        "coseg",
        raw.join("coseg").to_str().unwrap(),
        "--out",
        dir.path().join("o").to_str().unwrap(),
        "--categories",
        "sofa",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && stderr.contains("no shapes of sofa here (categories found: table)"), "{stderr}");
    let out =
        coseg(&["ingest", "--format", "psb", "/nonexistent/psb", "--out", dir.path().join("o").to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/psb: not a folder"));
    let out = coseg(&["synth", "--out", raw.to_str().unwrap(), "--categories", "sofa"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown category 'sofa'"));
    // A mistyped path to read is named, and no folder is left behind it.
    let typo = dir.path().join("finl");
    let out = coseg(&["eval", "--pred", typo.to_str().unwrap(), "--truth", dir.path().to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && stderr.contains(&format!("{}: not a usable location: no such folder", typo.display())),
        "{stderr}"
    );
    assert!(!typo.exists());
}

#[test]
fn ingest_killed_midway_leaves_nothing_and_reruns_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let raw = dir.path().join("raw");
    ok(&["synth", "--out", raw.to_str().unwrap(), "--categories", "chair", "--shapes", "150"]);
    let out = dir.path().join("out");
    let input = raw.join("coseg/chair");
    let mut child = Command::new(env!("CARGO_BIN_EXE_coseg"))
        .args(["ingest", "--format", "coseg", input.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .spawn()
        .unwrap();
    // Kill once the first part (128 shapes) is written, before the commit.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    let parts = out.join("shapes");
    loop {
        let has_part = walk(&parts).iter().any(|p| p.extension().is_some_and(|e| e == "parquet"));
        if has_part || std::time::Instant::now() > deadline {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!out.join("_manifest.json").exists(), "killed before commit: no manifest, so no dataset");
    let summary = ok(&["ingest", "--format", "coseg", input.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(summary.contains("150 shapes"), "{summary}");
    // The rerun removes the killed run's parts: only the manifest and the parts it lists remain.
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("_manifest.json")).unwrap()).unwrap();
    let chair = &manifest["categories"]["chair"];
    let mut listed: Vec<std::path::PathBuf> = ["shape_parts", "segmentation_parts"]
        .iter()
        .flat_map(|t| chair[t].as_array().unwrap().iter().map(|p| out.join(p.as_str().unwrap())))
        .collect();
    listed.push(out.join("_manifest.json"));
    listed.sort();
    let mut stored = walk(&out);
    stored.sort();
    assert_eq!(stored, listed, "nothing but the manifest and its parts");
}

#[test]
fn eval_humans_scores_how_far_apart_people_are() {
    // A PSB layout with one chair (id 101, a tetrahedron) segmented by three people.
    let dir = tempfile::tempdir().unwrap();
    let psb = dir.path().join("psb");
    std::fs::create_dir_all(psb.join("off")).unwrap();
    std::fs::create_dir_all(psb.join("seg/101")).unwrap();
    std::fs::write(
        psb.join("off/101.off"),
        "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n",
    )
    .unwrap();
    for (k, labels) in ["0\n0\n0\n0\n", "3\n3\n3\n3\n", "0\n0\n1\n1\n"].iter().enumerate() {
        std::fs::write(psb.join(format!("seg/101/101_{k}.seg")), labels).unwrap();
    }
    let out = dir.path().join("out");
    ok(&["ingest", "--format", "psb", psb.to_str().unwrap(), "--out", out.to_str().unwrap(), "--points", "64"]);
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["eval", "--humans", out.to_str().unwrap(), "--json"])).unwrap();
    // Pairs: 0 (same split), 4/6 and 4/6 (one part against two of 2 faces each).
    let got = json["categories"]["Chair"]["ri_error"].as_f64().unwrap();
    assert!((got - 8.0 / 18.0).abs() < 1e-9, "{json}");
    assert_eq!(json["categories"]["Chair"]["pairs"], 3);
    let table = ok(&["eval", "--humans", out.to_str().unwrap()]);
    assert!(table.contains("| Chair | 0.4444 | 1 | 3 |"), "{table}");
    let out2 = coseg(&["eval", "--pred", out.to_str().unwrap()]);
    assert!(!out2.status.success(), "--pred needs --truth");
}
