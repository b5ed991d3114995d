//! Several labellings of one set as one: the restarts of a batch, or whole runs of a job under
//! other seeds (each with a prior of its own). Each labelling is matched into a reference
//! one's label space by the Hungarian matching of most agreeing points (the stitch's
//! matching), then voted per point, ties to the reference. The reference is chosen without
//! ground truth: the restarts' lowest loss, or the runs' medoid (the run that agrees most with
//! the others). Each labelling is matched to the reference alone, not to the others as the
//! stitch's batches are, so that one collapsed labelling cannot pull the others' matchings onto
//! its one label.
//!
//! Per point, the matched labellings' labels are then made one by a [`VoteMethod`]: the
//! majority, or Dawid and Skene's estimate (1979), which learns from all points together how
//! each labelling tends to name each part (its confusion matrix against the consensus) and
//! gives a point the part that best explains the labels it got. A run that always merges two
//! parts then tells nothing about which of the two a point is, where the majority lets it
//! outvote the runs that tell them apart.
use std::collections::HashMap;

use crate::{PointVotes, StitchError, best_assignment};

/// How a vote makes one label of each point's matched labels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum VoteMethod {
    /// The label most labellings give the point, ties to the first's.
    Majority,
    /// Dawid and Skene's estimate: each labelling's confusion matrix against the consensus
    /// and the parts' shares, fitted by expectation-maximisation from the majority over every
    /// point of the set, then each point's most likely part. Over the six benchmark sets'
    /// six-run votes it averaged 0.169 against the majority's 0.187 (bench/README.md, "Dawid
    /// and Skene's vote").
    #[default]
    DawidSkene,
    /// Per shape, the matched labelling that agrees most with the others on that shape (each
    /// pair matched on the shape alone, as [`medoid`] matches them over the set), its parts
    /// named as Dawid and Skene's estimate names that shape's points (matched on the shape).
    /// A shape's parts are then one run's, whole, never a patchwork of several runs' where
    /// they disagree. Over seven sets of six runs it averaged 1 − RI 0.063 on points against
    /// a majority vote's 0.087, better on all seven, but against the jobs' own votes (this
    /// estimate, then their merges) better on four, worse on two and on the COSEG chairs'
    /// faces (bench/README.md, "Runs that agree (session 37)").
    ShapeMedoid,
}

impl VoteMethod {
    /// Its name in job files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Majority => "majority",
            Self::DawidSkene => "dawid-skene",
            Self::ShapeMedoid => "shape-medoid",
        }
    }
}

/// Per labelling, per shape, a label in 0..k per point.
pub type Labelling = [Vec<i32>];

/// The map of `other`'s labels onto `reference`'s (`map[l]` is the reference label for
/// `other`'s label `l`) that makes the most points agree, and how many points then agree.
/// `index` names `other` in errors.
pub fn matching(
    reference: &Labelling,
    other: &Labelling,
    k: usize,
    index: usize,
) -> Result<(Vec<usize>, i64), StitchError> {
    check_alike(reference, other, k, index)?;
    let mut agree = vec![0i64; k * k];
    for (&a, &b) in other.iter().flatten().zip(reference.iter().flatten()) {
        // In range: checked above.
        agree[a as usize * k + b as usize] += 1;
    }
    let map = best_assignment(&agree, k)?;
    let agreeing = (0..k).map(|l| agree[l * k + map[l]]).sum();
    Ok((map, agreeing))
}

/// The labelling that agrees with the others on the most points, each matched to it: the
/// runs' consensus, chosen without ground truth. Ties go to the earliest. A pair's agreeing
/// points are the same whichever of the two is matched to the other (the best one-to-one map
/// and its transpose), so each pair is matched once.
pub fn medoid(labellings: &[&Labelling], k: usize) -> Result<usize, StitchError> {
    let mut totals = vec![0i64; labellings.len()];
    for (r, reference) in labellings.iter().enumerate() {
        for (o, other) in labellings.iter().enumerate().skip(r + 1) {
            let agreeing = matching(reference, other, k, o)?.1;
            totals[r] += agreeing;
            totals[o] += agreeing;
        }
    }
    Ok(totals.iter().enumerate().fold(0, |best, (r, &total)| if total > totals[best] { r } else { best }))
}

