#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]
//! `coseg vote`: several results over the same shapes voted into one labelling, in the label
//! space of the result the others agree with most.
mod common;

use std::path::Path;

use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord};

fn shape(id: &str, lift: f32) -> ShapeRecord {
    let mut s = ShapeRecord::example("chair", id);
    s.points = (0..4).map(|i| [i as f32 * 0.1, lift, 0.0]).collect();
    s.source_index = (0..4).collect();
    s.element_count = 4;
    s
}

/// A job's output at `root` whose `final/chair` labels shapes a, b (and `extra`) as given.
fn result(root: &Path, labels: &[(&str, [i32; 4])], lift: f32) -> String {
    dataset(&root.join("final/chair"), labels, lift, SegmentationKind::Predicted);
    root.display().to_string()
}

fn dataset(root: &Path, labels: &[(&str, [i32; 4])], lift: f32, kind: SegmentationKind) {
    dataset_labelled_by(root, labels, lift, kind, &vec![None; labels.len()]);
}

/// `confidences[i]`: shape i's labels came from a category model that was this confident.
fn dataset_labelled_by(
    root: &Path,
    labels: &[(&str, [i32; 4])],
    lift: f32,
    kind: SegmentationKind,
    confidences: &[Option<f64>],
) {
    let at = Location::parse(root.to_str().unwrap()).unwrap();
    let mut w = DatasetWriter::create(&at).unwrap();
    for ((id, l), confidence) in labels.iter().zip(confidences) {
        w.add_shape(shape(id, lift)).unwrap();
        w.add_segmentation(SegmentationRecord {
            category: "chair".into(),
            shape_id: (*id).into(),
            segmentation_id: "stitched".into(),
            kind,
            point_labels: l.to_vec(),
            element_labels: None,
            label_names: None,
            provenance: confidence.map(SegmentationRecord::model_provenance),
        })
        .unwrap();
    }
    w.commit(Manifest::default()).unwrap();
}

fn voted(out: &Path) -> Vec<(String, Vec<i32>)> {
    let data = Dataset::open(&Location::parse(out.join("final/chair").to_str().unwrap()).unwrap()).unwrap();
    let mut labels: Vec<(String, Vec<i32>)> =
        data.read_segmentations("chair").unwrap().into_iter().map(|r| (r.shape_id, r.point_labels)).collect();
    labels.sort();
    labels
}

#[test]
fn results_are_voted_in_the_label_space_of_the_one_the_others_agree_with() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Seed 1 merges two parts; seeds 0 and 2 find the same three under other names.
    let merged = result(&d.join("s1"), &[("a", [0, 0, 1, 1]), ("b", [0, 1, 1, 1])], 0.0);
    let three = result(&d.join("s0"), &[("a", [0, 0, 1, 2]), ("b", [0, 1, 1, 2])], 0.0);
    let renamed = result(&d.join("s2"), &[("b", [2, 0, 0, 1]), ("a", [2, 2, 0, 1])], 0.0);
    let out = d.join("vote");
    let printed = common::ok(&["vote", &merged, &three, &renamed, "--out", out.to_str().unwrap()]);
    assert!(printed.contains(&format!("| chair | 2 | 3 | {three} |")), "{printed}");
    assert_eq!(voted(&out), vec![("a".to_string(), vec![0, 0, 1, 2]), ("b".to_string(), vec![0, 1, 1, 2])]);
    // Per shape, how far the runs agree with the vote: the merging run misses one point of
    // each chair's four, the other two none (11 of 12 labels).
    let records = Dataset::open(&Location::parse(out.join("final/chair").to_str().unwrap()).unwrap())
        .unwrap()
        .read_segmentations("chair")
        .unwrap();
    for record in &records {
        assert_eq!(record.vote_agreement(), Some(11.0 / 12.0), "{}", record.shape_id);
    }
    assert!(printed.contains("| a (0.917), b (0.917) |"), "{printed}");
    // The vote is a result like a job's: eval scores it.
    let truth = d.join("truth");
    dataset(&truth, &[("a", [5, 5, 6, 7]), ("b", [5, 6, 6, 7])], 0.0, SegmentationKind::GroundTruth);
    let pred = out.join("final/chair");
    let scored = common::ok(&["eval", "--pred", pred.to_str().unwrap(), "--truth", truth.to_str().unwrap(), "--json"]);
    let scored: serde_json::Value = serde_json::from_str(&scored).unwrap();
    assert_eq!(scored["categories"]["chair"]["ri_error"], 0.0, "{scored}");
}

