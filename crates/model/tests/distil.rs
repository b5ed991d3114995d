//! A model distilled from consistent labels of some synthetic chairs labels chairs it never
//! saw consistently with them; it is saved and loaded whole, and refused by name where it
//! does not fit.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::collections::HashMap;

use coseg_model::{CategoryModel, DistilOptions, ModelError, ModelPresets, distil};
use coseg_store::{Dataset, Location, SegmentationKind, ShapeRecord};

fn repo() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Synthetic chairs at the tiny prior's 256 points, with their ground-truth part labels, and
/// the folder of their meshes (labelling reads them: coseg-fast makes labels whole over each
/// mesh's regions).
fn chairs(shapes: usize) -> (Vec<ShapeRecord>, Vec<Vec<i32>>, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let options = coseg_synth::SynthOptions { categories: vec![coseg_synth::Category::Chair], shapes, seed: 0 };
    let report = coseg_synth::generate(dir.path(), &options).unwrap();
    let at = Location::parse(&format!("memory://model-test-{shapes}")).unwrap();
    let ingest = coseg_ingest::IngestOptions { points: 256, ..Default::default() };
    coseg_ingest::ingest(coseg_ingest::Format::Coseg, &report.coseg_dir, &at, &ingest, &mut |_| {}).unwrap();
    let data = Dataset::open(&at).unwrap();
    let truth: HashMap<String, Vec<i32>> = data
        .read_segmentations("chair")
        .unwrap()
        .into_iter()
        .filter(|s| s.kind == SegmentationKind::GroundTruth)
        .map(|s| (s.shape_id, s.point_labels))
        .collect();
    let shapes = data.read_shapes("chair").unwrap();
    let labels = shapes.iter().map(|s| truth[&s.shape_id].clone()).collect();
    (shapes, labels, dir)
}

fn presets(k: usize) -> ModelPresets {
    ModelPresets::read(
        &repo().join("crates/prior/tests/fixtures/prior-tiny.toml"),
        &repo().join("configs/coseg-fast.toml"),
        Some(k),
    )
    .unwrap()
}

#[test]
fn a_model_labels_shapes_it_never_saw_consistently_with_what_it_learnt() {
    let (shapes, labels, _meshes) = chairs(16);
    let k = labels.iter().flatten().map(|&l| l as usize + 1).max().unwrap();
    let options = DistilOptions { epochs: 30, ..DistilOptions::default() };
    let model = distil(&presets(k), "chair", &shapes[..8], &labels[..8], &options).unwrap();
    assert!(model.file.training.agreement > 0.9, "it learnt its shapes: {}", model.file.training.agreement);

    let held_out = model.label(&shapes[8..]).unwrap();
    let (mut agree, mut total) = (0usize, 0usize);
    let mut counts = vec![0usize; k];
    for (got, want) in held_out.iter().zip(&labels[8..]) {
        agree += got.labels.iter().zip(want).filter(|(a, b)| a == b).count();
        total += want.len();
        for &l in want {
            counts[l as usize] += 1;
        }
        assert!((1.0 / k as f64..=1.0).contains(&got.confidence));
    }
    // The bound, from the data: labelling every point with the commonest label, which is
    // what a model that learnt nothing of the parts does best.
    let accuracy = agree as f64 / total as f64;
    let commonest = *counts.iter().max().unwrap() as f64 / total as f64;
    assert!(accuracy > commonest + 0.5 * (1.0 - commonest), "held out: {accuracy:.3}, commonest label {commonest:.3}");

    // Saved and loaded, it labels the same.
    let at = Location::parse("memory://model-test-saved").unwrap();
    model.save(&at).unwrap();
    let loaded = CategoryModel::load(&at).unwrap();
    assert_eq!(
        (&loaded.file.category, loaded.file.k, &loaded.file.label_names),
        (&model.file.category, k, &model.file.label_names)
    );
    assert_eq!(loaded.label(&shapes[8..]).unwrap(), held_out);
}

#[test]
fn a_models_labels_are_made_whole_over_each_meshs_regions_as_its_preset_asks() {
    let (shapes, labels, meshes) = chairs(4);
    let k = labels.iter().flatten().map(|&l| l as usize + 1).max().unwrap();
    // One epoch: a model whose labels are still noisy within a region.
    let options = DistilOptions { epochs: 1, ..DistilOptions::default() };
    let shipped = presets(k);
    assert!(shipped.coseg.regions > 0, "coseg-fast makes labels whole");
    let mut unmade = shipped.clone();
    unmade.coseg.regions = 0;
    // The same seed and threads: the same weights, only the labelling differs.
    let model = distil(&shipped, "chair", &shapes, &labels, &options).unwrap();
    let whole = model.label(&shapes).unwrap();
    let raw = distil(&unmade, "chair", &shapes, &labels, &options).unwrap().label(&shapes).unwrap();
    let regions = coseg_cosegment::PointRegions::read(&shapes, shipped.coseg.regions).unwrap();
    let raw_labels: Vec<Vec<i32>> = raw.iter().map(|s| s.labels.clone()).collect();
    let expected = regions.make_whole(&shapes, raw_labels.clone()).unwrap();
    assert_ne!(expected, raw_labels, "the raw labels are not whole already, or this shows nothing");
    assert_eq!(whole.iter().map(|s| s.labels.clone()).collect::<Vec<_>>(), expected);
    assert_eq!(
        whole.iter().map(|s| s.confidence).collect::<Vec<_>>(),
        raw.iter().map(|s| s.confidence).collect::<Vec<_>>()
    );

    // Meshes that moved away: an error naming the mesh, not labels without their regions.
    drop(meshes);
    let err = model.label(&shapes).unwrap_err().to_string();
    assert!(err.contains(&shapes[0].source_uri) && err.contains("regions = 0"), "{err}");
}

#[test]
fn a_model_is_refused_by_name_for_another_category_k_or_prior_preset() {
    let (shapes, labels, _meshes) = chairs(4);
    let k = labels.iter().flatten().map(|&l| l as usize + 1).max().unwrap();
    let options = DistilOptions { epochs: 1, ..DistilOptions::default() };
    let model = distil(&presets(k), "chair", &shapes, &labels, &options).unwrap();
    let refused = |result: Result<(), ModelError>| match result {
        Err(ModelError::Mismatch { model, message }) => format!("{model}: {message}"),
        other => panic!("not refused: {other:?}"),
    };
    assert!(model.check_fits("m", "Chair", k, "tiny").is_ok(), "category names compare by key");
    let err = refused(model.check_fits("m", "table", k, "tiny"));
    assert!(err.contains("'chair'") && err.contains("'table'"), "{err}");
    let err = refused(model.check_fits("m", "chair", k + 1, "tiny"));
    assert!(err.contains(&format!("K = {k}")) && err.contains(&format!("K = {}", k + 1)), "{err}");
    let err = refused(model.check_fits("m", "chair", k, "prior-paper-fast"));
    assert!(err.contains("'tiny'") && err.contains("'prior-paper-fast'"), "{err}");

    // Labels outside the label space, and a folder without a model, are errors by name.
    let mut bad = labels.clone();
    bad[1][3] = k as i32;
    let err = distil(&presets(k), "chair", &shapes, &bad, &options).unwrap_err().to_string();
    assert!(err.contains(&format!("shape '{}'", shapes[1].shape_id)) && err.contains("outside"), "{err}");
    let err = CategoryModel::load(&Location::parse("memory://model-test-empty").unwrap()).unwrap_err().to_string();
    assert!(err.contains("not a category model") && err.contains("model.json"), "{err}");
}
