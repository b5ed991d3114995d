//! Label transfer on real data: the ground truth's own point labels, carried back to every
//! face of the COSEG meshes and every point of the ShapeNet caps, must reproduce the
//! ground truth's element labels almost everywhere; `coseg_export` writes them as the
//! benchmarks' own `.seg` files.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use coseg_eval::{Elements, EvalOptions, FaceTransfer, element_labels, evaluate};
use coseg_export::{ExportOptions, export};
use coseg_ingest::{Format, IngestOptions, ingest, read_source_geometry};
use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind};
use coseg_tests::shared_data;

/// The ground truth as if it were a prediction (kind `predicted`), beside the truth.
fn truth_as_prediction(truth: &Dataset, category: &str, at: &str) -> Dataset {
    let at = Location::parse(at).unwrap();
    let mut w = DatasetWriter::create(&at).unwrap();
    for shape in truth.read_shapes(category).unwrap() {
        w.add_shape(shape).unwrap();
    }
    for mut s in truth.read_segmentations(category).unwrap() {
        if s.kind == SegmentationKind::GroundTruth {
            s.kind = SegmentationKind::Predicted;
            s.element_labels = None;
            w.add_segmentation(s).unwrap();
        }
    }
    w.commit(Manifest::default()).unwrap();
    Dataset::open(&at).unwrap()
}

fn agreement(a: &[i32], b: &[i32]) -> f64 {
    a.iter().zip(b).filter(|(x, y)| x == y).count() as f64 / a.len() as f64
}

#[test]
fn coseg_faces_get_back_their_own_labels() {
    let Some(root) = shared_data("coseg") else { return };
    let truth_at = Location::parse("memory://transfer/coseg").unwrap();
    let options = IngestOptions { points: 2048, categories: vec!["chairs".into()], ..IngestOptions::default() };
    ingest(Format::Coseg, &root, &truth_at, &options, &mut |_| {}).unwrap();
    let truth = Dataset::open(&truth_at).unwrap();
    let pred = truth_as_prediction(&truth, "chairs", "memory://transfer/coseg-pred");
    let faces = EvalOptions { elements: Elements::Faces, ..EvalOptions::default() };
    let chairs = &evaluate(&pred, &truth, &faces).unwrap().categories["chairs"];
    let area = EvalOptions { area_weighted: true, ..faces.clone() };
    let by_area = &evaluate(&pred, &truth, &area).unwrap().categories["chairs"];
    let nearest = EvalOptions { transfer: FaceTransfer::Nearest, ..faces.clone() };
    let by_nearest = &evaluate(&pred, &truth, &nearest).unwrap().categories["chairs"];
    let surface = EvalOptions { transfer: FaceTransfer::Surface, ..faces.clone() };
    let by_surface = &evaluate(&pred, &truth, &surface).unwrap().categories["chairs"];
    eprintln!(
        "COSEG chairs, ground-truth points carried back to faces: 1 − RI {:.4} (area-weighted {:.4}), accuracy {:?}; \
         nearest point instead: {:.4}, accuracy {:?}; nearest along the surface: {:.4}",
        chairs.ri_error,
        by_area.ri_error,
        chairs.accuracy,
        by_nearest.ri_error,
        by_nearest.accuracy,
        by_surface.ri_error
    );
    let mut worst: Vec<(f64, String, usize)> =
        chairs.per_shape.iter().map(|s| (s.ri_error, s.shape_id.clone(), s.points)).collect();
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    eprintln!("worst shapes (1 − RI, id, faces): {:?}", &worst[..5]);
    assert_eq!(chairs.shapes, 22);
    // Points land on the larger faces; the small faces packed along part boundaries have
    // none. Their nearest point is often across the boundary: with 2048 points that rule
    // gives 1 − RI 0.067 over faces, 0.006 weighted by area (the wrong faces are tiny).
    // Spread along the surface, with a toll on folds, labels stay on their side of the
    // crease between parts (measured: see the README of bench/).
    assert!(by_nearest.ri_error < 0.08 && by_area.ri_error < 0.01, "{} {}", by_nearest.ri_error, by_area.ri_error);
    // Measured: 0.0485 along the surface against 0.0671 nearest (0.0482 with twice the toll:
    // the figure hardly depends on it); harmonic shares (the default) 0.0420, where the
    // labels' pulls balance rather than halfway along the nearest paths.
    assert!(
        by_surface.ri_error < 0.8 * by_nearest.ri_error,
        "surface {} nearest {}",
        by_surface.ri_error,
        by_nearest.ri_error
    );
    assert!(
        chairs.ri_error < 0.95 * by_surface.ri_error,
        "harmonic {} surface {}",
        chairs.ri_error,
        by_surface.ri_error
    );
    assert!(chairs.accuracy.unwrap() > 0.97);

    let out = tempfile::tempdir().unwrap();
    let written = export(&pred, out.path(), &ExportOptions::default()).unwrap();
    assert_eq!(written[0].shapes, 22);
    let gt = truth.read_segmentations("chairs").unwrap();
    for shape in truth.read_shapes("chairs").unwrap().iter().take(3) {
        let seg = std::fs::read_to_string(out.path().join(format!("chairs/{}.seg", shape.shape_id))).unwrap();
        let written: Vec<i32> = seg.lines().map(|l| l.parse::<i32>().unwrap() - 1).collect();
        let t = gt.iter().find(|s| s.shape_id == shape.shape_id && s.kind == SegmentationKind::GroundTruth).unwrap();
        let faces = t.element_labels.as_ref().unwrap();
        assert_eq!(written.len(), faces.len());
        // The written .seg counts from 1 like COSEG's; the labels are the transfer's, exactly.
        let mesh = read_source_geometry(&shape.source_uri).unwrap();
        assert_eq!(
            written,
            element_labels(shape, &mesh, &t.point_labels, FaceTransfer::default()).unwrap(),
            "{}",
            shape.shape_id
        );
        // Per face the transfer is right on 93–97% of these chairs' faces (the nearest rule:
        // 92–95%; the tiny boundary faces again); the category-wide figure is checked above.
        assert!(agreement(&written, faces) > 0.92, "{}: {}", shape.shape_id, agreement(&written, faces));
    }
}

