//! `coseg cosegment` and `coseg eval` end to end on synthetic chairs: a tiny prior trained on
//! the inconsistent components, co-segmentation of the ground-truth layout's shapes,
//! determinism, the outputs, the baselines, and the bad inputs the issue names.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{coseg, ok};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../prior/tests/fixtures/prior-tiny.toml");
const FAST: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/coseg-fast.toml");

#[test]
fn cosegment_synthetic_chairs_and_score_them() {
    let dir = tempfile::tempdir().unwrap();
    let p = |rel: &str| dir.path().join(rel).to_str().unwrap().to_string();
    ok(&["synth", "--out", &p("synth"), "--categories", "chair,table", "--shapes", "6"]);
    ok(&["ingest", "--format", "components", &p("synth/components/chair"), "--out", &p("parts"), "--points", "256"]);
    ok(&["ingest", "--format", "coseg", &p("synth/coseg"), "--out", &p("data"), "--points", "256"]);
    ok(&[
        "prior",
        "train",
        "--data",
        &p("parts"),
        "--category",
        "chair",
        "--config",
        TINY,
        "--out",
        &p("prior"),
        "--epochs",
        "2",
    ]);

    let run = |out: &str, extra: &[&str]| {
        let args = ["cosegment", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair", "--config", FAST];
        ok(&[&args[..], &["--out", &p(out), "--epochs", "2"], extra].concat())
    };
    let text = run("pred", &["--k", "4"]);
    assert!(text.contains("6 shapes of 'chair' with coseg-fast") && text.contains("(K = 4)"), "{text}");
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("pred/cosegment.json")).unwrap()).unwrap();
    let result = &summary["result"];
    assert_eq!(result["epoch_losses"].as_array().unwrap().len(), 2);
    assert_eq!(result["parts_per_shape"].as_array().unwrap().len(), 6);
    let used: u64 = result["label_stats"].as_array().unwrap().iter().map(|l| l["points"].as_u64().unwrap()).sum();
    assert_eq!(used, 6 * 256, "every point has a label");
    assert!(result["label_stats"].as_array().unwrap().len() <= 4);
    assert_eq!(summary["provenance"]["seed"], 0);
    let ply = std::fs::read_to_string(dir.path().join("pred/ply/chair/0.ply")).unwrap();
    assert!(ply.starts_with("ply\nformat ascii 1.0\nelement vertex 256\n"), "{}", &ply[..80]);

    // Deterministic for a fixed seed: the same labels, byte for byte.
    run("again", &["--k", "4"]);
    assert_eq!(
        std::fs::read(dir.path().join("pred/ply/chair/3.ply")).unwrap(),
        std::fs::read(dir.path().join("again/ply/chair/3.ply")).unwrap()
    );

    // Started from pred's classifier with no training, the same shapes get pred's labels:
    // the whole classifier (batch-norm statistics included) was carried over.
    assert!(dir.path().join("pred/classifier.ot").exists());
    let args = ["cosegment", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair", "--config", FAST];
    let text = ok(&[&args[..], &["--out", &p("warm"), "--k", "4", "--init", &p("pred"), "--epochs", "0"]].concat());
    assert!(text.contains("6 shapes of 'chair'"), "{text}");
    for shape in 0..6 {
        let ply = |out: &str| std::fs::read(dir.path().join(format!("{out}/ply/chair/{shape}.ply"))).unwrap();
        assert_eq!(ply("pred"), ply("warm"), "shape {shape}");
    }
    let warm: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("warm/cosegment.json")).unwrap()).unwrap();
    assert!(warm["provenance"]["init"].as_str().unwrap().ends_with("pred"), "{warm}");

    let json = ok(&["eval", "--pred", &p("pred"), "--truth", &p("data"), "--json"]);
    let report: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let chair = &report["categories"]["chair"];
    let ri_error = chair["ri_error"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&ri_error) && chair["shapes"] == 6, "{report}");
    let table = ok(&["eval", "--pred", &p("pred"), "--truth", &p("data")]);
    assert!(table.contains("| chair |") && table.contains("6 of 6"), "{table}");

    // Baselines write the same kind of output.
    ok(&[
        "cosegment",
        "--prior",
        &p("prior"),
        "--data",
        &p("data"),
        "--category",
        "chair",
        "--config",
        FAST,
        "--out",
        &p("km"),
        "--baseline",
        "kmeans-xyz",
    ]);
    let km = ok(&["eval", "--pred", &p("km"), "--truth", &p("data"), "--json"]);
    assert!(km.contains("\"chair\""), "{km}");

    // Bad input: K < 2, a set of one shape, shapes of another category, unknown shapes.
    let fails = |extra: &[&str], expected: &str| {
        let args = ["cosegment", "--prior", &p("prior"), "--data", &p("data"), "--config", FAST, "--out", &p("bad")];
        let out = coseg(&[&args[..], extra].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(expected), "{extra:?}: {err}");
        assert!(common::walk(&dir.path().join("bad")).is_empty(), "nothing written for {extra:?}");
    };
    fails(&["--category", "chair", "--k", "1"], "K must be at least 2");
    fails(&["--category", "chair", "--shapes", "0"], "at least 2 shapes; category 'chair' gives 1");
    fails(&["--category", "table"], "trained on category 'chair', the shapes are 'table'");
    // … unless a prior of another category is what is asked for.
    let cross = ["--category", "table", "--cross-category", "--config", FAST, "--epochs", "1", "--out", &p("cross")];
    ok(&[&["cosegment", "--prior", &p("prior"), "--data", &p("data")][..], &cross].concat());
    assert!(common::walk(&dir.path().join("cross")).iter().any(|f| f.ends_with("cosegment.json")));
    fails(&["--category", "chair", "--shapes", "0,nope"], "has no shapes [\"nope\"]");
    // A classifier of another K, or a folder with none (a baseline's), is refused by name.
    fails(&["--category", "chair", "--k", "3", "--init", &p("pred")], "classifier.ot: cannot start from it");
    fails(&["--category", "chair", "--k", "3", "--init", &p("pred")], "another K or prior preset");
    fails(
        &["--category", "chair", "--init", &p("km")],
        "km/classifier.ot: cannot start from it: no trained classifier",
    );
    // Every ablation switch and paper/code variant runs, and changes the labels or the loss.
    let base = std::fs::read_to_string(dir.path().join("pred/cosegment.json")).unwrap();
    let base: serde_json::Value = serde_json::from_str(&base).unwrap();
    let base_loss = base["result"]["epoch_losses"][0]["total"].as_f64().unwrap();
    let fast_text = std::fs::read_to_string(FAST).unwrap();
    let variants = [
        ("no-prior", "prior = true", "prior = false"),
        ("no-contrastive", "contrastive = true", "contrastive = false"),
        ("shape-descriptor", "descriptor = \"msg\"", "descriptor = \"shape\""),
        ("no-completeness", "completeness = 1.0", "completeness = 0.0"),
        ("sigma2", "rank = \"ratio\"", "rank = \"sigma2\""),
        ("softmax", "recompose = \"l1\"", "recompose = \"softmax\""),
        ("sharpen", "completeness = 1.0", "completeness = 1.0\nsharpen = { threshold = 0.26, power = 8 }"),
    ];
    for (name, from, to) in variants {
        assert!(fast_text.contains(from), "{from}");
        let file = dir.path().join(format!("{name}.toml"));
        std::fs::write(&file, fast_text.replace(from, to)).unwrap();
        let args = ["cosegment", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair", "--k", "4"];
        ok(&[&args[..], &["--config", file.to_str().unwrap(), "--out", &p(name), "--epochs", "2"]].concat());
        let summary: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(format!("{name}/cosegment.json"))).unwrap()).unwrap();
        assert!(summary["provenance"]["config_text"].as_str().unwrap().contains(to), "{name}");
        let loss = summary["result"]["epoch_losses"][0]["total"].as_f64().unwrap();
        assert!(loss.is_finite() && (loss - base_loss).abs() > 1e-9, "{name}: loss {loss} vs {base_loss}");
    }

    // A diverging optimisation (absurd learning rate): reported, stopped, last good labels kept.
    std::fs::write(dir.path().join("diverge.toml"), fast_text.replace("learning_rate = 3e-3", "learning_rate = 1e30"))
        .unwrap();
    let args = ["cosegment", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair", "--out", &p("nan")];
    let out = coseg(&[&args[..], &["--config", &p("diverge.toml"), "--epochs", "3"]].concat());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("stopped early: the loss became"), "{err}");
    assert!(err.contains("last good labels were written"), "{err}");
    let scored = ok(&["eval", "--pred", &p("nan"), "--truth", &p("data"), "--json"]);
    assert!(scored.contains("\"shapes\":6"), "{scored}");

    // Predictions and truth that do not match: other point counts.
    ok(&["ingest", "--format", "coseg", &p("synth/coseg"), "--out", &p("data512"), "--points", "300"]);
    let out = coseg(&["eval", "--pred", &p("pred"), "--truth", &p("data512")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("shape '0'") && err.contains("256 points, the ground truth 300"), "{err}");
}