#[test]
fn a_shape_every_run_left_to_its_category_model_is_still_the_model_s_after_the_vote() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Shape a was labelled by each run's model (a sampled job's shape outside its batches);
    // b by the model in one run and co-segmented in a batch in the others.
    let labels = [("a", [0, 0, 1, 1]), ("b", [0, 1, 1, 1])];
    let mut runs = Vec::new();
    for (run, confidence) in [0.6, 0.7, 0.8].into_iter().enumerate() {
        let root = d.join(format!("s{run}"));
        let b = (run == 0).then_some(0.9);
        dataset_labelled_by(
            &root.join("final/chair"),
            &labels,
            0.0,
            SegmentationKind::Predicted,
            &[Some(confidence), b],
        );
        runs.push(root.display().to_string());
    }
    let out = d.join("vote");
    common::ok(&["vote", &runs[0], &runs[1], &runs[2], "--out", out.to_str().unwrap()]);
    let records = Dataset::open(&Location::parse(out.join("final/chair").to_str().unwrap()).unwrap())
        .unwrap()
        .read_segmentations("chair")
        .unwrap();
    let a = records.iter().find(|r| r.shape_id == "a").unwrap();
    let b = records.iter().find(|r| r.shape_id == "b").unwrap();
    assert!((a.model_confidence().unwrap() - 0.7).abs() < 1e-12, "{:?}", a.provenance);
    assert_eq!(a.vote_agreement(), Some(1.0), "the vote's own provenance stays beside it");
    // So report and export, which read it there, show it as the model's.
    assert_eq!(b.model_confidence(), None, "{:?}", b.provenance);
}

#[test]
fn results_over_other_shapes_or_points_are_refused_naming_them() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let first = result(&d.join("s0"), &[("a", [0, 0, 1, 1]), ("b", [0, 1, 1, 1])], 0.0);
    let missing = result(&d.join("s1"), &[("a", [0, 0, 1, 1])], 0.0);
    let extra = result(&d.join("s2"), &[("a", [0, 0, 1, 1]), ("b", [0, 1, 1, 1]), ("c", [0, 0, 0, 0])], 0.0);
    let moved = result(&d.join("s3"), &[("a", [0, 0, 1, 1]), ("b", [0, 1, 1, 1])], 0.5);
    let out = d.join("vote");
    for (other, expected) in [
        (&missing, "no shape 'b', which the first result has"),
        (&extra, "shape 'c' is not in the first result"),
        (&moved, "shape 'a' has other points than in"),
    ] {
        let run = common::coseg(&["vote", &first, other, "--out", out.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success() && err.contains(expected) && err.contains(other.as_str()), "{err}");
    }
    assert!(!out.join("final").exists(), "nothing written for a refused vote");
    let one = common::coseg(&["vote", &first, "--out", out.to_str().unwrap()]);
    assert!(!one.status.success(), "one result is not a vote");
}

