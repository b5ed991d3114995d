#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! Training, checkpoints, resume and evaluation of the prior, on a tiny preset and synthetic
//! shapes so that real training runs fit in the test suite.
use coseg_geometry::SeededRng;
use coseg_nn::tch::{Device, Kind, nn};
use coseg_prior::{
    CHECKPOINT_FILE, Checkpoint, EvalOptions, PartPrior, PriorConfig, PriorError, TrainEvent, TrainOptions,
    TrainedPrior, evaluate, train,
};
use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord};

const TINY: &str = include_str!("fixtures/prior-tiny.toml");

fn tiny() -> PriorConfig {
    PriorConfig::from_toml_str(TINY, "prior-tiny.toml").unwrap()
}

/// Points on a unit sphere squashed per shape; two "people" segment it: one cuts a cap at
/// y > t, the other halves it at x > 0.
fn shape(id: usize, points: usize) -> (ShapeRecord, Vec<SegmentationRecord>) {
    let mut rng = SeededRng::new(100 + id as u64);
    let squash = 0.6 + 0.05 * (id % 8) as f32;
    let pts: Vec<[f32; 3]> = (0..points)
        .map(|_| {
            loop {
                let p = [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32);
                let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
                if r > 0.1 && r <= 1.0 {
                    break [p[0] / r, p[1] / r * squash, p[2] / r];
                }
            }
        })
        .collect();
    let t = 0.1 + 0.03 * (id % 5) as f32;
    let cap: Vec<i32> = pts.iter().map(|p| i32::from(p[1] > t)).collect();
    let half: Vec<i32> = pts.iter().map(|p| i32::from(p[0] > 0.0)).collect();
    let mut record = ShapeRecord::example("sphere", &format!("s{id:02}"));
    record.element_count = points as u32;
    record.source_index = (0..points as u32).collect();
    record.points = pts;
    let seg = |sid: &str, labels: Vec<i32>| SegmentationRecord {
        category: "sphere".into(),
        shape_id: record.shape_id.clone(),
        segmentation_id: sid.into(),
        kind: SegmentationKind::Human,
        point_labels: labels,
        element_labels: None,
        label_names: None,
        provenance: None,
    };
    let segs = vec![seg("human-0", cap), seg("human-1", half)];
    (record, segs)
}

fn dataset(name: &str, shapes: usize, points: usize) -> Dataset {
    let root = Location::parse(&format!("memory://prior-training-{name}/data")).unwrap();
    let mut w = DatasetWriter::create(&root).unwrap();
    for id in 0..shapes {
        let (record, segs) = shape(id, points);
        w.add_shape(record).unwrap();
        for s in segs {
            w.add_segmentation(s).unwrap();
        }
    }
    w.commit(Manifest::default()).unwrap();
    Dataset::open(&root).unwrap()
}

fn options(epochs: usize) -> TrainOptions {
    TrainOptions { category: "sphere".into(), holdout: 0.25, epochs: Some(epochs), second_thread: false }
}

