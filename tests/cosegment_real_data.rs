//! The prior → co-segmentation → evaluation path on real data: a prior trained (briefly) on
//! the PSB chairs' human segmentations co-segments COSEG chairs, and the evaluator's Rand
//! Index agrees with a pairwise count over the stored labels. Quality is measured by the
//! benchmarks, not here: these runs are a few steps long.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
use coseg_eval::{Elements, EvalOptions};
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
    let options = TrainOptions { category: "chair".into(), holdout: 0.25, epochs: Some(1), second_thread: false };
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
    let report = coseg_eval::evaluate(&pred, &truth, &coseg_eval::EvalOptions::default()).unwrap();
    let score = &report.categories["chairs"];
    assert_eq!((score.shapes, score.truth_shapes, score.missing.len()), (6, 22, 16), "partial coverage is reported");
    let gt = truth.read_segmentations("chairs").unwrap();
    for s in &score.per_shape {
        let labels = &result.labels[result.shape_ids.iter().position(|id| *id == s.shape_id).unwrap()];
        let t = gt.iter().find(|g| g.shape_id == s.shape_id && g.kind == SegmentationKind::GroundTruth).unwrap();
        let expected = 1.0 - pairwise_ri(labels, &t.point_labels);
        assert!((s.ri_error - expected).abs() < 1e-9, "{}: {} vs {expected}", s.shape_id, s.ri_error);
    }
    // On faces (the COSEG protocol): the point labels carried back to every face of the
    // original meshes, checked against a pairwise count over the faces.
    let faces = EvalOptions { elements: Elements::Faces, ..EvalOptions::default() };
    let on_faces = &coseg_eval::evaluate(&pred, &truth, &faces).unwrap().categories["chairs"];
    let stored = pred.read_shapes("chairs").unwrap();
    for s in on_faces.per_shape.iter().take(2) {
        let shape = stored.iter().find(|r| r.shape_id == s.shape_id).unwrap();
        let mesh = coseg_ingest::read_source_geometry(&shape.source_uri).unwrap();
        let labels = &result.labels[result.shape_ids.iter().position(|id| *id == s.shape_id).unwrap()];
        let on_mesh = coseg_eval::element_labels(shape, &mesh, labels, coseg_eval::FaceTransfer::default()).unwrap();
        let t = gt.iter().find(|g| g.shape_id == s.shape_id && g.kind == SegmentationKind::GroundTruth).unwrap();
        let truth_faces = t.element_labels.as_ref().unwrap();
        assert_eq!((s.points, on_mesh.len()), (truth_faces.len(), truth_faces.len()));
        let expected = 1.0 - pairwise_ri(&on_mesh, truth_faces);
        assert!((s.ri_error - expected).abs() < 1e-9, "{}: {} vs {expected}", s.shape_id, s.ri_error);
    }
    // Label transfer: the same face labels written as COSEG .seg files (labels from 1).
    let exported = tempfile::tempdir().unwrap();
    let written = coseg_export::export(&pred, exported.path(), &coseg_export::ExportOptions::default()).unwrap();
    assert_eq!(written[0].shapes, 6);
    for s in on_faces.per_shape.iter().take(2) {
        let seg = std::fs::read_to_string(exported.path().join(format!("chairs/{}.seg", s.shape_id))).unwrap();
        let labels: Vec<i32> = seg.lines().map(|l| l.parse().unwrap()).collect();
        assert_eq!(labels.len(), s.points, "{}: one label per face", s.shape_id);
        assert!(labels.iter().all(|&l| l >= 1));
    }
    let weighted = EvalOptions { area_weighted: true, ..faces };
    let by_area = &coseg_eval::evaluate(&pred, &truth, &weighted).unwrap().categories["chairs"];
    assert!(by_area.area_weighted && (by_area.ri_error - on_faces.ri_error).abs() > 1e-6);
    eprintln!(
        "COSEG chairs on faces: 1 − RI {:.3}, area-weighted {:.3}; category-wide accuracy {:?}, mIoU {:?}",
        on_faces.ri_error, by_area.ri_error, score.accuracy, score.miou
    );
    eprintln!(
        "COSEG chairs {shapes:?} after a 1-epoch prior and 2 co-segmentation epochs: 1 − RI {:.3}",
        score.ri_error
    );
}
