//! The category model (`[model]`, `[batches] sample`, `coseg label`) end to end on tiny jobs:
//! it labels shapes it never saw as the stitch labelled them, it labels added shapes without
//! new batches, a labelling stage cut short resumes without relabelling what it finished,
//! and a model is refused for data it was not made for.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;
use std::collections::HashMap;
use std::path::Path;

use common::{coseg, ok, ok_with_log, walk};
use coseg_dataflow::{JobSummary, StitchFile};
use coseg_store::{CategoryKey, Dataset, Location, RunLayout, SegmentationRecord};

fn layout(out: &Path) -> RunLayout {
    RunLayout::parse(out.to_str().unwrap()).unwrap()
}

fn write_job(dir: &Path, shapes: usize, tail: &str) -> std::path::PathBuf {
    let file = dir.join("job.toml");
    std::fs::write(&file, common::tiny_job_text(&dir.join("out"), shapes, tail)).unwrap();
    file
}

/// The predicted segmentations of a dataset's chairs, by shape.
fn segmentations(at: &Location) -> HashMap<String, SegmentationRecord> {
    let ds = Dataset::open(at).unwrap();
    ds.read_segmentations("chair").unwrap().into_iter().map(|s| (s.shape_id.clone(), s)).collect()
}

fn final_chairs(out: &Path) -> HashMap<String, SegmentationRecord> {
    segmentations(&layout(out).final_labels(&CategoryKey::of("chair")))
}

/// Every shape of `before` has the same labels in `after`.
fn assert_kept(before: &HashMap<String, SegmentationRecord>, after: &HashMap<String, SegmentationRecord>) {
    for (id, old) in before {
        assert_eq!(after[id].point_labels, old.point_labels, "shape {id} kept its labels");
    }
}

#[test]
fn coseg_label_gives_every_shape_labels_and_the_stitched_ones_back_where_the_model_learnt_them() {
    let dir = tempfile::tempdir().unwrap();
    // Every shape co-segmented and stitched; the model learns batch 0's shapes only.
    let job = write_job(dir.path(), 12, "[model]\nepochs = 20\nbatches = 1\n");
    let out = dir.path().join("out");
    let log = ok_with_log(&["run", job.to_str().unwrap()]);
    assert!(log.contains("model chair: done (not made yet)"), "{log}");
    let stitched = final_chairs(&out);
    let plan = StitchFile::read(&layout(&out).final_labels(&CategoryKey::of("chair"))).unwrap().unwrap().plan;
    let learnt: Vec<&String> = plan.batches[0].iter().map(|&s| &plan.shape_ids[s]).collect();

    let labelled_at = dir.path().join("labelled");
    let model = layout(&out).model(&CategoryKey::of("chair"));
    let dataset = layout(&out).dataset();
    let text = ok(&[
        "label",
        "--model",
        model.url(),
        "--data",
        dataset.url(),
        "--category",
        "chair",
        "--out",
        labelled_at.to_str().unwrap(),
    ]);
    assert!(text.contains("labelled 12 shapes of chair"), "{text}");
    let by_model = segmentations(&Location::parse(labelled_at.to_str().unwrap()).unwrap());
    assert_eq!(by_model.len(), 12);
    let (mut agree, mut total) = (0usize, 0usize);
    for (id, predicted) in &by_model {
        assert_eq!(predicted.segmentation_id, "model");
        let confidence = predicted.model_confidence().expect("a confidence");
        assert!((1.0 / 3.0..=1.0).contains(&confidence), "{confidence}");
        if learnt.contains(&id) {
            let truth = &stitched[id].point_labels;
            agree += predicted.point_labels.iter().zip(truth).filter(|(a, b)| a == b).count();
            total += truth.len();
        }
    }
    // What the model learnt comes back in the category's label space (how well it carries to
    // shapes it never saw: coseg-model's tests, on labels worth learning).
    let agreement = agree as f64 / total as f64;
    assert!(agreement > 0.9, "{agreement}");
}

#[test]
fn a_sampled_job_labels_the_rest_and_added_shapes_without_new_batches() {
    let dir = tempfile::tempdir().unwrap();
    let job = write_job(dir.path(), 10, "sample = 6\n[model]\nepochs = 5\n");
    let job = job.to_str().unwrap();
    let out = dir.path().join("out");
    let text = ok(&["run", job]);
    // 6 of 10 chairs in 2 batches (chains of 5 overlapping by 2); the model labels 4.
    assert!(text.contains("| chair | 10 | 2 (0) |"), "{text}");
    assert!(text.contains("labelled 4 other shapes"), "{text}");
    let before = final_chairs(&out);
    assert_eq!(before.values().filter(|s| s.segmentation_id == "model").count(), 4);
    let summary = JobSummary::read(&layout(&out)).unwrap().unwrap();
    let model = summary.categories[0].model.clone().expect("the model's summary");
    assert_eq!((model.trained_on, model.labelled), (6, 4));

    // Four more chairs (ids 10..13): the model labels them, no batch is added, nothing old moves.
    let add = common::synth_chairs_from(dir.path(), 10, 14);
    let log = ok_with_log(&["run", job, "--add", add.to_str().unwrap()]);
    assert!(log.contains("| chair | 14 | 2 (2) |"), "{log}");
    assert!(log.contains("model chair: reused"), "{log}");
    let after = final_chairs(&out);
    assert_eq!(after.len(), 14);
    assert_eq!(after.values().filter(|s| s.segmentation_id == "model").count(), 8);
    assert_kept(&before, &after);
}

