//! `coseg prior train` and `coseg prior eval` end to end, on synthetic components and a tiny
//! preset: training, resume, JSON output, and refusals that leave the checkpoint alone.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use common::{coseg, ok};

const TINY: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../prior/tests/fixtures/prior-tiny.toml");

#[test]
fn train_then_eval_a_prior_from_synthetic_components() {
    let dir = tempfile::tempdir().unwrap();
    let p = |rel: &str| dir.path().join(rel).to_str().unwrap().to_string();
    ok(&["synth", "--out", &p("synth"), "--categories", "chair", "--shapes", "8"]);
    ok(&["ingest", "--format", "components", &p("synth/components/chair"), "--out", &p("data"), "--points", "256"]);

    let train = ["prior", "train", "--data", &p("data"), "--category", "chair", "--config", TINY];
    let first = ok(&[&train[..], &["--out", &p("prior"), "--epochs", "2", "--threads", "1"]].concat());
    assert!(first.contains("epochs 1..2") && first.contains("2 shapes held out"), "{first}");
    // Rerun with more epochs: resumes at epoch 3.
    let more = ok(&[&train[..], &["--out", &p("prior"), "--epochs", "3", "--threads", "1"]].concat());
    assert!(more.contains("epochs 3..3"), "{more}");
    let done = ok(&[&train[..], &["--out", &p("prior"), "--epochs", "3"]].concat());
    assert!(done.contains("nothing to do"), "{done}");

    let json = ok(&["prior", "eval", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair", "--json"]);
    let report: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    for key in ["noisy_iou", "denoised_iou"] {
        let v = report[key].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{key} = {v}");
    }
    assert!(report["parts"].as_u64().unwrap() > 0, "{report}");
    let text = ok(&["prior", "eval", "--prior", &p("prior"), "--data", &p("data"), "--category", "chair"]);
    assert!(text.contains("held-out shapes of 'chair'"), "{text}");

    // Another preset into the same --out: refused, checkpoint untouched.
    let before = std::fs::read(dir.path().join("prior/prior.safetensors")).unwrap();
    let fast = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/prior-fast.toml");
    let out =
        coseg(&["prior", "train", "--data", &p("data"), "--category", "chair", "--config", fast, "--out", &p("prior")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("preset 'tiny', not 'prior-fast'"), "{err}");
    assert_eq!(std::fs::read(dir.path().join("prior/prior.safetensors")).unwrap(), before);

    // A prior of chairs on another category, and a location without a prior: clear errors.
    ok(&["synth", "--out", &p("synth2"), "--categories", "table", "--shapes", "3"]);
    ok(&["ingest", "--format", "components", &p("synth2/components/table"), "--out", &p("data"), "--points", "256"]);
    let out = coseg(&["prior", "eval", "--prior", &p("prior"), "--data", &p("data"), "--category", "table"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("trained on category 'chair', the shapes are 'table'"), "{err}");
    let out = coseg(&["prior", "eval", "--prior", &p("synth2"), "--data", &p("data"), "--category", "chair"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("synth2/prior.safetensors: no prior checkpoint there"), "{err}");
    let out = coseg(&["prior", "eval", "--prior", &p("nowhere"), "--data", &p("data"), "--category", "chair"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("nowhere: not a usable location: no such folder"), "{err}");
    assert!(!dir.path().join("nowhere").exists(), "reading a prior created its folder");
    // The checkpoint file given for its folder: the error names the folder to give.
    let checkpoint = p("prior/prior.safetensors");
    let out = coseg(&["prior", "eval", "--prior", &checkpoint, "--data", &p("data"), "--category", "chair"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("a file, not a folder (the folder holding it: {})", p("prior"))), "{err}");
}

#[test]
fn side_by_side_training_gives_the_same_prior_or_is_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = |rel: &str| dir.path().join(rel).to_str().unwrap().to_string();
    ok(&["synth", "--out", &p("synth"), "--categories", "chair", "--shapes", "6"]);
    ok(&["ingest", "--format", "components", &p("synth/components/chair"), "--out", &p("data"), "--points", "256"]);
    let train = |config: &str, out: &str, extra: &[&str]| {
        let args = ["prior", "train", "--data", &p("data"), "--category", "chair", "--config", config];
        coseg(&[&args[..], &["--out", &p(out), "--epochs", "2", "--threads", "1"], extra].concat())
    };
    // The tiny preset's MSG encoder sees the indicator: refused, naming the preset.
    let out = train(TINY, "refused", &["--side-by-side"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("prior-tiny.toml") && err.contains("indicator = false"), "{err}");
    assert!(!dir.path().join("refused/prior.safetensors").exists());

    let points_alone = p("points-alone.toml");
    std::fs::write(
        &points_alone,
        std::fs::read_to_string(TINY).unwrap().replace("[msg]\n", "[msg]\nindicator = false\n"),
    )
    .unwrap();
    for (out, extra) in [("one", &[][..]), ("two", &["--side-by-side"][..])] {
        let run = train(&points_alone, out, extra);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    }
    // The same weights, optimiser state and statistics to the byte (the checkpoint's
    // metadata holds each epoch's seconds, so the tensors are compared, not the files).
    let tensors = |out: &str| {
        let bytes = std::fs::read(dir.path().join(out).join("prior.safetensors")).unwrap();
        let file = safetensors::SafeTensors::deserialize(&bytes).unwrap();
        let mut all: Vec<(String, Vec<u8>)> = file.tensors().into_iter().map(|(n, t)| (n, t.data().to_vec())).collect();
        all.sort();
        all
    };
    let (one, two) = (tensors("one"), tensors("two"));
    assert!(one.len() > 10, "{} tensors", one.len());
    assert!(one == two, "side by side trained other weights");
}
