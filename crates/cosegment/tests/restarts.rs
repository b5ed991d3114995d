//! Restarts: a set optimised from several seeds keeps the labelling whose co-segmentation
//! loss is lowest, and that labelling is the one a single run from its seed gives; and what
//! that loss is given (start labels, where parts lie).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, labeling_loss};
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_store::{Dataset, Location};

fn repo() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Synthetic chairs of one generator seed at the tiny prior's 256 points: the shapes, or
/// their inconsistent components (what a prior trains on), and the folder of their meshes,
/// which co-segmentation reads again (`regions`) while it lives.
fn chairs(seed: u64, at: &str, components: bool) -> (Dataset, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let options = coseg_synth::SynthOptions { categories: vec![coseg_synth::Category::Chair], shapes: 6, seed };
    let report = coseg_synth::generate(dir.path(), &options).unwrap();
    let at = Location::parse(at).unwrap();
    let ingest = coseg_ingest::IngestOptions { points: 256, ..Default::default() };
    let (format, input) = if components {
        (coseg_ingest::Format::Components, report.components_dir.join("chair"))
    } else {
        (coseg_ingest::Format::Coseg, report.coseg_dir)
    };
    coseg_ingest::ingest(format, &input, &at, &ingest, &mut |_| {}).unwrap();
    (Dataset::open(&at).unwrap(), dir)
}

/// The tiny prior trained for one epoch on the components of other chairs (another generator
/// seed) than the chairs it is given with.
fn prior_and_chairs(test: &str) -> (TrainedPrior, Dataset, tempfile::TempDir) {
    let (prior_data, _) = chairs(1, &format!("memory://{test}/prior-data"), true);
    let tiny_text = std::fs::read_to_string(repo().join("crates/prior/tests/fixtures/prior-tiny.toml")).unwrap();
    let tiny = PriorConfig::from_toml_str(&tiny_text, "prior-tiny.toml").unwrap();
    let prior_at = Location::parse(&format!("memory://{test}/prior")).unwrap();
    let options = TrainOptions { category: "chair".into(), holdout: 0.0, epochs: Some(1), second_thread: false };
    train(&tiny, &tiny_text, &prior_data, &prior_at, &options, &mut |_| {}).unwrap();
    let prior = TrainedPrior::load(&prior_at, coseg_nn::tch::Device::Cpu).unwrap();
    let (data, meshes) = chairs(0, &format!("memory://{test}/data"), false);
    (prior, data, meshes)
}

/// The shipped coseg-fast preset.
fn coseg_fast() -> CosegConfig {
    let text = std::fs::read_to_string(repo().join("configs/coseg-fast.toml")).unwrap();
    CosegConfig::from_toml_str(&text, "coseg-fast.toml").unwrap()
}

/// The chairs' ground truth per shape, and its number of labels.
fn truth_and_k(data: &Dataset) -> (Vec<(String, Vec<i32>)>, usize) {
    let truth = data.read_labelling("chair", Some("gt")).unwrap();
    let k = truth.iter().flat_map(|(_, l)| l.iter()).max().map_or(0, |&m| m as usize + 1);
    (truth, k)
}

#[test]
fn restarts_keep_the_labelling_of_lowest_loss() {
    let (prior, data, _meshes) = prior_and_chairs("restarts-test");

    let mut config = coseg_fast();
    config.schedule.restarts = 3;
    let options = CosegOptions { category: "chair".into(), epochs: Some(2), ..Default::default() };
    let result = cosegment(&prior, &data, &config, &options, &mut |_| {}).unwrap();

    let seeds: Vec<u64> = result.restarts.iter().map(|r| r.seed).collect();
    assert_eq!(seeds.len(), 3);
    assert_eq!(seeds[0], config.schedule.seed, "the first restart is the preset's seed");
    assert!(seeds[1] != seeds[0] && seeds[2] != seeds[1] && seeds[2] != seeds[0], "{seeds:?}");
    let lowest = result.restarts.iter().min_by(|a, b| a.loss.total.total_cmp(&b.loss.total)).unwrap();
    assert_eq!(result.seed, lowest.seed, "kept: the lowest loss of {:?}", result.restarts);

    // The kept labels are those one run from that seed gives, and they score what was kept.
    let mut single = config.clone();
    single.schedule.restarts = 1;
    single.schedule.seed = lowest.seed;
    let alone = cosegment(&prior, &data, &single, &options, &mut |_| {}).unwrap();
    assert_eq!(alone.labels, result.labels);
    assert!(alone.restarts.is_empty(), "one run scores nothing");
    let labelled: Vec<(String, Vec<i32>)> =
        result.shape_ids.iter().cloned().zip(result.labels.iter().cloned()).collect();
    let score = labeling_loss(&prior, &data, &config, "chair", &labelled).unwrap();
    let loss = score.loss;
    assert!((loss.total - lowest.loss.total).abs() < 1e-4, "{} against {}", loss.total, lowest.loss.total);
    // Labels of the refined maps come back from the prior as they are.
    assert!(score.kept > 0.9, "the run's labels come back: {}", score.kept);

    // Labels outside 0..K are refused by shape.
    let mut wrong = labelled.clone();
    wrong[0].1[0] = 7;
    let err = labeling_loss(&prior, &data, &config, "chair", &wrong).unwrap_err().to_string();
    assert!(err.contains(&wrong[0].0) && err.contains("label 7"), "{err}");
}