fn weights(location: &Location) -> Vec<(String, Vec<f32>)> {
    let checkpoint = Checkpoint::read(location).unwrap().unwrap();
    let mut out: Vec<(String, Vec<f32>)> = checkpoint
        .tensors
        .iter()
        .map(|(k, t)| (k.clone(), Vec::<f32>::try_from(t.flatten(0, -1).to_kind(Kind::Float)).unwrap()))
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn training_raises_held_out_iou_and_records_what_it_did() {
    let config = tiny();
    let data = dataset("quality", 16, config.points);
    let out = Location::parse("memory://prior-training-quality/prior").unwrap();
    let mut steps = 0;
    let summary = train(&config, TINY, &data, &out, &options(30), &mut |e| {
        if matches!(e, TrainEvent::Step { .. }) {
            steps += 1;
        }
    })
    .unwrap();
    let m = &summary.metadata;
    assert_eq!((m.epochs_completed, m.shapes.len(), m.held_out.len()), (30, 12, 4));
    assert_eq!(m.samples, 12 * 4, "two segmentations of two parts per trained shape");
    assert_eq!(steps, 30 * 12);
    assert!(m.epoch_losses[29] < 0.6 * m.epoch_losses[0], "losses {:?}", m.epoch_losses);
    assert!(m.held_out.iter().all(|h| !m.shapes.contains(h)));

    let prior = TrainedPrior::load(&out, Device::Cpu).unwrap();
    let report = evaluate(&prior, &data, "sphere", &EvalOptions::for_prior(&prior), &mut |_, _| {}).unwrap();
    eprintln!("tiny prior on held-out spheres: {report:?}");
    assert_eq!((report.shapes, report.parts), (4, 16));
    assert!(report.denoised_iou > report.noisy_iou + 0.05, "{report:?}");
    // The same evaluation twice gives the same figures.
    let again = evaluate(&prior, &data, "sphere", &EvalOptions::for_prior(&prior), &mut |_, _| {}).unwrap();
    assert_eq!(report, again);
}

fn largest_difference(a: &[(String, Vec<f32>)], b: &[(String, Vec<f32>)]) -> (String, f32) {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|((name, x), (_, y))| (name.clone(), x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max)))
        .fold((String::new(), 0.0f32), |worst, d| if d.1 > worst.1 { d } else { worst })
}

/// The tiny preset with every epoch's shapes turned and stretched.
const TINY_AUGMENTED: &str = "\naugment = { rotate = 180.0, stretch = 0.3 }\n";

#[test]
fn an_interrupted_training_resumes_to_the_same_weights() {
    let augmented_text = format!("{TINY}{TINY_AUGMENTED}");
    let augmented = PriorConfig::from_toml_str(&augmented_text, "tiny-augmented.toml").unwrap();
    assert!(augmented.training.augment.is_some());
    let data = dataset("resume", 8, tiny().points);
    let mut finals = Vec::new();
    for (name, config, text) in [("plain", tiny(), TINY), ("augmented", augmented, &augmented_text[..])] {
        let straight = Location::parse(&format!("memory://prior-training-resume/{name}-straight")).unwrap();
        train(&config, text, &data, &straight, &options(3), &mut |_| {}).unwrap();
        let resumed = Location::parse(&format!("memory://prior-training-resume/{name}-resumed")).unwrap();
        train(&config, text, &data, &resumed, &options(1), &mut |_| {}).unwrap();
        let mut started_at = None;
        let summary = train(&config, text, &data, &resumed, &options(3), &mut |e| {
            if let TrainEvent::Start { epoch, .. } = e {
                started_at = Some(*epoch);
            }
        })
        .unwrap();
        assert_eq!((started_at, summary.resumed_from, summary.epochs_run), (Some(1), 1, 2));
        // An augmented epoch draws its turns and stretches from (seed, epoch) alone.
        let (tensor, worst) = largest_difference(&weights(&straight), &weights(&resumed));
        assert!(worst < 1e-5, "{name}: {tensor} differs by {worst}");
        // A finished checkpoint is not retrained.
        let again = train(&config, text, &data, &resumed, &options(3), &mut |_| {}).unwrap();
        assert_eq!(again.epochs_run, 0);
        finals.push(weights(&straight));
    }
    let (tensor, worst) = largest_difference(&finals[0], &finals[1]);
    assert!(worst > 1e-3, "augmented training moved no weight ({tensor} by {worst})");
}

