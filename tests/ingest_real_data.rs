//! Ingest of every real collection in ../shared/data, with counts and labels checked
//! against the source files.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test
use std::collections::BTreeSet;

use coseg_ingest::{Format, IngestOptions, OnError, ingest};
use coseg_store::{Dataset, Location, SegmentationKind};
use coseg_tests::shared_data;

fn options(points: usize) -> IngestOptions {
    IngestOptions { points, ..IngestOptions::default() }
}

#[test]
fn coseg_chairs_and_tele_aliens() {
    let Some(root) = shared_data("coseg") else { return };
    let out = Location::parse("memory://real-coseg/out").unwrap();
    let summary = ingest(Format::Coseg, &root, &out, &options(512), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["chairs"], 22);
    assert_eq!(summary.categories["tele-aliens"], 5);
    let ds = Dataset::open(&out).unwrap();
    let shapes = ds.read_shapes("Chairs").unwrap();
    let segs = ds.read_segmentations("chairs").unwrap();
    assert_eq!((shapes.len(), segs.len()), (22, 22));
    for (shape, seg) in shapes.iter().zip(&segs) {
        assert_eq!(shape.shape_id, seg.shape_id);
        assert_eq!(shape.points.len(), 512);
        let faces = seg.element_labels.as_ref().unwrap();
        assert_eq!(faces.len(), shape.element_count as usize);
        // Each point's label is its source face's label.
        for (&face, &label) in shape.source_index.iter().zip(&seg.point_labels) {
            assert_eq!(faces[face as usize], label);
        }
        let labels: BTreeSet<i32> = seg.point_labels.iter().copied().collect();
        assert!(labels.is_subset(&BTreeSet::from([1, 2, 3])), "{labels:?}");
        assert_eq!(seg.kind, SegmentationKind::GroundTruth);
    }
    // Face counts straight from the file headers.
    let header = std::fs::read_to_string(root.join("chairs/shapes/101.off")).unwrap();
    let faces: u32 = header.lines().nth(1).unwrap().split_whitespace().nth(1).unwrap().parse().unwrap();
    assert_eq!(shapes.iter().find(|s| s.shape_id == "101").unwrap().element_count, faces);
    // Numeric ids sort as numbers.
    assert_eq!(shapes[0].shape_id, "0");
    assert_eq!(shapes[1].shape_id, "1");
}

#[test]
fn labeled_psb_keeps_part_names() {
    let Some(root) = shared_data("labeled_psb") else { return };
    let out = Location::parse("memory://real-lpsb/out").unwrap();
    let summary = ingest(Format::LabeledPsb, &root, &out, &options(256), &mut |_| {}).unwrap();
    assert_eq!(summary.shapes, 60);
    assert_eq!(summary.categories.keys().cloned().collect::<Vec<_>>(), vec!["Airplane", "Chair", "Table"]);
    let segs = Dataset::open(&out).unwrap().read_segmentations("chair").unwrap();
    let first = &segs[0];
    assert_eq!(first.shape_id, "101");
    let names = first.label_names.as_ref().unwrap();
    assert!(names.contains(&"support".to_string()), "{names:?}");
    let max_label = *first.point_labels.iter().max().unwrap() as usize;
    assert!(max_label < names.len());
}

#[test]
fn psb_keeps_every_human_segmentation_and_names_categories_by_id() {
    let Some(root) = shared_data("psb") else { return };
    let out = Location::parse("memory://real-psb/out").unwrap();
    let summary = ingest(Format::Psb, &root, &out, &options(256), &mut |_| {}).unwrap();
    assert_eq!(summary.categories.get("Chair"), Some(&20));
    assert_eq!(summary.categories.get("Airplane"), Some(&20));
    assert_eq!(summary.categories.get("Table"), Some(&20));
    let segs = Dataset::open(&out).unwrap().read_segmentations("chair").unwrap();
    let of_101: Vec<_> = segs.iter().filter(|s| s.shape_id == "101").collect();
    let files = std::fs::read_dir(root.join("seg/101")).unwrap().count();
    assert_eq!(of_101.len(), files);
    assert!(of_101.iter().all(|s| s.kind == SegmentationKind::Human));
    assert_eq!(of_101[0].segmentation_id, "human-0");
    assert_eq!(of_101[2].segmentation_id, "human-2"); // numeric order, not 0, 1, 10
}

