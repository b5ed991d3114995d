//! After a job: `coseg benchmark` (its Markdown and JSON beside the published figures),
//! `coseg eval --on faces`, `coseg export` (labels back onto the source meshes) and
//! `coseg report`, opened in headless Chromium to check that every image loads.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{coseg, ok, walk};
use std::path::{Path, PathBuf};
use std::process::Command;

fn benchmark_job(dir: &Path, published: &str) -> PathBuf {
    let evaluate = format!("[evaluate]\non = \"faces\"\nalso = [\"points\"]\npublished = [{published}]");
    let text = common::tiny_job_text(&dir.join("unused"), 8, &evaluate)
        .replace("name = \"tiny\"", "name = \"tiny-benchmark\"");
    let file = dir.join(format!("bench-{}.toml", published.len()));
    std::fs::write(&file, text).unwrap();
    file
}

#[test]
fn a_benchmark_over_seeds_keeps_each_run_and_reports_each_figure_over_them() {
    let dir = tempfile::tempdir().unwrap();
    let bench = dir.path().join("bench");
    let job = benchmark_job(dir.path(), "\"adacoseg-coseg\"");
    let printed = ok(&["benchmark", job.to_str().unwrap(), "--out", bench.to_str().unwrap(), "--seeds", "3,5,7"]);
    let md = std::fs::read_to_string(bench.join("benchmark.md")).unwrap();
    assert_eq!(printed, md);
    assert!(md.contains("# Benchmark tiny-benchmark over seeds 3, 5, 7"), "{md}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bench.join("benchmark.json")).unwrap()).unwrap();
    assert_eq!(json["seeds"], serde_json::json!([3, 5, 7]));
    let chair = &json["categories"]["chair"];
    for (i, seed) in [3, 5, 7].into_iter().enumerate() {
        // Each seed's run and report stay in their own folder, as one `coseg benchmark` writes them.
        let own: serde_json::Value =
            serde_json::from_slice(&std::fs::read(bench.join(format!("seed-{seed}/benchmark.json"))).unwrap()).unwrap();
        assert_eq!(chair["ri_error"][i], own["categories"]["chair"]["ri_error"]);
        assert_eq!(json["runs"][i], own);
        // The seed reached the prior: its checkpoint's header holds the preset it trained with.
        let run = bench.join(format!("seed-{seed}/run"));
        let checkpoints: Vec<PathBuf> =
            walk(&run).into_iter().filter(|p| p.file_name().is_some_and(|n| n == "prior.safetensors")).collect();
        assert!(!checkpoints.is_empty(), "no prior in {}", run.display());
        for checkpoint in checkpoints {
            let bytes = std::fs::read(&checkpoint).unwrap();
            let text = String::from_utf8_lossy(&bytes);
            assert!(text.contains(&format!("seed = {seed}")), "{}: not trained with seed {seed}", checkpoint.display());
        }
        // And every batch's co-segmentation.
        let batches: Vec<serde_json::Value> = walk(&run)
            .into_iter()
            .filter(|p| p.file_name().is_some_and(|n| n == "cosegment.json"))
            .map(|p| serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap())
            .collect();
        assert_eq!(batches.len(), 2, "{}", run.display());
        assert!(batches.iter().all(|b| b["result"]["seed"] == seed), "{batches:?}");
    }
    let spread = &chair["ri_error_spread"];
    let (min, max) = (spread["min"].as_f64().unwrap(), spread["max"].as_f64().unwrap());
    assert!(min <= spread["mean"].as_f64().unwrap() && spread["mean"].as_f64().unwrap() <= max, "{spread}");
    // `[evaluate] also` is spread too, and the published table gets coseg's mean and range.
    assert!(md.contains("Also scored on sampled points:"), "{md}");
    assert!(md.contains("| **coseg (mean of 3 seeds, range; mesh faces)** |"), "{md}");
    // Three seeds are voted into one labelling, scored as `coseg eval` scores a run.
    assert!(md.contains("The seeds voted (`vote/final/<category>`)"), "{md}");
    let voted = &json["voted"]["chair"];
    assert!([3, 5, 7].contains(&voted["medoid_seed"].as_u64().unwrap()), "{voted}");
    let pred = bench.join("vote/final/chair");
    let truth = bench.join("seed-3/run/dataset");
    let scored =
        ok(&["eval", "--pred", pred.to_str().unwrap(), "--truth", truth.to_str().unwrap(), "--on", "faces", "--json"]);
    let scored: serde_json::Value = serde_json::from_str(&scored).unwrap();
    assert_eq!(scored["categories"]["chair"]["ri_error"], voted["ri_error"], "{scored}");
    assert!(voted["also"][0][1].as_f64().is_some(), "{voted}");
}

/// Chromium from Debian's package (scripts/test.sh installs it).
fn chromium() -> PathBuf {
    for candidate in ["/usr/bin/chromium", "/usr/bin/chromium-browser"] {
        if Path::new(candidate).exists() {
            return candidate.into();
        }
    }
    panic!("headless Chromium is needed (apt-get install chromium; scripts/test.sh does it)");
}

fn headless(profile: &Path) -> Command {
    let mut c = Command::new(chromium());
    // Without the networking flags Chromium keeps trying hosts this machine cannot reach.
    c.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--allow-file-access-from-files",
        "--virtual-time-budget=10000",
    ])
    .arg(format!("--user-data-dir={}", profile.display()));
    c
}