/// The points of one shape on which two labellings of it agree, matched on that shape alone.
fn agreeing_on_shape(a: &[i32], b: &[i32], k: usize, index: usize) -> Result<i64, StitchError> {
    let (a, b) = (a.to_vec(), b.to_vec());
    Ok(matching(std::slice::from_ref(&a), std::slice::from_ref(&b), k, index)?.1)
}

/// How far `labellings` agree shape by shape: over every pair of them and every shape, the
/// share of the shape's points on which the two agree, each pair matched on the shape alone
/// (so a run that names a shape's parts otherwise than over the set still agrees there). 1
/// with fewer than two labellings. Runs that find a set's parts where they are end up alike;
/// runs stuck in local optima each stick in their own (bench/README.md, "Runs that agree (session 37)").
pub fn shape_agreement(labellings: &[&Labelling], k: usize) -> Result<f64, StitchError> {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (a, first) in labellings.iter().enumerate() {
        for (b, second) in labellings.iter().enumerate().skip(a + 1) {
            check_alike(first, second, k, b)?;
            for (x, y) in first.iter().zip(second.iter()) {
                let agreeing = agreeing_on_shape(x, y, k, b)?;
                sum += agreeing as f64 / x.len().max(1) as f64;
                count += 1;
            }
        }
    }
    Ok(if count == 0 { 1.0 } else { sum / count as f64 })
}

/// The vote of `labellings`, in the first one's label space: each matched to the first, then
/// per point one label by `method` (the majority's ties go to the first).
pub fn vote(labellings: &[&Labelling], k: usize, method: VoteMethod) -> Result<Vec<Vec<i32>>, StitchError> {
    let Some(first) = labellings.first() else { return Ok(Vec::new()) };
    let mut maps = Vec::with_capacity(labellings.len());
    let mut votes = PointVotes::new(k, first.len());
    for (r, other) in labellings.iter().enumerate() {
        let map = if r == 0 {
            check_alike(first, other, k, 0)?;
            (0..k).collect()
        } else {
            matching(first, other, k, r)?.0
        };
        for (shape, labels) in other.iter().enumerate() {
            votes.add(shape, labels, &map)?;
        }
        maps.push(map);
    }
    let majority = votes.winners();
    match method {
        VoteMethod::Majority => Ok(majority),
        VoteMethod::DawidSkene => Ok(dawid_skene(labellings, &maps, &majority, k)),
        VoteMethod::ShapeMedoid => {
            let consensus = dawid_skene(labellings, &maps, &majority, k);
            shape_medoids(labellings, &maps, &consensus, k)
        }
    }
}

/// Per shape, the labelling (matched by `maps`) that agrees on the most points with the
/// others, each pair matched on that shape alone (ties to the earliest), its labels renamed
/// by the matching of that shape onto `consensus`.
fn shape_medoids(
    labellings: &[&Labelling],
    maps: &[Vec<usize>],
    consensus: &[Vec<i32>],
    k: usize,
) -> Result<Vec<Vec<i32>>, StitchError> {
    consensus
        .iter()
        .enumerate()
        .map(|(shape, named)| {
            // Labels and maps are in 0..k: checked by `vote`'s matching.
            let matched: Vec<Vec<i32>> = labellings
                .iter()
                .zip(maps)
                .map(|(labelling, map)| labelling[shape].iter().map(|&l| map[l as usize] as i32).collect())
                .collect();
            let mut totals = vec![0i64; matched.len()];
            for a in 0..matched.len() {
                for b in a + 1..matched.len() {
                    let agreeing = agreeing_on_shape(&matched[a], &matched[b], k, b)?;
                    totals[a] += agreeing;
                    totals[b] += agreeing;
                }
            }
            let best = totals.iter().enumerate().fold(0, |best, (r, &t)| if t > totals[best] { r } else { best });
            let (rename, _) = matching(std::slice::from_ref(named), std::slice::from_ref(&matched[best]), k, best)?;
            Ok(matched[best].iter().map(|&l| rename[l as usize] as i32).collect())
        })
        .collect()
}