#[test]
fn shapenet_part_caps_v0_normal() {
    let Some(root) = shared_data("shapenet_part/shapenetcore_partanno_segmentation_benchmark_v0_normal") else {
        return;
    };
    let out = Location::parse("memory://real-shapenet/out").unwrap();
    let summary = ingest(Format::ShapenetPart, &root, &out, &options(2048), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["Cap"], 16);
    let ds = Dataset::open(&out).unwrap();
    let shapes = ds.read_shapes("cap").unwrap();
    assert!(shapes.iter().all(|s| s.source_element == "point" && s.normals.is_some()));
    let labels: BTreeSet<i32> =
        ds.read_segmentations("cap").unwrap().iter().flat_map(|s| s.point_labels.clone()).collect();
    assert_eq!(labels, BTreeSet::from([6, 7]));
}

#[test]
fn too_many_points_for_a_cloud_is_skipped_with_its_reason() {
    let Some(root) = shared_data("shapenet_part/shapenetcore_partanno_segmentation_benchmark_v0_normal") else {
        return;
    };
    let out = Location::parse("memory://real-shapenet-skip/out").unwrap();
    // Cap clouds have 2,329–2,792 points: at 2,500 some are too small.
    let opts = IngestOptions { points: 2500, on_error: OnError::Skip, ..IngestOptions::default() };
    let summary = ingest(Format::ShapenetPart, &root, &out, &opts, &mut |_| {}).unwrap();
    assert!(!summary.skipped.is_empty() && summary.shapes > 0);
    assert!(summary.skipped[0].reason.contains("fewer than the 2500 requested"), "{:?}", summary.skipped[0]);
    let manifest = Dataset::open(&out).unwrap().manifest().clone();
    assert_eq!(manifest.skipped, summary.skipped);
    // With --on-error fail the same input stops, and writes nothing.
    let out2 = Location::parse("memory://real-shapenet-fail/out").unwrap();
    let fail = IngestOptions { points: 2500, ..IngestOptions::default() };
    assert!(ingest(Format::ShapenetPart, &root, &out2, &fail, &mut |_| {}).is_err());
    assert!(out2.list("").unwrap().is_empty());
}

#[test]
fn ingest_is_deterministic_for_a_seed() {
    let Some(root) = shared_data("coseg/tele-aliens") else { return };
    let a = Location::parse("memory://det-a/out").unwrap();
    let b = Location::parse("memory://det-b/out").unwrap();
    ingest(Format::Coseg, &root, &a, &options(300), &mut |_| {}).unwrap();
    ingest(Format::Coseg, &root, &b, &options(300), &mut |_| {}).unwrap();
    let read = |l: &Location| Dataset::open(l).unwrap().read_shapes("tele-aliens").unwrap();
    assert_eq!(read(&a), read(&b));
}

#[test]
fn psb_chair_human_segmentations_become_prior_training_parts() {
    let Some(root) = shared_data("psb") else { return };
    let out = Location::parse("memory://real-psb-prior/out").unwrap();
    let opts = IngestOptions { points: 256, categories: vec!["chair".into()], ..IngestOptions::default() };
    ingest(Format::Psb, &root, &out, &opts, &mut |_| {}).unwrap();
    let ds = Dataset::open(&out).unwrap();
    let held_out: Vec<String> = (111..=120).map(|i| i.to_string()).collect();
    let set = coseg_prior::TrainingSet::from_dataset(
        &ds,
        "Chair",
        coseg_prior::PartRules { min_points: 8, unions_of_copies: false },
        &|id| !held_out.iter().any(|h| h == id),
    )
    .unwrap();
    assert_eq!(set.shapes.len(), 10);
    // Several people segmented each chair into several parts.
    assert!(set.samples.len() > 10 * 10, "{} parts", set.samples.len());
    assert!(set.samples.iter().all(|s| s.indicator.iter().filter(|&&b| b).count() >= 8));
    assert!(set.samples.iter().all(|s| s.segmentation_id.starts_with("human-")));
}

#[test]
fn psb_human_disagreement_is_the_benchmarks_own_figure() {
    // The figures from the PSB files: 1 − RI between pairs of one mesh's human
    // segmentations, on faces, averaged per mesh, then per category.
    let Some(root) = shared_data("psb") else { return };
    let out = Location::parse("memory://real-psb-humans/out").unwrap();
    ingest(Format::Psb, &root, &out, &options(256), &mut |_| {}).unwrap();
    let report = coseg_eval::human_agreement(&Dataset::open(&out).unwrap()).unwrap();
    for (category, expected) in [("Airplane", 0.0917), ("Chair", 0.0889), ("Table", 0.0933)] {
        let c = &report.categories[category];
        assert_eq!(c.meshes, 20, "{category}");
        assert!((c.ri_error - expected).abs() < 5e-5, "{category}: {} vs {expected}", c.ri_error);
    }
}