#[test]
fn benchmark_eval_export_and_a_report_that_chromium_renders() {
    let dir = tempfile::tempdir().unwrap();
    let bench = dir.path().join("bench");
    let job = benchmark_job(dir.path(), "\"adacoseg-coseg\"");
    let printed = ok(&["benchmark", job.to_str().unwrap(), "--out", bench.to_str().unwrap()]);

    // benchmark.md and .json: ours, and the paper's figures beside them.
    let md = std::fs::read_to_string(bench.join("benchmark.md")).unwrap();
    assert_eq!(printed, md);
    for expected in ["# Benchmark tiny-benchmark", "mesh faces", "| AdaCoSeg | 0.0550 |", "| Sidi et al. | 0.1350 |"] {
        assert!(md.contains(expected), "{expected} missing from\n{md}");
    }
    assert!(md.contains("| **coseg (this run, mesh faces)** |"), "{md}");
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(bench.join("benchmark.json")).unwrap()).unwrap();
    let chair = &json["categories"]["chair"];
    let ri_error = chair["ri_error"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&ri_error));
    for field in ["accuracy", "miou", "majority_accuracy", "majority_miou", "parts_per_shape", "job_seconds"] {
        assert!(chair[field].as_f64().is_some_and(|v| v >= 0.0), "{field}: {chair}");
    }
    assert_eq!(chair["published"]["AdaCoSeg"].as_f64(), Some(0.055));
    assert_eq!(json["published"][0]["id"], "adacoseg-coseg");
    assert_eq!((chair["shapes"].as_u64(), chair["batches"].as_u64()), (Some(8), Some(2)));

    // The same figure from `coseg eval` on faces.
    let run = bench.join("run");
    let layout = coseg_store::RunLayout::parse(run.to_str().unwrap()).unwrap();
    let final_chair = PathBuf::from(layout.final_labels(&coseg_store::CategoryKey::of("chair")).url());
    let truth = PathBuf::from(layout.dataset().url());
    let eval_json = |on: &str, extra: &[&str]| -> serde_json::Value {
        let pred = ["eval", "--pred", final_chair.to_str().unwrap(), "--truth", truth.to_str().unwrap()];
        serde_json::from_str(&ok(&[&pred[..], &["--on", on, "--json"], extra].concat())).unwrap()
    };
    let eval = eval_json("faces", &[]);
    assert_eq!(eval["categories"]["chair"]["ri_error"].as_f64(), Some(ri_error));
    assert_eq!(eval["categories"]["chair"]["elements"], "faces");
    // `[evaluate] also`: the same labels on the sampled points, as `coseg eval` scores them.
    assert!(md.contains("Also scored on sampled points:\n\n| category | 1 − RI |"), "{md}");
    let on_points = eval_json("points", &[]);
    assert_eq!(json["also"][0]["elements"], "points");
    assert_eq!(json["also"][0]["categories"]["chair"]["ri_error"], on_points["categories"]["chair"]["ri_error"]);
    assert_eq!(json["also"][0]["categories"]["chair"]["miou"], on_points["categories"]["chair"]["miou"]);
    let area = eval_json("faces", &["--area-weighted"]);
    assert_eq!(area["categories"]["chair"]["area_weighted"], true);
    // Edges need MeshCNN's labels per edge; these synthetic meshes have none, and say so.
    let pred = ["eval", "--pred", final_chair.to_str().unwrap(), "--truth", truth.to_str().unwrap(), "--on", "edges"];
    let no_edges = coseg(&pred);
    let err = String::from_utf8_lossy(&no_edges.stderr);
    assert!(!no_edges.status.success() && err.contains("no MeshCNN edge labels"), "{err}");

    // Export: a .seg per source mesh with a label per face, names in the PLY and labels.json.
    let export = dir.path().join("export");
    ok(&["export", run.to_str().unwrap(), "--out", export.to_str().unwrap(), "--names", "back,seat,legs"]);
    let segs: Vec<PathBuf> =
        walk(&export.join("chair")).into_iter().filter(|p| p.extension().is_some_and(|e| e == "seg")).collect();
    assert_eq!(segs.len(), 8);
    let raw = run.join("raw/coseg/chair/shapes");
    for seg in &segs {
        let id = seg.file_stem().unwrap().to_str().unwrap();
        let off = std::fs::read_to_string(raw.join(format!("{id}.off"))).unwrap();
        let faces: usize = off.lines().nth(1).unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
        let labels: Vec<i32> = std::fs::read_to_string(seg).unwrap().lines().map(|l| l.parse().unwrap()).collect();
        assert_eq!(labels.len(), faces, "{id}: one label per face");
        assert!(labels.iter().all(|l| (1..=3).contains(l)), "COSEG labels count from 1");
    }
    let ply =
        std::fs::read_to_string(export.join(format!("chair/{}.ply", segs[0].file_stem().unwrap().to_str().unwrap())))
            .unwrap();
    assert!(ply.contains("element face") && ply.lines().any(|l| l.starts_with("comment label ") && l.contains("back")));
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(export.join("chair/labels.json")).unwrap()).unwrap();
    assert!(labels["labels"].as_array().unwrap().iter().any(|l| l["name"] == "back"));
    assert!(labels["labels"].as_array().unwrap().iter().all(|l| l.get("name_matched").is_none()), "given, not matched");
    // Without names, each label is named after the synthetic part it matches in the run's
    // own dataset (the generator's `part_names.txt`), marked as matched; the benchmark says so too.
    let matched = dir.path().join("export-matched");
    let printed = ok(&["export", run.to_str().unwrap(), "--out", matched.to_str().unwrap()]);
    assert!(printed.contains(" (matched to the ground truth) |"), "{printed}");
    let labels: serde_json::Value =
        serde_json::from_slice(&std::fs::read(matched.join("chair/labels.json")).unwrap()).unwrap();
    let named: Vec<&serde_json::Value> =
        labels["labels"].as_array().unwrap().iter().filter(|l| l["name_matched"] == true).collect();
    assert!(!named.is_empty(), "{labels}");
    assert!(named.iter().all(|l| ["back", "seat", "legs", "arms"].contains(&l["name"].as_str().unwrap())), "{labels}");
    assert!(md.contains("chair, each label named after the true part it matches"), "{md}");
    let names = dir.path().join("names.txt");
    std::fs::write(&names, "0 back\nseat\n").unwrap();
    let bad = coseg(&[
        "export",
        run.to_str().unwrap(),
        "--out",
        export.to_str().unwrap(),
        "--names-file",
        names.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(!bad.status.success() && err.contains(&format!("{}:2:", names.display())), "{err}");

    // The job's warnings reach benchmark.json; the report shows them at the top, escaped.
    let mut summary = coseg_dataflow::JobSummary::read(&layout).unwrap().unwrap();
    assert_eq!(serde_json::json!(summary.categories[0].warnings), chair["warnings"]);
    summary.categories[0].warnings = vec!["COLLAPSED: label <0> covers 99.0% of all points".into()];
    let file = coseg_store::RunLayout::SUMMARY;
    layout.root().put(file, serde_json::to_vec(&summary).unwrap().into()).unwrap();

    // The report, loaded in headless Chromium: every image must load.
    let report = dir.path().join("report");
    let printed = ok(&["report", run.to_str().unwrap(), "--out", report.to_str().unwrap(), "--size", "120"]);
    let images = walk(&report.join("images")).len();
    assert_eq!(images, 8 * 3, "{printed}");
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(html.contains("<p class=\"warning\">Warning: COLLAPSED: label &lt;0&gt; covers 99.0%"), "{html}");
    for expected in ["co-segmentation loss per epoch", "prior training loss per epoch", "Stitching", "agreement"] {
        assert!(html.contains(expected), "{expected}");
    }
    // The label key: each label in its colour, named after the synthetic part it matches.
    assert!(html.contains("<p class=\"labels\">Labels: <span style=\"color:rgb("), "{html}");
    assert!(html.contains("(names: the true part each label matches in the run's ground truth, not learnt)"), "{html}");
    let page = format!("file://{}", report.join("index.html").display());
    let dom = headless(&dir.path().join("profile")).arg("--dump-dom").arg(&page).output().unwrap();
    let dom = String::from_utf8_lossy(&dom.stdout);
    assert!(
        dom.contains(&format!("data-images-loaded=\"{images}/{images}\"")),
        "not every image loaded:\n{}",
        &dom[..dom.len().min(2000)]
    );
    // Keep a screenshot where a person can look at it.
    let kept = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report-screenshot.png");
    let shot = headless(&dir.path().join("profile2"))
        .arg(format!("--screenshot={}", kept.display()))
        .arg("--window-size=1280,1600")
        .arg(&page)
        .output()
        .unwrap();
    assert!(kept.metadata().is_ok_and(|m| m.len() > 1000), "{}", String::from_utf8_lossy(&shot.stderr));

    // Bad input: an unknown published table, a folder that is no job output.
    let unknown = benchmark_job(dir.path(), "\"no-such-table\"");
    let out = coseg(&["benchmark", unknown.to_str().unwrap(), "--out", dir.path().join("b2").to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("no table 'no-such-table'"));
    let out = coseg(&["report", dir.path().to_str().unwrap(), "--out", report.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("no summary.json"));
}
