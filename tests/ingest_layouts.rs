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