#[test]
fn a_job_with_a_vote_runs_each_seed_and_votes_them_into_its_final_labels() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("job");
    let text = format!("{}[vote]\nseeds = [3, 5, 7]\n", common::tiny_job_text(&out, 10, ""));
    let file = d.join("voted.toml");
    std::fs::write(&file, &text).unwrap();
    let printed = common::ok(&["run", file.to_str().unwrap()]);
    assert!(printed.contains("vote chair: the runs of seed 3, seed 5, seed 7 voted per point in seed "), "{printed}");

    // Each seed is a whole run of its own; the job's final labels are their vote, as
    // `coseg vote` of the three runs gives it.
    let runs: Vec<String> = [3, 5, 7].iter().map(|s| out.join(format!("seeds/{s}")).display().to_string()).collect();
    let by_hand = d.join("by-hand");
    common::ok(&["vote", &runs[0], &runs[1], &runs[2], "--out", by_hand.to_str().unwrap()]);
    assert_eq!(voted(&out), voted(&by_hand));
    // Given the job, `coseg vote` merges as its `[vote] merge` does, by every run's own prior
    // (here nothing: the tiny priors agree on no merge, below), and says so.
    let by_job = d.join("by-job");
    let printed_by_job = common::ok(&[
        "vote",
        &runs[0],
        &runs[1],
        &runs[2],
        "--out",
        by_job.to_str().unwrap(),
        "--job",
        file.to_str().unwrap(),
    ]);
    assert_eq!(voted(&out), voted(&by_job));
    assert!(printed_by_job.contains(" | none |"), "{printed_by_job}");
    // Their final labels are not runs: no prior to merge by, refused naming the first.
    let finals: Vec<String> = runs.iter().map(|r| format!("{r}/final/chair")).collect();
    let refused = common::coseg(&[
        "vote",
        &finals[0],
        &finals[1],
        &finals[2],
        "--out",
        d.join("refused").to_str().unwrap(),
        "--job",
        file.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success() && err.contains(&finals[0]) && err.contains("not a run folder"), "{err}");
    assert!(!d.join("refused/final").exists(), "refused before anything is voted");
    let layout = |at: &Path| coseg_store::RunLayout::parse(at.to_str().unwrap()).unwrap();
    let summary = coseg_dataflow::JobSummary::read(&layout(&out)).unwrap().unwrap();
    let chair = &summary.categories[0];
    let vote = chair.vote.as_ref().unwrap();
    let seeds: Vec<(u64, Option<coseg_cosegment::Pooling>)> = vote.runs.iter().map(|r| (r.seed, r.pooling)).collect();
    assert_eq!(seeds, vec![(3, None), (5, None), (7, None)]);
    assert!(vote.runs.contains(&vote.medoid) && vote.agreement.len() == 3, "{vote:?}");
    assert_eq!(vote.least_agreed.len(), 5, "the five shapes the runs agree on least: {vote:?}");
    assert!(vote.least_agreed.windows(2).all(|w| w[0].1 <= w[1].1), "lowest first: {vote:?}");
    assert!(printed.contains("; they agree least on "), "{printed}");
    assert_eq!(vote.method, coseg_dataflow::VoteMethod::DawidSkene, "the default");
    // The vote's labels are `coseg vote`'s because the three tiny priors agree on no merge
    // (`[vote] merge`: every seed's prior must leave fewer points unclaimed).
    assert!(chair.merges.is_empty(), "{:?}", chair.merges);
    for (run, ri_error) in runs.iter().zip(&vote.ri_errors) {
        let own = coseg_dataflow::JobSummary::read(&layout(Path::new(run))).unwrap().unwrap();
        assert_eq!(own.categories[0].ri_error, *ri_error, "each run's own score, as its summary has it");
    }
    // The output reads as a run's: eval scores the vote against its dataset as the summary did.
    let (pred, truth) = (out.join("final/chair"), out.join("dataset"));
    let scored = common::ok(&["eval", "--pred", pred.to_str().unwrap(), "--truth", truth.to_str().unwrap(), "--json"]);
    let scored: serde_json::Value = serde_json::from_str(&scored).unwrap();
    assert_eq!(scored["categories"]["chair"]["ri_error"].as_f64(), chair.ri_error, "{scored}");

    let report = d.join("report");
    common::ok(&["report", out.to_str().unwrap(), "--out", report.to_str().unwrap()]);
    let page = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(page.contains("Voted: the job ran once per seed") && page.contains("; seed 5 "), "{page}");
    assert!(page.contains("The runs agree least on "), "{page}");
    // The export lists every voted shape's agreement, the summary's least agreed among them.
    let exported = d.join("export");
    common::ok(&["export", out.to_str().unwrap(), "--out", exported.to_str().unwrap()]);
    let index: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(exported.join("chair/labels.json")).unwrap()).unwrap();
    let agreement = index["vote_agreement"].as_object().unwrap();
    assert_eq!(agreement.len(), 10, "{index}");
    for (shape, least) in &vote.least_agreed {
        assert_eq!(agreement[shape].as_f64(), Some(*least), "{shape}");
    }
    // The medoid's run's curves: its batches' losses and its prior's training.
    assert!(page.contains("batch 2") && page.contains("prior training loss per epoch"), "{page}");

    // A rerun reuses every seed's batches and votes the same labels; a stitch record left by
    // an earlier run without the vote in the same folder describes none of it and goes.
    std::fs::write(pred.join("stitch.json"), b"{}").unwrap();
    let again = common::ok(&["run", file.to_str().unwrap()]);
    assert!(again.contains("| chair | 10 | 3 (3) |"), "{again}");
    assert_eq!(voted(&out), voted(&by_hand));
    assert!(!pred.join("stitch.json").exists());

    // `--add` goes to every seed: each seed's run takes the added chairs in new batches, its
    // old ones reused, and the vote is made again over all of them.
    let add_dir = common::synth_chairs_from(d, 10, 14);
    let added = common::ok(&["run", file.to_str().unwrap(), "--add", add_dir.to_str().unwrap()]);
    assert!(added.contains("| chair | 14 |"), "{added}");
    for run in &runs {
        let own = coseg_dataflow::JobSummary::read(&layout(Path::new(run))).unwrap().unwrap();
        let chair = &own.categories[0];
        assert_eq!((chair.shapes, chair.batches, chair.batches_reused), (14, 5, 3), "{run}: {chair:?}");
    }
    let after = voted(&out);
    assert_eq!(after.len(), 14, "the vote labels the added chairs too");
    let by_hand_after = d.join("by-hand-after");
    common::ok(&["vote", &runs[0], &runs[1], &runs[2], "--out", by_hand_after.to_str().unwrap()]);
    assert_eq!(after, voted(&by_hand_after));

    // `[vote] method = "majority"` votes the same runs (reused: their keys do not hold how
    // they are voted) as `coseg vote --method majority` does, and the summary says so.
    let by_majority_file = d.join("majority.toml");
    std::fs::write(&by_majority_file, format!("{text}method = \"majority\"\n")).unwrap();
    let reran = common::ok(&["run", by_majority_file.to_str().unwrap()]);
    assert!(reran.contains("| chair | 14 | 5 (5) |"), "{reran}");
    let by_majority = d.join("by-majority");
    common::ok(&["vote", &runs[0], &runs[1], &runs[2], "--out", by_majority.to_str().unwrap(), "--method", "majority"]);
    assert_eq!(voted(&out), voted(&by_majority));
    let summary = coseg_dataflow::JobSummary::read(&layout(&out)).unwrap().unwrap();
    assert_eq!(summary.categories[0].vote.as_ref().unwrap().method, coseg_dataflow::VoteMethod::Majority);

    // `[vote] settle = false` keeps the points the runs dispute as the vote gave them, as
    // `coseg vote --keep-disputed` does; settled (the default), as many points moved as the
    // summary counts. These chairs are boxes whose runs agree within each box, so nothing is
    // settled here (0 points): this checks the key is read and reaches the vote, and
    // `a_point_the_results_dispute_takes_the_label_its_regions_undisputed_points_have` checks
    // what settling moves.
    let settled_labels = voted(&out);
    let settled = summary.categories[0].vote.as_ref().unwrap().settled;
    let kept_file = d.join("kept.toml");
    std::fs::write(&kept_file, format!("{text}method = \"majority\"\nsettle = false\n")).unwrap();
    let kept_printed = common::ok(&["run", kept_file.to_str().unwrap()]);
    assert!(kept_printed.contains("| chair | 14 | 5 (5) |"), "the runs reused: {kept_printed}");
    let by_hand_kept = d.join("by-hand-kept");
    common::ok(&[
        "vote",
        &runs[0],
        &runs[1],
        &runs[2],
        "--out",
        by_hand_kept.to_str().unwrap(),
        "--method",
        "majority",
        "--keep-disputed",
    ]);
    let kept = voted(&out);
    assert_eq!(kept, voted(&by_hand_kept));
    let kept_summary = coseg_dataflow::JobSummary::read(&layout(&out)).unwrap().unwrap();
    assert_eq!(kept_summary.categories[0].vote.as_ref().unwrap().settled, 0);
    let moved: usize = kept
        .iter()
        .zip(&settled_labels)
        .map(|((a, kept), (b, settled))| {
            assert_eq!(a, b);
            kept.iter().zip(settled).filter(|(k, s)| k != s).count()
        })
        .sum();
    assert_eq!(moved, settled, "points moved against points settled");

    // Two workers run two seeds side by side, one worker each; one worker runs them one after
    // the other: the same labels.
    let alone = d.join("one-worker");
    common::ok(&["run", file.to_str().unwrap(), "--out", alone.to_str().unwrap(), "-w", "1"]);
    let two = d.join("two-workers");
    common::ok(&["run", file.to_str().unwrap(), "--out", two.to_str().unwrap(), "-w", "2"]);
    assert_eq!(voted(&alone), voted(&two));

    // `benchmark --seeds` would run each seed without its vote: refused, naming the job.
    let bench = common::coseg(&[
        "benchmark",
        file.to_str().unwrap(),
        "--out",
        d.join("b").to_str().unwrap(),
        "--seeds",
        "0,1,2",
    ]);
    let err = String::from_utf8_lossy(&bench.stderr);
    assert!(!bench.status.success() && err.contains("voted.toml") && err.contains("[vote] seeds"), "{err}");
}