/// Iterations of the estimate at most; it stops earlier once no part's share of any point
/// moves by more than [`DAWID_SKENE_TOLERANCE`]. On the benchmark sets the prototype's
/// labels after 20 and after 50 iterations scored within 0.002 of each other.
const DAWID_SKENE_ITERATIONS: usize = 200;
const DAWID_SKENE_TOLERANCE: f64 = 1e-7;
/// Pseudo-counts added to every cell of a confusion matrix, as a share of the points per
/// part: a label a labelling never gives for a part would otherwise have probability 0 and
/// veto that part wherever the labelling gives it. 1e-4, 1e-3 and 1e-2 gave votes within 0.005
/// of 1 − RI of each other on each of the six benchmark sets.
const DAWID_SKENE_SMOOTHING: f64 = 1e-3;

/// Dawid and Skene's estimate of each point's part from the labellings (matched by `maps`),
/// started from `majority`. A point's part depends only on the tuple of labels it got, so the
/// estimate runs over the distinct tuples, weighted by how many points have each. Ties go to
/// the first labelling's label, then to the lowest.
fn dawid_skene(labellings: &[&Labelling], maps: &[Vec<usize>], majority: &[Vec<i32>], k: usize) -> Vec<Vec<i32>> {
    let runs = labellings.len();
    // The distinct tuples, in order of first appearance (so the estimate is deterministic).
    let mut index: HashMap<Vec<u16>, usize> = HashMap::new();
    let mut tuples: Vec<Vec<u16>> = Vec::new();
    let mut counts: Vec<f64> = Vec::new();
    let mut start: Vec<usize> = Vec::new();
    let mut point_tuple: Vec<Vec<usize>> = Vec::with_capacity(majority.len());
    for (shape, winners) in majority.iter().enumerate() {
        let mut of_shape = Vec::with_capacity(winners.len());
        for (point, &winner) in winners.iter().enumerate() {
            // Labels and maps are in 0..k: checked by `vote`'s matching.
            let tuple: Vec<u16> = (0..runs).map(|r| maps[r][labellings[r][shape][point] as usize] as u16).collect();
            let t = *index.entry(tuple.clone()).or_insert_with(|| {
                tuples.push(tuple);
                counts.push(0.0);
                start.push(winner as usize);
                tuples.len() - 1
            });
            counts[t] += 1.0;
            of_shape.push(t);
        }
        point_tuple.push(of_shape);
    }
    let points: f64 = counts.iter().sum();
    let smoothing = DAWID_SKENE_SMOOTHING * points / k as f64;
    // posterior[t * k + l]: the share of part l in the points of tuple t.
    let mut posterior = vec![0.0f64; tuples.len() * k];
    for (t, &l) in start.iter().enumerate() {
        posterior[t * k + l] = 1.0;
    }
    for _ in 0..DAWID_SKENE_ITERATIONS {
        // M step: the parts' shares and each labelling's confusion[r][part][label].
        let mut share = vec![1e-12f64; k];
        let mut confusion = vec![smoothing; runs * k * k];
        for (t, tuple) in tuples.iter().enumerate() {
            for l in 0..k {
                let mass = counts[t] * posterior[t * k + l];
                share[l] += mass;
                for (r, &g) in tuple.iter().enumerate() {
                    confusion[(r * k + l) * k + g as usize] += mass;
                }
            }
        }
        let total: f64 = share.iter().sum();
        let log_share: Vec<f64> = share.iter().map(|s| (s / total).ln()).collect();
        for row in confusion.chunks_mut(k) {
            let sum: f64 = row.iter().sum();
            for c in row.iter_mut() {
                *c = (*c / sum).ln();
            }
        }
        // E step: each tuple's parts given its labels.
        let mut moved = 0.0f64;
        let mut log_p = vec![0.0f64; k];
        for (t, tuple) in tuples.iter().enumerate() {
            for (l, lp) in log_p.iter_mut().enumerate() {
                *lp = log_share[l]
                    + tuple.iter().enumerate().map(|(r, &g)| confusion[(r * k + l) * k + g as usize]).sum::<f64>();
            }
            let max = log_p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let norm: f64 = log_p.iter().map(|lp| (lp - max).exp()).sum();
            for (l, lp) in log_p.iter().enumerate() {
                let p = (lp - max).exp() / norm;
                moved = moved.max((p - posterior[t * k + l]).abs());
                posterior[t * k + l] = p;
            }
        }
        if moved < DAWID_SKENE_TOLERANCE {
            break;
        }
    }
    let part: Vec<i32> = tuples
        .iter()
        .enumerate()
        .map(|(t, tuple)| {
            let p = &posterior[t * k..(t + 1) * k];
            let first = tuple[0] as usize;
            let best = (0..k).fold(first, |best, l| if p[l] > p[best] { l } else { best });
            best as i32
        })
        .collect();
    point_tuple.iter().map(|of_shape| of_shape.iter().map(|&t| part[t]).collect()).collect()
}