#[test]
fn a_run_started_from_given_labels_is_fitted_to_them() {
    let (prior, data, _meshes) = prior_and_chairs("start-labels-test");
    let (truth, k) = truth_and_k(&data);
    let mut config = coseg_fast();
    // No epochs of the loss, and labels from the classifier's own maps (a prior trained for
    // one epoch would blur them): what the labels show is the fit.
    config.labels = coseg_cosegment::LabelSource::Proposals;
    let options = CosegOptions {
        category: "chair".into(),
        k: Some(k),
        epochs: Some(0),
        start_labels: truth.clone(),
        ..Default::default()
    };
    let result = cosegment(&prior, &data, &config, &options, &mut |_| {}).unwrap();
    // Labels are renumbered by first use, so agreement is counted through the best map.
    let (mut agree, mut total, mut commonest) = (0usize, 0usize, vec![0usize; k]);
    for (id, got) in result.shape_ids.iter().zip(&result.labels) {
        let want = &truth.iter().find(|(t, _)| t == id).unwrap().1;
        let mut votes = vec![vec![0usize; k]; k];
        for (&g, &w) in got.iter().zip(want) {
            votes[g as usize][w as usize] += 1;
            commonest[w as usize] += 1;
        }
        agree += votes.iter().map(|row| row.iter().max().copied().unwrap_or(0)).sum::<usize>();
        total += want.len();
    }
    let accuracy = agree as f64 / total as f64;
    let floor = *commonest.iter().max().unwrap() as f64 / total as f64;
    assert!(accuracy > floor + 0.5 * (1.0 - floor), "fitted: {accuracy:.3}, commonest label {floor:.3}");

    // A shape without start labels is named.
    let options = CosegOptions { start_labels: truth[1..].to_vec(), ..options };
    let err = cosegment(&prior, &data, &config, &options, &mut |_| {}).unwrap_err().to_string();
    assert!(err.contains(&truth[0].0) && err.contains("no labels"), "{err}");
}

#[test]
fn where_parts_lie_enters_the_loss_only_when_asked() {
    let (prior, data, _meshes) = prior_and_chairs("place-test");
    let (truth, k) = truth_and_k(&data);
    let mut config = coseg_fast();
    config.k = k;
    let loss = |place: Option<f64>| {
        let mut c = config.clone();
        c.loss.place = place;
        labeling_loss(&prior, &data, &c, "chair", &truth).unwrap().loss
    };
    // Zero columns leave every singular value as it was; weighted ones change the ranks.
    let (without, zero, weighted) = (loss(None), loss(Some(0.0)), loss(Some(1.0)));
    assert!((without.total - zero.total).abs() < 1e-5, "{} against {}", without.total, zero.total);
    assert!((without.max_rank - weighted.max_rank).abs() > 1e-4, "{} against {}", without.max_rank, weighted.max_rank);

    // And an optimisation runs with them through the classifier's own forward pass.
    config.loss.place = Some(1.0);
    let options = CosegOptions { category: "chair".into(), epochs: Some(1), ..Default::default() };
    let result = cosegment(&prior, &data, &config, &options, &mut |_| {}).unwrap();
    assert_eq!(result.labels.len(), truth.len());
    assert!(result.epoch_losses.iter().all(|l| l.total.is_finite()), "{:?}", result.epoch_losses);
}

/// Every permutation of 0..k.
fn permutations(k: usize) -> Vec<Vec<usize>> {
    if k == 0 {
        return vec![Vec::new()];
    }
    let mut all = Vec::new();
    for rest in permutations(k - 1) {
        for at in 0..=rest.len() {
            let mut p = rest.clone();
            p.insert(at, k - 1);
            all.push(p);
        }
    }
    all
}

