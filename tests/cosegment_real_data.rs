//! The prior → co-segmentation → evaluation path on real data: a prior trained (briefly) on
//! the PSB chairs' human segmentations co-segments COSEG chairs, and the evaluator's Rand
//! Index agrees with a pairwise count over the stored labels. Quality is measured by the
//! benchmarks, not here: these runs are a few steps long.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
use coseg_ingest::{Format, IngestOptions, ingest};
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_store::{Dataset, Location, SegmentationKind};
use coseg_tests::{repo_root, shared_data};

fn pairwise_ri(a: &[i32], b: &[i32]) -> f64 {
    let (mut agree, mut pairs) = (0u64, 0u64);
    for i in 0..a.len() {
        for j in i + 1..a.len() {
            agree += u64::from((a[i] == a[j]) == (b[i] == b[j]));
            pairs += 1;
        }
    }
    agree as f64 / pairs as f64
}

#[test]
fn psb_prior_cosegments_coseg_chairs_and_the_rand_index_checks_out() {
    let (Some(psb), Some(coseg)) = (shared_data("psb"), shared_data("coseg")) else { return };
    let opts =
        |category: &str| IngestOptions { points: 256, categories: vec![category.into()], ..IngestOptions::default() };
    let psb_data = Location::parse("memory://real-coseg-flow/psb").unwrap();
    ingest(Format::Psb, &psb, &psb_data, &opts("chair"), &mut |_| {}).unwrap();
    let chairs = Location::parse("memory://real-coseg-flow/coseg").unwrap();
    ingest(Format::Coseg, &coseg, &chairs, &opts("chairs"), &mut |_| {}).unwrap();

    let tiny_path = repo_root().join("crates/prior/tests/fixtures/prior-tiny.toml");
    let tiny_text = std::fs::read_to_string(&tiny_path).unwrap();
    let tiny = PriorConfig::from_toml_str(&tiny_text, "prior-tiny.toml").unwrap();
    let prior_at = Location::parse("memory://real-coseg-flow/prior").unwrap();
    let options = TrainOptions { category: "chair".into(), holdout: 0.25, epochs: Some(1) };
    train(&tiny, &tiny_text, &Dataset::open(&psb_data).unwrap(), &prior_at, &options, &mut |_| {}).unwrap();
    let prior = TrainedPrior::load(&prior_at, coseg_nn::tch::Device::Cpu).unwrap();

    let config = CosegConfig::from_file(&repo_root().join("configs/coseg-fast.toml")).unwrap();
    let truth = Dataset::open(&chairs).unwrap();
    let shapes: Vec<String> = truth.read_shapes("chairs").unwrap().into_iter().take(6).map(|s| s.shape_id).collect();
    let options =
        CosegOptions { category: "chairs".into(), shapes: shapes.clone(), epochs: Some(2), ..Default::default() };
    let result = cosegment(&prior, &truth, &config, &options, &mut |_| {}).unwrap();
    assert_eq!(result.shape_ids, shapes);
    assert!(result.parts_per_shape.iter().all(|&p| (1..=3).contains(&p)));
    let pred_at = Location::parse("memory://real-coseg-flow/pred").unwrap();
    write_result(&result, &pred_at, &serde_json::json!({"stage": "test"})).unwrap();

    let pred = Dataset::open(&pred_at).unwrap();
    let report = coseg_eval::evaluate(&pred, &truth, None).unwrap();
    let score = &report.categories["chairs"];
    assert_eq!((score.shapes, score.truth_shapes, score.missing.len()), (6, 22, 16), "partial coverage is reported");
    let gt = truth.read_segmentations("chairs").unwrap();
    for s in &score.per_shape {
        let labels = &result.labels[result.shape_ids.iter().position(|id| *id == s.shape_id).unwrap()];
        let t = gt.iter().find(|g| g.shape_id == s.shape_id && g.kind == SegmentationKind::GroundTruth).unwrap();
        let expected = 1.0 - pairwise_ri(labels, &t.point_labels);
        assert!((s.ri_error - expected).abs() < 1e-9, "{}: {} vs {expected}", s.shape_id, s.ri_error);
    }
    eprintln!(
        "COSEG chairs {shapes:?} after a 1-epoch prior and 2 co-segmentation epochs: 1 − RI {:.3}",
        score.ri_error
    );
}