#[test]
fn shapenet_cap_points_get_back_their_own_labels() {
    let Some(root) = shared_data("shapenet_part/shapenetcore_partanno_segmentation_benchmark_v0_normal") else {
        return;
    };
    let truth_at = Location::parse("memory://transfer/caps").unwrap();
    ingest(
        Format::ShapenetPart,
        &root,
        &truth_at,
        &IngestOptions { points: 2048, ..IngestOptions::default() },
        &mut |_| {},
    )
    .unwrap();
    let truth = Dataset::open(&truth_at).unwrap();
    let pred = truth_as_prediction(&truth, "cap", "memory://transfer/caps-pred");
    let gt = truth.read_segmentations("cap").unwrap();
    let mut worst: f64 = 1.0;
    for shape in pred.read_shapes("cap").unwrap() {
        let cloud = read_source_geometry(&shape.source_uri).unwrap();
        let labels = &gt.iter().find(|s| s.shape_id == shape.shape_id).unwrap();
        let back = element_labels(&shape, &cloud, &labels.point_labels, FaceTransfer::default()).unwrap();
        worst = worst.min(agreement(&back, labels.element_labels.as_ref().unwrap()));
    }
    eprintln!("ShapeNet caps, 2048 of ~2,500 points carried back to all: worst agreement {worst:.4}");
    assert!(worst > 0.97, "{worst}");
    let out = tempfile::tempdir().unwrap();
    export(&pred, out.path(), &ExportOptions { ply: false, ..ExportOptions::default() }).unwrap();
    let first = &pred.read_shapes("cap").unwrap()[0];
    let seg = std::fs::read_to_string(out.path().join(format!("cap/{}.seg", first.shape_id))).unwrap();
    assert_eq!(seg.lines().count(), first.element_count as usize, "one label per original point");
}

#[test]
fn meshcnn_sets_get_back_their_own_labels_on_faces_and_edges() {
    let Some(root) = shared_data("meshcnn_coseg") else { return };
    let truth_at = Location::parse("memory://transfer/meshcnn").unwrap();
    let options = IngestOptions { points: 2048, ..IngestOptions::default() };
    let summary = ingest(Format::Meshcnn, &root, &truth_at, &options, &mut |_| {}).unwrap();
    let counts: Vec<(&str, usize)> = summary.categories.iter().map(|(c, n)| (c.as_str(), *n)).collect();
    assert_eq!(counts, vec![("coseg_aliens", 169), ("coseg_chairs", 337), ("coseg_vases", 252)]);
    let truth = Dataset::open(&truth_at).unwrap();
    // Most meshes have 1,000 faces (aliens 1,500); two chairs have 996, five aliens 1,499.
    for (category, faces, labels) in [("coseg_chairs", 1000, 3), ("coseg_vases", 1000, 4), ("coseg_aliens", 1500, 4)] {
        let shapes = truth.read_shapes(category).unwrap();
        for s in &shapes {
            let text = std::fs::read_to_string(&s.source_uri).unwrap();
            assert_eq!(
                s.element_count as usize,
                text.lines().filter(|l| l.starts_with("f ")).count(),
                "{}",
                s.shape_id
            );
        }
        let typical = shapes.iter().filter(|s| s.element_count == faces).count();
        assert!(typical + 5 >= shapes.len(), "{category}: {typical} of {} shapes have {faces} faces", shapes.len());
        let segs = truth.read_segmentations(category).unwrap();
        let used: std::collections::BTreeSet<i32> = segs.iter().flat_map(|s| s.point_labels.iter().copied()).collect();
        assert_eq!(used, (1..=labels).collect(), "{category}");
        let pred = truth_as_prediction(&truth, category, &format!("memory://transfer/meshcnn-{category}"));
        let mut line = format!("{category}, ground-truth points back on the mesh (1 − RI):");
        for on in [Elements::Faces, Elements::Edges] {
            let mut scores = Vec::new();
            for transfer in [FaceTransfer::Nearest, FaceTransfer::Surface, FaceTransfer::Harmonic] {
                let options = EvalOptions { elements: on, transfer, ..EvalOptions::default() };
                let score = &evaluate(&pred, &truth, &options).unwrap().categories[category];
                assert_eq!(score.shapes, shapes.len());
                line += &format!(" {on:?} {transfer:?} {:.4};", score.ri_error);
                scores.push(score.ri_error);
            }
            // Boundary edges (an edge takes one of its faces' labels) are the floor on edges.
            let bound = if on == Elements::Faces { 0.02 } else { 0.05 };
            for along in &scores[1..] {
                assert!(*along < bound && *along < scores[0], "{category} {on:?}: {scores:?}");
            }
        }
        eprintln!("{line}");
    }
}