#[test]
fn a_vote_over_poolings_co_segments_with_each_seed_s_prior_again_and_votes_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("bench/run");
    let tiny = common::tiny_job_text(&out, 10, "");
    let job = |poolings: &str| {
        let file = d.join(format!("voted-{}.toml", poolings.len()));
        std::fs::write(&file, format!("{tiny}[vote]\nseeds = [3, 5, 7]\npoolings = {poolings}\n")).unwrap();
        file
    };
    // The preset's own pooling is every seed's own run: refused by name, before anything runs.
    let own = common::coseg(&["run", job("[\"max\"]").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&own.stderr);
    assert!(!own.status.success() && err.contains("[vote] poolings: 'max'"), "{err}");
    assert!(!out.join("seeds").exists(), "nothing ran for a refused vote");

    let file = job("[\"mean\"]");
    let printed = common::ok(&["run", file.to_str().unwrap()]);
    assert!(
        printed.contains("the runs of seed 3, seed 5, seed 7, seed 3 (mean pooling), seed 5 (mean pooling)"),
        "{printed}"
    );
    let folders = ["3", "5", "7", "3-mean", "5-mean", "7-mean"];
    let runs: Vec<String> = folders.iter().map(|f| out.join(format!("seeds/{f}")).display().to_string()).collect();
    let batch_keys = |run: &str| -> Vec<String> {
        let mut keys: Vec<String> = std::fs::read_dir(Path::new(run).join("batches/chair"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        keys.sort();
        keys
    };
    for (own, other) in runs[..3].iter().zip(&runs[3..]) {
        // The seed's prior, not one of its own; and other batches, the pooling in their key.
        assert!(Path::new(own).join("priors/chair").exists() && !Path::new(other).join("priors").exists(), "{other}");
        let (own_keys, other_keys) = (batch_keys(own), batch_keys(other));
        assert_eq!(own_keys.len(), other_keys.len());
        assert!(own_keys.iter().all(|k| !other_keys.contains(k)), "{own} / {other}");
    }
    // The final labels are the six runs' vote, as `coseg vote` gives it.
    let by_hand = d.join("by-hand");
    let mut args = vec!["vote"];
    args.extend(runs.iter().map(String::as_str));
    args.extend(["--out", by_hand.to_str().unwrap()]);
    common::ok(&args);
    assert_eq!(voted(&out), voted(&by_hand));
    let layout = coseg_store::RunLayout::parse(out.to_str().unwrap()).unwrap();
    let summary = coseg_dataflow::JobSummary::read(&layout).unwrap().unwrap();
    let vote = summary.categories[0].vote.as_ref().unwrap();
    let names: Vec<String> = vote.runs.iter().map(coseg_dataflow::VoteRun::folder).collect();
    assert_eq!(names, folders, "{vote:?}");
    assert!(vote.runs.contains(&vote.medoid) && vote.agreement.len() == 6 && vote.ri_errors.len() == 6, "{vote:?}");

    // A rerun reuses every run's batches, the poolings' runs too.
    let again = common::ok(&["run", file.to_str().unwrap()]);
    assert!(again.contains("| chair | 10 | 3 (3) |"), "{again}");
    assert_eq!(voted(&out), voted(&by_hand));

    // The benchmark of the job (its run reused) scores each of the six runs as it scores
    // the vote: their seed spread beside it.
    common::ok(&["benchmark", file.to_str().unwrap(), "--out", d.join("bench").to_str().unwrap()]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("bench/benchmark.json")).unwrap()).unwrap();
    let scored = json["categories"]["chair"]["vote_runs"].as_array().unwrap().clone();
    let each: Vec<Option<f64>> = scored.iter().map(|r| r["ri_error"].as_f64()).collect();
    assert_eq!(each, vote.ri_errors, "each run scored on points, as its own summary scores it");
    assert_eq!(scored[3]["run"], serde_json::json!({"seed": 3, "pooling": "mean"}));
    let md = std::fs::read_to_string(d.join("bench/benchmark.md")).unwrap();
    assert!(md.contains("chair, the 6 runs voted") && md.contains("| seed 7 (mean pooling) | 0."), "{md}");
}

#[test]
fn a_vote_over_k_means_starts_votes_the_start_whose_runs_agree_most_shape_by_shape() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("job");
    let text = format!("{}[vote]\nseeds = [3, 5, 7]\nkmeans_starts = [2]\n", common::tiny_job_text(&out, 10, ""));
    let file = d.join("started.toml");
    std::fs::write(&file, &text).unwrap();
    let printed = common::ok(&["run", file.to_str().unwrap()]);
    assert!(
        printed.contains("vote chair: how far each start's runs agree shape by shape: the preset's start ")
            && printed.contains(", a K-means start of 2 epochs ")
            && printed.contains(" (voted)"),
        "{printed}"
    );
    let layout = coseg_store::RunLayout::parse(out.to_str().unwrap()).unwrap();
    let summary = coseg_dataflow::JobSummary::read(&layout).unwrap().unwrap();
    let vote = summary.categories[0].vote.as_ref().unwrap();
    let folders = |runs: &[coseg_dataflow::VoteRun]| runs.iter().map(|r| r.folder()).collect::<Vec<_>>();
    assert_eq!(vote.starts.len(), 2, "{vote:?}");
    assert_eq!(folders(&vote.starts[0].runs), ["3", "5", "7"]);
    assert_eq!(folders(&vote.starts[1].runs), ["3-kmeans2", "5-kmeans2", "7-kmeans2"]);
    assert_eq!(vote.starts[1].kmeans, Some(2));
    // The start whose runs agree most is voted (ties to the preset's), and only its runs.
    let best = if vote.starts[1].shape_agreement > vote.starts[0].shape_agreement { 1 } else { 0 };
    assert!(vote.starts[best].voted && !vote.starts[1 - best].voted, "{vote:?}");
    assert!(vote.starts.iter().all(|s| s.shape_agreement > 0.0 && s.shape_agreement <= 1.0), "{vote:?}");
    assert_eq!(vote.runs, vote.starts[best].runs);
    assert!(vote.runs.contains(&vote.medoid) && vote.agreement.len() == 3 && vote.ri_errors.len() == 3);
    // The K-means runs take their seed's prior and make batches of their own.
    for seed in [3, 5, 7] {
        let started = out.join(format!("seeds/{seed}-kmeans2"));
        assert!(started.join("batches/chair").exists() && !started.join("priors").exists(), "{}", started.display());
    }
    // The final labels are the voted start's runs' vote, as `coseg vote` gives it.
    let runs: Vec<String> =
        folders(&vote.runs).iter().map(|f| out.join(format!("seeds/{f}")).display().to_string()).collect();
    let by_hand = d.join("by-hand");
    common::ok(&["vote", &runs[0], &runs[1], &runs[2], "--out", by_hand.to_str().unwrap()]);
    assert_eq!(voted(&out), voted(&by_hand));
    // The K-means runs voted by hand as the job would merge them: they have no prior of their
    // own, so `--job` takes their seeds' (it refused them before).
    let started: Vec<String> = folders(&vote.starts[1].runs)
        .iter()
        .map(|f| format!("{}/", out.join(format!("seeds/{f}")).display()))
        .collect();
    let of_job = d.join("k-means-by-hand");
    let printed = common::ok(&[
        "vote",
        &started[0],
        &started[1],
        &started[2],
        "--job",
        file.to_str().unwrap(),
        "--out",
        of_job.to_str().unwrap(),
    ]);
    assert!(!voted(&of_job).is_empty(), "{printed}");
    if vote.starts[1].voted {
        assert_eq!(voted(&out), voted(&of_job));
    }
}