#[test]
fn shapes_the_model_is_unsure_of_go_to_new_batches() {
    let dir = tempfile::tempdir().unwrap();
    // A threshold above any confidence: every shape the model labels is refined.
    let job = write_job(dir.path(), 10, "sample = 6\n[model]\nepochs = 2\nrefine_below = 1.01\n");
    let job = job.to_str().unwrap();
    let out = dir.path().join("out");
    let log = ok_with_log(&["run", job]);
    // 2 batches over the sample, then the 4 others in 2 more (chains of 5 overlapping by 2).
    assert!(log.contains("refine chair: done (2 new batches"), "{log}");
    assert!(
        log.contains("| chair | 10 | 4 (0) |") && log.contains("(4 it was unsure of went to new batches)"),
        "{log}"
    );
    let labels = final_chairs(&out);
    assert!(labels.values().all(|s| s.segmentation_id == "stitched"), "the refined shapes take stitched labels");
    let model = JobSummary::read(&layout(&out)).unwrap().unwrap().categories[0].model.clone().unwrap();
    assert_eq!((model.labelled, model.refined), (0, 4));
    // A rerun reuses every batch, the refinement's too, and labels alike; the threshold is
    // not part of the model's key (another one reuses the model).
    let again = ok_with_log(&["run", job]);
    assert!(again.contains("| chair | 10 | 4 (4) |") && again.contains("model chair: reused"), "{again}");
    assert_kept(&labels, &final_chairs(&out));
    write_job(dir.path(), 10, "sample = 6\n[model]\nepochs = 2\nrefine_below = 1.02\n");
    let other = ok_with_log(&["run", job]);
    assert!(other.contains("model chair: reused") && other.contains("| chair | 10 | 4 (4) |"), "{other}");
}

#[test]
fn a_cut_short_labelling_stage_resumes_without_relabelling_finished_parts() {
    let dir = tempfile::tempdir().unwrap();
    // 130 chairs: two shape parts of the dataset (128 shapes each), so two labelling tasks.
    let job = write_job(dir.path(), 130, "sample = 6\n[model]\nepochs = 2\n");
    let job = job.to_str().unwrap();
    let out = dir.path().join("out");
    ok(&["run", job]);
    let mut parts = walk(&out.join("labels"));
    parts.sort();
    assert_eq!(parts.len(), 2, "{parts:?}");
    let labels = final_chairs(&out);
    // As a kill mid-stage leaves it: one part finished, the other not written.
    std::fs::remove_file(&parts[1]).unwrap();
    let kept = std::fs::metadata(&parts[0]).unwrap().modified().unwrap();
    let log = ok_with_log(&["run", job]);
    assert!(log.contains("label chair part 0: reused") != log.contains("label chair part 1: reused"), "{log}");
    assert!(log.contains("other shapes outside the batches") || log.contains("shapes outside the batches"), "{log}");
    assert_eq!(std::fs::metadata(&parts[0]).unwrap().modified().unwrap(), kept, "the finished part was not relabelled");
    assert!(parts[1].exists());
    let again = final_chairs(&out);
    assert_eq!(again.len(), 130);
    assert_kept(&labels, &again);
}

#[test]
fn a_model_is_refused_by_name_for_data_it_was_not_made_for() {
    let dir = tempfile::tempdir().unwrap();
    let job = write_job(dir.path(), 6, "[model]\nepochs = 1\n");
    let out = dir.path().join("out");
    ok(&["run", job.to_str().unwrap()]);
    let model = layout(&out).model(&CategoryKey::of("chair"));
    let label = |data: &str, category: &str| {
        let args = ["label", "--model", model.url(), "--data", data, "--category", category, "--out"];
        let target = dir.path().join("refused");
        let result = coseg(&[&args[..], &[target.to_str().unwrap()]].concat());
        assert!(!result.status.success());
        assert!(!target.join("_manifest.json").exists(), "nothing written");
        String::from_utf8_lossy(&result.stderr).into_owned()
    };
    // The same chairs at 512 points: the model's prior preset is built for 256.
    let raw = out.join("raw/coseg");
    let wide = dir.path().join("wide");
    ok(&["ingest", "--format", "coseg", raw.to_str().unwrap(), "--out", wide.to_str().unwrap(), "--points", "512"]);
    let err = label(wide.to_str().unwrap(), "chair");
    assert!(err.contains("512") && err.contains("256") && err.contains("--points 256"), "{err}");
    // A folder that holds no model.
    let not_a_model = coseg(&[
        "label",
        "--model",
        out.to_str().unwrap(),
        "--data",
        wide.to_str().unwrap(),
        "--category",
        "chair",
        "--out",
        dir.path().join("x").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&not_a_model.stderr);
    assert!(err.contains("not a category model") && err.contains("model.json"), "{err}");
}