/// `other` labels the shapes and points `reference` does, with labels in 0..k.
fn check_alike(reference: &Labelling, other: &Labelling, k: usize, index: usize) -> Result<(), StitchError> {
    let mismatch = |message: String| StitchError::Labelling { labelling: index, message };
    if other.len() != reference.len() {
        return Err(mismatch(format!("labels {} shapes, the first labels {}", other.len(), reference.len())));
    }
    for (shape, (a, b)) in other.iter().zip(reference).enumerate() {
        if a.len() != b.len() {
            return Err(mismatch(format!("labels {} points of shape {shape}, the first {}", a.len(), b.len())));
        }
        if let Some(&l) = a.iter().chain(b).find(|&&l| usize::try_from(l).map_or(true, |l| l >= k)) {
            return Err(mismatch(format!("has label {l} on shape {shape}, outside 0..{k}")));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two shapes of four points.
    fn labelling(a: [i32; 4], b: [i32; 4]) -> Vec<Vec<i32>> {
        vec![a.to_vec(), b.to_vec()]
    }

    #[test]
    fn the_medoid_is_the_labelling_the_others_agree_with_and_leads_the_vote() {
        // Runs 0 and 2 find the same parts under other names; run 1 merges two of them.
        let run0 = labelling([0, 0, 1, 2], [0, 1, 1, 2]);
        let run1 = labelling([0, 0, 1, 1], [0, 1, 1, 1]);
        let run2 = labelling([2, 2, 0, 1], [2, 0, 0, 1]);
        let runs: Vec<&Labelling> = vec![&run1, &run0, &run2];
        let (map, agreeing) = matching(&run0, &run2, 3, 2).unwrap();
        assert_eq!((map, agreeing), (vec![1, 2, 0], 8));
        let m = medoid(&runs, 3).unwrap();
        assert_eq!(m, 1, "run 0 (second here) agrees with run 2 on every point");
        let ordered: Vec<&Labelling> = vec![runs[m], runs[0], runs[2]];
        assert_eq!(vote(&ordered, 3, VoteMethod::Majority).unwrap(), run0);
        // With the merging run as the reference, the two that agree outvote it.
        assert_eq!(vote(&[&run1, &run0, &run2], 3, VoteMethod::Majority).unwrap(), run0);
    }

    #[test]
    fn dawid_skene_trusts_the_labellings_that_agree_with_the_consensus_where_noisy_ones_outvote_them() {
        // Three shapes of 300 points, parts in blocks of 100. Runs 0 and 1 give every point its
        // part; runs 2, 3 and 4 each give a third of the points (drawn independently) another
        // label, so here and there all three agree on a wrong one and outvote the two.
        let truth: Vec<Vec<i32>> = (0..3).map(|_| (0..300).map(|p| p / 100).collect()).collect();
        let mut state = 12345u64;
        let mut next = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 33) as usize
        };
        let mut noisy = || -> Vec<Vec<i32>> {
            truth
                .iter()
                .map(|shape| {
                    shape
                        .iter()
                        .map(|&l| if next() % 3 == 0 { ((l as usize + 1 + next() % 2) % 3) as i32 } else { l })
                        .collect()
                })
                .collect()
        };
        let (run2, run3, run4) = (noisy(), noisy(), noisy());
        let runs: Vec<&Labelling> = vec![&truth, &truth, &run2, &run3, &run4];
        let wrong =
            |labels: &[Vec<i32>]| labels.iter().flatten().zip(truth.iter().flatten()).filter(|(a, b)| a != b).count();
        let majority = vote(&runs, 3, VoteMethod::Majority).unwrap();
        assert!(wrong(&majority) > 0, "the noisy runs outvote the exact ones somewhere");
        assert_eq!(wrong(&vote(&runs, 3, VoteMethod::DawidSkene).unwrap()), 0);
    }

    #[test]
    fn a_shapes_medoid_keeps_one_runs_parts_where_the_point_vote_merges_them() {
        // Shape 0: each run cuts a different one of three points from the rest, so every point
        // has a majority for the rest's label and the point vote makes one part of the shape,
        // which no run does. Shape 1: the runs agree (and fix the matching over the set).
        let run0 = vec![vec![0, 1, 1], vec![0, 0, 1, 1]];
        let run1 = vec![vec![1, 0, 1], vec![0, 0, 1, 1]];
        let run2 = vec![vec![1, 1, 0], vec![0, 0, 1, 1]];
        let runs: Vec<&Labelling> = vec![&run0, &run1, &run2];
        let majority = vote(&runs, 2, VoteMethod::Majority).unwrap();
        assert_eq!(majority[0], vec![1, 1, 1], "the point vote merges shape 0");
        let medoids = vote(&runs, 2, VoteMethod::ShapeMedoid).unwrap();
        // Every pair agrees on two of shape 0's points: the tie goes to the first run.
        assert_eq!(medoids, run0);
        // Shape 0: all three cut it alike, but the first (whose parts the others match over
        // the set, by shape 1) names its two parts the other way round there: the vote's names.
        let shape1 = [0; 5].into_iter().chain([1; 5]).collect::<Vec<i32>>();
        let run0 = vec![vec![1, 1, 0, 0], shape1.clone()];
        let run1 = vec![vec![0, 0, 1, 1], shape1.clone()];
        let runs: Vec<&Labelling> = vec![&run0, &run1, &run1];
        assert_eq!(vote(&runs, 2, VoteMethod::ShapeMedoid).unwrap(), run1);
    }

    #[test]
    fn runs_agree_shape_by_shape_whatever_names_they_give_each_shape() {
        let run0 = vec![vec![0, 0, 1, 1], vec![0, 1, 1, 1]];
        // The same parts, named the other way round on the second shape only.
        let renamed = vec![vec![0, 0, 1, 1], vec![1, 0, 0, 0]];
        assert_eq!(shape_agreement(&[&run0, &renamed, &run0], 2).unwrap(), 1.0);
        // One point of each shape elsewhere: 3 of 4 agree on each shape, with either run.
        let moved = vec![vec![0, 1, 1, 1], vec![0, 0, 1, 1]];
        assert_eq!(shape_agreement(&[&run0, &moved], 2).unwrap(), 0.75);
        assert_eq!(shape_agreement(&[&run0, &run0, &moved], 2).unwrap(), (1.0 + 0.75 + 0.75) / 3.0);
        assert_eq!(shape_agreement(&[&run0], 2).unwrap(), 1.0, "one run agrees with itself");
        assert!(shape_agreement(&[&run0, &[vec![0, 0, 1, 2], vec![0, 1, 1, 1]]], 2).is_err());
    }

    #[test]
    fn a_vote_method_s_name_is_how_job_files_spell_it() {
        for method in [VoteMethod::Majority, VoteMethod::DawidSkene, VoteMethod::ShapeMedoid] {
            assert_eq!(serde_json::to_string(&method).unwrap(), format!("\"{}\"", method.name()));
        }
    }

    #[test]
    fn labellings_of_other_shapes_or_points_or_labels_are_refused_by_index() {
        let a = labelling([0, 0, 1, 1], [0, 1, 1, 1]);
        let fewer = vec![vec![0, 0, 1, 1]];
        let shorter = vec![vec![0, 0, 1, 1], vec![0, 1, 1]];
        let outside = labelling([0, 0, 1, 3], [0, 1, 1, 1]);
        for (bad, expected) in [
            (&fewer, "labelling 1: labels 1 shapes, the first labels 2"),
            (&shorter, "labelling 1: labels 3 points of shape 1, the first 4"),
            (&outside, "labelling 1: has label 3 on shape 0, outside 0..2"),
        ] {
            let err = vote(&[&a, bad], 2, VoteMethod::DawidSkene).unwrap_err().to_string();
            assert_eq!(err, expected);
        }
        assert!(medoid(&[&a, &outside], 2).is_err());
    }
}