/// Two unit boxes apart as one OFF mesh of 24 triangles: faces 0–11 the first box, 12–23
/// the second, each box a region of its own (no valley anywhere).
fn two_boxes(path: &Path) {
    let mut off = String::from("OFF\n16 24 0\n");
    for shift in [0.0, 3.0] {
        for i in 0..8 {
            let c = |bit: usize| if i & bit == 0 { 0.0 } else { 1.0 };
            off.push_str(&format!("{} {} {}\n", c(1) + shift, c(2), c(4)));
        }
    }
    let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
    for base in [0, 8] {
        for q in quads {
            off.push_str(&format!("3 {} {} {}\n", q[0] + base, q[1] + base, q[2] + base));
            off.push_str(&format!("3 {} {} {}\n", q[0] + base, q[2] + base, q[3] + base));
        }
    }
    std::fs::write(path, off).unwrap();
}

/// A result at `root` labelling one shape `a` of 8 points on the mesh at `mesh`: points 0–3
/// on the first box, 4–7 on the second.
fn result_on_mesh(root: &Path, mesh: &Path, labels: [i32; 8]) -> String {
    let at = Location::parse(root.join("final/chair").to_str().unwrap()).unwrap();
    let mut w = DatasetWriter::create(&at).unwrap();
    let mut s = ShapeRecord::example("chair", "a");
    s.points = (0..8).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
    s.source_index = vec![0, 2, 4, 6, 12, 14, 16, 18];
    s.element_count = 24;
    s.source_uri = mesh.display().to_string();
    w.add_shape(s).unwrap();
    w.add_segmentation(SegmentationRecord {
        category: "chair".into(),
        shape_id: "a".into(),
        segmentation_id: "stitched".into(),
        kind: SegmentationKind::Predicted,
        point_labels: labels.to_vec(),
        element_labels: None,
        label_names: None,
        provenance: None,
    })
    .unwrap();
    w.commit(Manifest::default()).unwrap();
    root.display().to_string()
}

