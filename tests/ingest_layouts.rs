//! Layouts with no real copy at hand, written here in their real form: ShapeNet part v0,
//! ComplementMe components, folders of OBJ/PLY meshes; plus synth's determinism.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test

use std::path::Path;

use coseg_ingest::formats::complementme::{ComponentInput, write_complementme};
use coseg_ingest::{Format, IngestOptions, OnError, ingest};
use coseg_store::{Dataset, Location, SegmentationKind};

fn options(points: usize) -> IngestOptions {
    IngestOptions { points, ..IngestOptions::default() }
}

fn grid_points(n: usize, x0: f32) -> Vec<[f32; 3]> {
    (0..n).map(|i| [x0 + (i % 10) as f32 * 0.1, (i / 10) as f32 * 0.1, ((i * 7) % 5) as f32 * 0.05]).collect()
}

#[test]
fn shapenet_part_v0_layout() {
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path();
    std::fs::write(root.join("synsetoffset2category.txt"), "Airplane\t02691156\nCap\t02954340\n").unwrap();
    let synset = root.join("02954340");
    std::fs::create_dir_all(synset.join("points")).unwrap();
    std::fs::create_dir_all(synset.join("points_label")).unwrap();
    std::fs::create_dir_all(root.join("train_test_split")).unwrap();
    std::fs::write(root.join("train_test_split/shuffled_test_file_list.json"), r#"["shape_data/02954340/a1"]"#)
        .unwrap();
    for id in ["a1", "b2"] {
        let pts = grid_points(300, 0.0);
        let text: String = pts.iter().map(|p| format!("{} {} {}\n", p[0], p[1], p[2])).collect();
        std::fs::write(synset.join(format!("points/{id}.pts")), text).unwrap();
        let labels: String = (0..300).map(|i| if i < 150 { "1\n" } else { "2\n" }).collect();
        std::fs::write(synset.join(format!("points_label/{id}.seg")), labels).unwrap();
    }
    let out = Location::parse("memory://layout-v0/out").unwrap();
    let summary = ingest(Format::ShapenetPart, root, &out, &options(128), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["Cap"], 2); // Airplane is listed but absent: not an error
    let ds = Dataset::open(&out).unwrap();
    let shapes = ds.read_shapes("cap").unwrap();
    let segs = ds.read_segmentations("cap").unwrap();
    for (shape, seg) in shapes.iter().zip(&segs) {
        assert_eq!(shape.source_element, "point");
        for (&src, &label) in shape.source_index.iter().zip(&seg.point_labels) {
            assert_eq!(label, if src < 150 { 1 } else { 2 });
        }
    }
    assert_eq!(shapes[0].split.as_deref(), Some("test")); // a1 is in shuffled_test_file_list.json
    assert_eq!(shapes[1].split, None);
    let test_only = IngestOptions { split: Some("test".into()), ..options(128) };
    let out_test = Location::parse("memory://layout-v0/test").unwrap();
    let summary = ingest(Format::ShapenetPart, root, &out_test, &test_only, &mut |_| {}).unwrap();
    assert_eq!(summary.shapes, 1);

    // A label file one line short is an error naming it.
    std::fs::write(synset.join("points_label/b2.seg"), "1\n".repeat(299)).unwrap();
    let err = ingest(Format::ShapenetPart, root, &out, &options(128), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("b2.seg:299: has 299 labels but the shape has 300 points"), "{err}");
}

#[test]
fn complementme_layout() {
    let dir = tempfile::tempdir().unwrap();
    let synset = dir.path().join("Chair");
    let components = vec![
        ComponentInput { md5: "f00d".into(), idx: 0, points: grid_points(100, 0.0), area: 2.0 },
        ComponentInput { md5: "f00d".into(), idx: 1, points: grid_points(100, 3.0), area: 1.0 },
        ComponentInput { md5: "beef".into(), idx: 0, points: grid_points(100, 0.0), area: 1.0 },
        ComponentInput { md5: "beef".into(), idx: 1, points: grid_points(100, 2.0), area: 1.0 },
        ComponentInput { md5: "beef".into(), idx: 2, points: grid_points(100, 4.0), area: 1.0 },
    ];
    write_complementme(&synset, &components).unwrap();
    let out = Location::parse("memory://layout-cm/out").unwrap();
    // Given the parent folder, each synset folder is a category.
    let summary = ingest(Format::ComplementMe, dir.path(), &out, &options(256), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["Chair"], 2);
    let segs = Dataset::open(&out).unwrap().read_segmentations("chair").unwrap();
    let beef = segs.iter().find(|s| s.shape_id == "beef").unwrap();
    assert_eq!(beef.kind, SegmentationKind::Component);
    let distinct: std::collections::BTreeSet<i32> = beef.point_labels.iter().copied().collect();
    assert_eq!(distinct, [0, 1, 2].into());
}

#[test]
fn meshes_folder_of_obj_and_ply_and_zero_area_skip() {
    let dir = tempfile::tempdir().unwrap();
    let cat = dir.path().join("mugs");
    std::fs::create_dir_all(&cat).unwrap();
    std::fs::write(cat.join("a.obj"), "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nf 1 2 3 4\nf 1 2 5\n").unwrap();
    std::fs::write(
        cat.join("b.ply"),
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
         element face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n",
    )
    .unwrap();
    // All corners on one line: zero area.
    std::fs::write(cat.join("c.off"), "OFF\n3 1 0\n0 0 0\n1 0 0\n2 0 0\n3 0 1 2\n").unwrap();
    std::fs::write(cat.join("notes.txt"), "not a mesh").unwrap();
    let out = Location::parse("memory://layout-meshes/out").unwrap();
    let err = ingest(Format::Meshes, &cat, &out, &options(64), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("c.off") && err.contains("zero surface area"), "{err}");
    let skip = IngestOptions { on_error: OnError::Skip, ..options(64) };
    let summary = ingest(Format::Meshes, &cat, &out, &skip, &mut |_| {}).unwrap();
    assert_eq!((summary.categories["mugs"], summary.skipped.len()), (2, 1));
    assert_eq!(summary.segmentations, 0);
}

fn tree_bytes(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            out.extend(tree_bytes(&p));
        } else {
            out.push((p.strip_prefix(dir).unwrap().display().to_string(), std::fs::read(&p).unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn synth_is_deterministic_and_ingests_as_both_layouts() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let opts = coseg_synth::SynthOptions { shapes: 3, seed: 11, ..Default::default() };
    coseg_synth::generate(a.path(), &opts).unwrap();
    coseg_synth::generate(b.path(), &opts).unwrap();
    assert_eq!(tree_bytes(a.path()), tree_bytes(b.path()));
    let out = Location::parse("memory://synth-both/out").unwrap();
    let summary = ingest(Format::Coseg, &a.path().join("coseg"), &out, &options(256), &mut |_| {}).unwrap();
    assert_eq!(summary.categories.len(), 4);
    let comp = Location::parse("memory://synth-both/components").unwrap();
    let summary =
        ingest(Format::Components, &a.path().join("components/chair"), &comp, &options(256), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["chair"], 3);
}

/// A closed octahedron as MeshCNN writes it: 6 vertices, 8 triangles, 12 edges.
fn octahedron_obj() -> String {
    let mut text =
        String::from("# OBJ File Generated by Meshlab\nv 1 0 0\nv -1 0 0\nv 0 1 0\nv 0 -1 0\nv 0 0 1\nv 0 0 -1\n");
    for f in ["1 3 5", "3 2 5", "2 4 5", "4 1 5", "3 1 6", "2 3 6", "4 2 6", "1 4 6"] {
        text.push_str(&format!("f {f}\n"));
    }
    text
}

#[test]
fn meshcnn_layout_faces_from_edges_and_edge_scores() {
    let dir = tempfile::tempdir().unwrap();
    let set = dir.path().join("coseg_octa");
    for split in ["train", "test"] {
        std::fs::create_dir_all(set.join(split)).unwrap();
    }
    std::fs::create_dir_all(set.join("seg")).unwrap();
    std::fs::write(set.join("train/0001.obj"), octahedron_obj()).unwrap();
    std::fs::write(set.join("test/0002.obj"), octahedron_obj()).unwrap();
    // MeshCNN's edge order on this file (1-based vertices): (1,3) (3,5) (1,5) (2,3) (2,5)
    // (2,4) (4,5) (1,4) (1,6) (3,6) (2,6) (4,6). Edges touching vertex 5 (z > 0) label 1,
    // touching 6 label 2; of the equator, (1,3) and (2,3) 1, (2,4) and (1,4) 2.
    let edges = ["1", "1", "1", "1", "1", "2", "1", "2", "2", "2", "2", "2"];
    std::fs::write(set.join("seg/0001.eseg"), edges.join("\n")).unwrap();
    std::fs::write(set.join("seg/0002.eseg"), edges.join("\n")).unwrap();
    let out = Location::parse("memory://layout-meshcnn/out").unwrap();
    let summary = ingest(Format::Meshcnn, dir.path(), &out, &options(200), &mut |_| {}).unwrap();
    assert_eq!(summary.categories["coseg_octa"], 2);
    let ds = Dataset::open(&out).unwrap();
    let shapes = ds.read_shapes("coseg_octa").unwrap();
    assert_eq!(shapes.iter().map(|s| s.split.as_deref()).collect::<Vec<_>>(), vec![Some("train"), Some("test")]);
    let segs = ds.read_segmentations("coseg_octa").unwrap();
    // Faces take the label two of their three edges carry: the upper face (2,4,5) has edges
    // 2, 1, 1 → 1, the lower face (3,1,6) 1, 2, 2 → 2.
    assert_eq!(segs[0].element_labels.as_deref(), Some(&[1, 1, 1, 1, 2, 2, 2, 2][..]));
    assert_eq!(segs[0].kind, SegmentationKind::GroundTruth);

    // The truth as a prediction scores 0 on faces; on edges, each edge takes its faces'
    // label, so only the equator edges whose label differs from both faces' can disagree.
    let pred_at = Location::parse("memory://layout-meshcnn/pred").unwrap();
    let mut w = coseg_store::DatasetWriter::create(&pred_at).unwrap();
    for s in &shapes {
        w.add_shape(s.clone()).unwrap();
    }
    for mut s in segs.clone() {
        s.kind = SegmentationKind::Predicted;
        s.element_labels = None;
        w.add_segmentation(s).unwrap();
    }
    w.commit(coseg_store::Manifest::default()).unwrap();
    let pred = Dataset::open(&pred_at).unwrap();
    let on = |elements| coseg_eval::EvalOptions { elements, ..coseg_eval::EvalOptions::default() };
    let faces = &coseg_eval::evaluate(&pred, &ds, &on(coseg_eval::Elements::Faces)).unwrap().categories["coseg_octa"];
    assert_eq!(faces.ri_error, 0.0);
    let scored = &coseg_eval::evaluate(&pred, &ds, &on(coseg_eval::Elements::Edges)).unwrap().categories["coseg_octa"];
    assert_eq!(scored.per_shape[0].points, 12, "one label per edge");
    // Predicted edges: the upper faces' 1 and the lower faces' 2; each equator edge lies
    // between an upper and a lower face of equal area, so it takes the first face's label, 1.
    // The truth says 2 on (2,4) and (1,4).
    let pred_edges = [1, 1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2];
    let expected = 1.0 - coseg_eval::rand_index(&pred_edges, &edges.map(|e| e.parse::<i32>().unwrap())).unwrap();
    assert!((scored.ri_error - expected).abs() < 1e-12, "{} vs {expected}", scored.ri_error);

    // A label file of the wrong length, a missing one: errors naming the file and the
    // counts, or skipped with that reason.
    std::fs::write(set.join("seg/0002.eseg"), edges[..11].join("\n")).unwrap();
    let err = ingest(Format::Meshcnn, &set, &out, &options(200), &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains("0002.eseg") && err.contains("11 labels") && err.contains("12 edges"), "{err}");
    std::fs::remove_file(set.join("seg/0002.eseg")).unwrap();
    let skip = IngestOptions { on_error: OnError::Skip, ..options(200) };
    let summary = ingest(Format::Meshcnn, &set, &out, &skip, &mut |_| {}).unwrap();
    assert_eq!(summary.categories["coseg_octa"], 1);
    assert!(summary.skipped[0].reason.contains("edge label file is missing"), "{:?}", summary.skipped);
}