#[test]
fn checkpoints_of_another_preset_or_damaged_ones_are_refused_and_kept() {
    let config = tiny();
    let data = dataset("refuse", 6, config.points);
    let out = Location::parse("memory://prior-training-refuse/prior").unwrap();
    train(&config, TINY, &data, &out, &options(1), &mut |_| {}).unwrap();
    let before = out.get(CHECKPOINT_FILE).unwrap().unwrap();

    // Another preset into the same location: refused, nothing overwritten.
    let other_text = TINY.replace("name = \"tiny\"", "name = \"tiny-wide\"").replace("out = 32", "out = 48");
    let other = PriorConfig::from_toml_str(&other_text, "tiny-wide.toml").unwrap();
    let err = train(&other, &other_text, &data, &out, &options(1), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("preset 'tiny', not 'tiny-wide'") && err.contains("nothing was overwritten"), "{err}");
    assert_eq!(out.get(CHECKPOINT_FILE).unwrap().unwrap(), before);

    // Weights of one preset under the header of another: refused when loading.
    let mut checkpoint = Checkpoint::read(&out).unwrap().unwrap();
    checkpoint.preset_text = other_text.clone();
    checkpoint.config = other.clone();
    let mixed = Location::parse("memory://prior-training-refuse/mixed").unwrap();
    checkpoint.write(&mixed).unwrap();
    let err = TrainedPrior::load(&mixed, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("mixed/prior.safetensors") && err.contains("preset 'tiny-wide'"), "{err}");

    // Truncated, or not ours at all.
    for (name, bytes) in [
        ("truncated", before.slice(0..before.len() / 2)),
        ("garbage", bytes::Bytes::from_static(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all")),
    ] {
        let loc = Location::parse(&format!("memory://prior-training-refuse/{name}")).unwrap();
        loc.put(CHECKPOINT_FILE, bytes).unwrap();
        let err = TrainedPrior::load(&loc, Device::Cpu).unwrap_err().to_string();
        assert!(err.contains(&format!("{name}/prior.safetensors")), "{err}");
        // Training into a damaged checkpoint's location refuses too, and keeps it.
        assert!(train(&config, TINY, &data, &loc, &options(1), &mut |_| {}).is_err());
    }
    let missing = Location::parse("memory://prior-training-refuse/none").unwrap();
    let err = TrainedPrior::load(&missing, Device::Cpu).unwrap_err();
    assert!(matches!(err, PriorError::NoCheckpoint { .. }), "{err}");
}

#[test]
fn bad_training_data_gets_clear_errors() {
    let config = tiny();
    // Shapes sampled with fewer points than the preset needs.
    let data = dataset("few-points", 4, 200);
    let out = Location::parse("memory://prior-training-few/prior").unwrap();
    let err = train(&config, TINY, &data, &out, &options(1), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("shape 's0") && err.contains("200 points") && err.contains("needs exactly 256"), "{err}");
    assert!(!out.exists(CHECKPOINT_FILE).unwrap());

    // A category with shapes but no human or component segmentations.
    let root = Location::parse("memory://prior-training-noseg/data").unwrap();
    let mut w = DatasetWriter::create(&root).unwrap();
    w.add_shape(shape(0, 256).0).unwrap();
    w.commit(Manifest::default()).unwrap();
    let err =
        train(&config, TINY, &Dataset::open(&root).unwrap(), &out, &options(1), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("'sphere' has no human or component segmentations"), "{err}");
}

#[test]
fn a_trained_prior_is_frozen_and_runs_like_a_fresh_network() {
    let config = tiny();
    let data = dataset("frozen", 6, config.points);
    let out = Location::parse("memory://prior-training-frozen/prior").unwrap();
    train(&config, TINY, &data, &out, &options(1), &mut |_| {}).unwrap();
    let prior = TrainedPrior::load(&out, Device::Cpu).unwrap();
    assert!(prior.vs.trainable_variables().iter().all(|v| !v.requires_grad()));
    // Loading built the same architecture a fresh network from the preset has.
    let fresh = nn::VarStore::new(Device::Cpu);
    let _ = PartPrior::new(&fresh.root(), &config);
    let mut names: Vec<String> = fresh.variables().into_keys().collect();
    let mut loaded: Vec<String> = prior.vs.variables().into_keys().collect();
    names.sort();
    loaded.sort();
    assert_eq!(names, loaded);
}