#[test]
fn a_point_the_results_dispute_takes_the_label_its_regions_undisputed_points_have() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mesh = d.join("boxes.off");
    two_boxes(&mesh);
    // Point 7 is labelled 0, 2 and 1 by the three: the vote gives it the medoid's (the
    // first's) 0, which one result of three gives it. The second box's other points are 1 in
    // every result, so their region settles it to 1.
    let results = [[0, 0, 0, 0, 1, 1, 1, 0], [0, 0, 0, 0, 1, 1, 1, 2], [0, 0, 0, 0, 1, 1, 1, 1]];
    let results: Vec<String> =
        results.iter().enumerate().map(|(i, l)| result_on_mesh(&d.join(format!("s{i}")), &mesh, *l)).collect();
    let vote = |out: &Path, extra: &[&str]| {
        let mut args = vec!["vote"];
        args.extend(results.iter().map(String::as_str));
        args.extend(["--method", "majority", "--out", out.to_str().unwrap()]);
        args.extend(extra);
        common::ok(&args)
    };
    let kept = d.join("kept");
    let printed = vote(&kept, &["--keep-disputed"]);
    assert!(printed.contains("| – (--keep-disputed) |"), "{printed}");
    assert_eq!(voted(&kept), vec![("a".to_string(), vec![0, 0, 0, 0, 1, 1, 1, 0])]);
    let settled = d.join("settled");
    let printed = vote(&settled, &[]);
    assert!(printed.contains("| – (no --job) | 1 |"), "one point settled: {printed}");
    assert_eq!(voted(&settled), vec![("a".to_string(), vec![0, 0, 0, 0, 1, 1, 1, 1])]);

    // A disputed point's mesh that cannot be read is an error naming it.
    std::fs::remove_file(&mesh).unwrap();
    let run =
        common::coseg(&["vote", &results[0], &results[1], &results[2], "--out", d.join("gone").to_str().unwrap()]);
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success() && err.contains("boxes.off"), "{err}");
}