#[test]
fn voted_restarts_give_each_point_the_label_most_restarts_agree_on() {
    let (prior, data, _meshes) = prior_and_chairs("vote-test");
    let mut config = coseg_fast();
    config.schedule.restarts = 3;
    config.schedule.restart_choice = coseg_cosegment::RestartChoice::Vote;
    let options = CosegOptions { category: "chair".into(), epochs: Some(2), ..Default::default() };
    let voted = cosegment(&prior, &data, &config, &options, &mut |_| {}).unwrap();
    assert!(voted.restarts_voted);
    let lowest = voted.restarts.iter().min_by(|a, b| a.loss.total.total_cmp(&b.loss.total)).unwrap().seed;
    assert_eq!(voted.seed, lowest, "the label space is the lowest-loss restart's");

    // The same three restarts one by one, the lowest-loss one first.
    let mut seeds: Vec<u64> = voted.restarts.iter().map(|r| r.seed).collect();
    seeds.sort_by_key(|&s| s != lowest);
    let runs: Vec<Vec<Vec<i32>>> = seeds
        .iter()
        .map(|&seed| {
            let mut single = config.clone();
            single.schedule.restarts = 1;
            single.schedule.seed = seed;
            cosegment(&prior, &data, &single, &options, &mut |_| {}).unwrap().labels
        })
        .collect();
    // Each other run mapped by the permutation that agrees most with the first (brute force),
    // then a majority per point, ties to the first run.
    let k = config.k;
    let maps: Vec<Vec<usize>> = runs
        .iter()
        .map(|run| {
            permutations(k)
                .into_iter()
                .max_by_key(|p| {
                    let agree = |(a, b): (&i32, &i32)| usize::from(p[*a as usize] as i32 == *b);
                    run.iter().zip(&runs[0]).map(|(x, y)| x.iter().zip(y).map(agree).sum::<usize>()).sum::<usize>()
                })
                .unwrap()
        })
        .collect();
    let mut expected = runs[0].clone();
    let mut outvoted = 0;
    for (s, shape) in expected.iter_mut().enumerate() {
        for (p, label) in shape.iter_mut().enumerate() {
            let mut votes = vec![0usize; k];
            for (run, map) in runs.iter().zip(&maps) {
                votes[map[run[s][p] as usize]] += 1;
            }
            let best = *votes.iter().max().unwrap();
            if votes[*label as usize] < best {
                *label = votes.iter().position(|&v| v == best).unwrap() as i32;
                outvoted += 1;
            }
        }
    }
    // Labels are renumbered by first use after the vote, so they agree up to a bijection.
    let mut pairs = std::collections::BTreeSet::new();
    for (got, want) in voted.labels.iter().flatten().zip(expected.iter().flatten()) {
        pairs.insert((*got, *want));
    }
    let (gots, wants): (std::collections::BTreeSet<i32>, std::collections::BTreeSet<i32>) =
        (pairs.iter().map(|p| p.0).collect(), pairs.iter().map(|p| p.1).collect());
    assert!(
        pairs.len() == gots.len() && pairs.len() == wants.len(),
        "voted and expected differ beyond a renumbering ({outvoted} points outvoted): {pairs:?}; runs' labels {:?}, maps {maps:?}",
        runs.iter()
            .map(|r| {
                let mut h = vec![0; k];
                r.iter().flatten().for_each(|&l| h[l as usize] += 1);
                h
            })
            .collect::<Vec<_>>()
    );
    assert_eq!(voted.labels.iter().map(Vec::len).sum::<usize>(), expected.iter().map(Vec::len).sum::<usize>());
}

/// Labels merged while the prior leaves fewer points unclaimed: a part split in two by a
/// plane, through a real (if tiny) prior, end to end.
#[test]
fn labels_the_prior_gives_back_as_one_part_are_merged() {
    let (prior, data, _meshes) = prior_and_chairs("merge-test");
    let truth = data.read_labelling("chair", Some("gt")).unwrap();
    let k = truth.iter().flat_map(|(_, l)| l.iter()).max().map_or(0, |&m| m as usize + 1);
    let shapes = data.read_shapes("chair").unwrap();
    // The commonest label's points on one side of the shape get a new label.
    let mut counts = vec![0usize; k];
    truth.iter().flat_map(|(_, l)| l.iter()).for_each(|&l| counts[l as usize] += 1);
    let split = (0..k).max_by_key(|&l| counts[l]).unwrap() as i32;
    let halves: Vec<(String, Vec<i32>)> = truth
        .iter()
        .map(|(id, labels)| {
            let shape = shapes.iter().find(|s| &s.shape_id == id).unwrap();
            let row = labels
                .iter()
                .zip(&shape.points)
                .map(|(&l, p)| if l == split && p[0] > 0.0 { k as i32 } else { l })
                .collect();
            (id.clone(), row)
        })
        .collect();
    let mut config = coseg_fast();
    config.k = k + 1;
    let merged = coseg_cosegment::merge_labels(&[&prior], &data, &config, "chair", &halves).unwrap();
    // A prior of one epoch on six chairs' components leaves most points unclaimed whatever
    // the labels (0.55), so which pair it merges says little; what every merge must hold:
    assert_eq!(merged.labels.len(), halves.len());
    let mut labels_left = k + 1;
    for m in &merged.merges {
        assert!(m.unclaimed_after < m.unclaimed_before && m.into < m.from, "{:?}", merged.merges);
        assert!(merged.labels.iter().all(|(_, l)| !l.contains(&(m.from as i32))), "label {} is gone", m.from);
        labels_left -= 1;
    }
    assert!(labels_left >= 2, "never fewer than two labels: {:?}", merged.merges);
}

#[test]
fn a_descent_over_regions_lowers_the_loss_by_moving_whole_regions() {
    let (prior, data, _meshes) = prior_and_chairs("descent-test");
    let (truth, k) = truth_and_k(&data);
    let mut config = coseg_fast();
    config.k = k;
    // Few regions and one sweep: a test's budget (the chairs' 256 points).
    config.regions = 8;
    let mut sweeps = Vec::new();
    let descent =
        coseg_cosegment::descend_over_regions(&prior, &data, &config, "chair", &truth, 1, |sweep, moved, loss| {
            sweeps.push((sweep, moved, loss));
        })
        .unwrap();
    assert_eq!(sweeps.len(), 1);
    assert!((sweeps[0].2 - descent.after).abs() < 1e-9);
    let start = labeling_loss(&prior, &data, &config, "chair", &truth).unwrap().loss.total;
    let end = labeling_loss(&prior, &data, &config, "chair", &descent.labels).unwrap().loss.total;
    // The losses it reports are the labellings' own, and a move is taken only when it lowers it.
    assert!((descent.before - start).abs() < 1e-4, "{} against {start}", descent.before);
    assert!((descent.after - end).abs() < 1e-4, "{} against {end}", descent.after);
    assert!(descent.moves > 0 && descent.after < descent.before, "{descent:?}");
    assert_eq!(descent.log.len(), descent.moves);
    assert_eq!(sweeps[0].1, descent.moves, "one sweep: one move per shape at most");
    assert!(descent.log.iter().all(|m| m.change < 0.0 && m.from != m.to), "{:?}", descent.log);

    // What moved is whole regions: a region's points changed all together or not at all.
    let shapes = data.read_shapes("chair").unwrap();
    let regions = coseg_cosegment::PointRegions::read(&shapes, config.regions).unwrap();
    let regions = regions.per_shape().unwrap();
    let mut changed_points = 0;
    for (shape, regions) in shapes.iter().zip(regions) {
        let before = &truth.iter().find(|(id, _)| *id == shape.shape_id).unwrap().1;
        let after = &descent.labels.iter().find(|(id, _)| *id == shape.shape_id).unwrap().1;
        assert!(after.iter().all(|&l| (0..k as i32).contains(&l)));
        for region in regions.iter().collect::<std::collections::BTreeSet<_>>() {
            let points: Vec<usize> = (0..regions.len()).filter(|&p| regions[p] == *region).collect();
            let changed = points.iter().filter(|&&p| before[p] != after[p]).count();
            let relabelled = points.iter().all(|&p| after[p] == after[points[0]]);
            assert!(changed == 0 || relabelled, "shape {}: region {region} moved in part", shape.shape_id);
            changed_points += changed;
        }
    }
    assert!(changed_points > 0);

    // Without regions there is nothing to move: the preset is named.
    config.regions = 0;
    let err = coseg_cosegment::descend_over_regions(&prior, &data, &config, "chair", &truth, 1, |_, _, _| {})
        .unwrap_err()
        .to_string();
    assert!(err.contains("coseg-fast") && err.contains("regions"), "{err}");
}
