//! Stitching batches into one label space. Two batches that share shapes are matched by
//! maximum label agreement over the shared points (Hungarian). Composing the matchings along
//! each batch's most confident path from batch 0 (`MapPropagation`, a differential dataflow)
//! gives every batch a first map into the category's labels; then every
//! batch's map is re-chosen against the votes of all its overlaps until nothing changes, so a
//! single wrong match on a tree edge is outvoted by the other overlaps.
use pathfinding::kuhn_munkres::kuhn_munkres;
use pathfinding::matrix::Matrix;
use serde::Serialize;

use crate::{MapPropagation, OverlapPlan, StitchError};

/// Overlaps whose agreement after stitching falls below this are flagged.
pub const LOW_AGREEMENT: f64 = 0.7;
const SYNC_ROUNDS: usize = 10;

/// One batch's labels: per shape of the batch (in plan order), a label in 0..k per point.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchLabels {
    pub shapes: Vec<Vec<i32>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Overlap {
    pub a: usize,
    pub b: usize,
    pub shared_shapes: usize,
    pub shared_points: usize,
    /// Fraction of the shared points whose stitched labels agree.
    pub agreement: f64,
    /// `agreement < LOW_AGREEMENT`.
    pub low: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stitched {
    /// Per shape of the category (plan order), the category-wide label of every point.
    pub labels: Vec<Vec<i32>>,
    /// Per batch, local label → category label.
    pub maps: Vec<Vec<usize>>,
    pub overlaps: Vec<Overlap>,
    /// Shared-point-weighted mean agreement over all overlaps (1 with a single batch).
    pub consistency: f64,
}

/// Counts of shared points per (label in a, label in b).
fn contingency(
    plan: &OverlapPlan,
    batches: &[BatchLabels],
    a: usize,
    b: usize,
    k: usize,
) -> Result<(Vec<i64>, usize, usize), StitchError> {
    let mut counts = vec![0i64; k * k];
    let (mut shapes, mut points) = (0, 0);
    for (ia, shape) in plan.batches[a].iter().enumerate() {
        let Some(ib) = plan.batches[b].iter().position(|s| s == shape) else { continue };
        let (la, lb) = (&batches[a].shapes[ia], &batches[b].shapes[ib]);
        if la.len() != lb.len() {
            return Err(StitchError::PointCount {
                shape: plan.shape_ids[*shape].clone(),
                batch_a: a,
                a: la.len(),
                batch_b: b,
                b: lb.len(),
            });
        }
        for (&x, &y) in la.iter().zip(lb) {
            counts[x as usize * k + y as usize] += 1;
        }
        shapes += 1;
        points += la.len();
    }
    Ok((counts, shapes, points))
}

/// The assignment rows → columns of a `k × k` row-major weight matrix that maximises the
/// summed weights (Hungarian): `result[row] = column`. Weights that are not `k × k` are a
/// caller's bug, reported as [`StitchError::Internal`].
pub fn best_assignment(weights: &[i64], k: usize) -> Result<Vec<usize>, StitchError> {
    let m = Matrix::from_vec(k, k, weights.to_vec())
        .map_err(|e| StitchError::Internal(format!("a {k} × {k} matching got {} weights: {e}", weights.len())))?;
    Ok(kuhn_munkres(&m).1)
}

/// Per point of every shape, votes for the labels in 0..k that several labellings of the same
/// points give it, each labelling mapped into one label space first. The first labelling of a
/// shape counts 3, every later one 2: a tie goes to the first. Used to merge the batches that
/// share a shape ([`stitch`]) and the restarts of one set (co-segmentation).
#[derive(Debug, Clone)]
pub struct PointVotes {
    k: usize,
    /// Per shape, per point, the votes for each label (empty until a labelling of it is added).
    votes: Vec<Vec<Vec<u32>>>,
}

impl PointVotes {
    pub fn new(k: usize, shapes: usize) -> Self {
        Self { k, votes: vec![Vec::new(); shapes] }
    }

    /// Adds one labelling of `shape`'s points, label `l` voting for `map[l]`. The first
    /// labelling added fixes the shape's point count; points past it are not counted.
    /// A label outside `map` or a map outside 0..k is a caller's bug
    /// ([`StitchError::Internal`]).
    pub fn add(&mut self, shape: usize, labels: &[i32], map: &[usize]) -> Result<(), StitchError> {
        let (k, shapes) = (self.k, self.votes.len());
        let votes = self
            .votes
            .get_mut(shape)
            .ok_or_else(|| StitchError::Internal(format!("shape {shape} is outside a vote over {shapes} shapes")))?;
        let first = votes.is_empty();
        if first {
            *votes = vec![vec![0u32; k]; labels.len()];
        }
        for (slot, &l) in votes.iter_mut().zip(labels) {
            let to = usize::try_from(l)
                .ok()
                .and_then(|l| map.get(l))
                .copied()
                .filter(|&to| to < k)
                .ok_or_else(|| StitchError::Internal(format!("label {l} has no place in a vote over 0..{k}")))?;
            slot[to] += if first { 3 } else { 2 };
        }
        Ok(())
    }

    /// Per shape, per point, the label with the most votes (the lowest label on an exact tie,
    /// which the first labelling's extra vote makes rare).
    pub fn winners(&self) -> Vec<Vec<i32>> {
        self.votes
            .iter()
            .map(|shape| {
                shape
                    .iter()
                    .map(|counts| {
                        counts.iter().enumerate().max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(&a.0))).map_or(0, |(l, _)| l)
                            as i32
                    })
                    .collect()
            })
            .collect()
    }
}

/// Stitches the batches of `plan` (labels in 0..k) into one label space, batch 0's.
pub fn stitch(plan: &OverlapPlan, batches: &[BatchLabels], k: usize) -> Result<Stitched, StitchError> {
    stitch_with_fixed(plan, batches, k, &[])
}

/// Stitches like [`stitch`], but the batches with a map in `fixed` (indexed like the plan's
/// batches; missing entries are free) keep it: an earlier stitch's label space is kept when
/// batches are added, and only the new batches are matched into it. Where points of a shape
/// get equally many votes, the earliest batch's label wins, so old shapes keep theirs.
pub fn stitch_with_fixed(
    plan: &OverlapPlan,
    batches: &[BatchLabels],
    k: usize,
    fixed: &[Option<Vec<usize>>],
) -> Result<Stitched, StitchError> {
    if batches.len() != plan.batches.len() {
        return Err(StitchError::BatchCount { got: batches.len(), expected: plan.batches.len() });
    }
    for (i, (batch, labels)) in plan.batches.iter().zip(batches).enumerate() {
        if batch.len() != labels.shapes.len() {
            return Err(StitchError::LabelCount { batch: i, got: labels.shapes.len(), expected: batch.len() });
        }
        if let Some(&label) = labels.shapes.iter().flatten().find(|&&l| l < 0 || l as usize >= k) {
            return Err(StitchError::Label { batch: i, label, k });
        }
    }
    let n = plan.batches.len();
    // Pairwise contingency tables of the overlapping batches.
    let mut edges: Vec<(usize, usize, Vec<i64>, usize, usize)> = Vec::new();
    for a in 0..n {
        for b in a + 1..n {
            let (counts, shapes, points) = contingency(plan, batches, a, b, k)?;
            if shapes > 0 {
                edges.push((a, b, counts, shapes, points));
            }
        }
    }
    // First maps: composed along the most confident paths from the roots (the fixed
    // batches, or batch 0), by the differential dataflow of `MapPropagation`.
    let mut propagation = MapPropagation::new();
    let is_fixed = |b: usize| fixed.get(b).is_some_and(Option::is_some);
    for (b, map) in fixed.iter().enumerate().take(n) {
        if let Some(map) = map {
            let mut sorted = map.clone();
            sorted.sort_unstable();
            if sorted != (0..k).collect::<Vec<_>>() {
                return Err(StitchError::FixedMap { batch: b, map: map.clone(), k });
            }
            propagation.add_root(b, map);
        }
    }
    // Without fixed maps, batch 0's labels are the category's and batch 0 is never re-picked.
    let any_fixed = (0..n).any(is_fixed);
    if !any_fixed {
        propagation.add_root(0, &(0..k).collect::<Vec<_>>());
    }
    for (a, b, counts, _, _) in &edges {
        let matching = best_assignment(counts, k)?;
        let agree: i64 = (0..k).map(|i| counts[i * k + matching[i]]).sum();
        propagation.add_overlap(*a, *b, &matching, agree);
    }
    propagation.settle();
    // A validated plan is connected, so every batch has a map.
    let mut maps: Vec<Vec<usize>> = (0..n)
        .map(|b| {
            propagation.map(b).ok_or_else(|| {
                StitchError::Internal(format!("batch {b} has no label map after propagating over a connected plan"))
            })
        })
        .collect::<Result<_, _>>()?;

    // Synchronisation: every batch but the first re-picks its map against the votes of all its overlaps.
    for _ in 0..SYNC_ROUNDS {
        let mut changed = false;
        for b in (0..n).filter(|&b| !is_fixed(b) && (b > 0 || any_fixed)) {
            let mut votes = vec![0i64; k * k]; // [local label of b][category label]
            for (x, y, counts, _, _) in &edges {
                let (other, b_is_y) = if *y == b {
                    (*x, true)
                } else if *x == b {
                    (*y, false)
                } else {
                    continue;
                };
                for lo in 0..k {
                    for lb in 0..k {
                        let c = if b_is_y { counts[lo * k + lb] } else { counts[lb * k + lo] };
                        votes[lb * k + maps[other][lo]] += c;
                    }
                }
            }
            let map = best_assignment(&votes, k)?;
            if map != maps[b] {
                maps[b] = map;
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }

    // Per point, the category label most of the point's batches give it; ties go to the
    // first batch to see the point.
    let mut votes = PointVotes::new(k, plan.shape_ids.len());
    for (bi, batch) in plan.batches.iter().enumerate() {
        for (local, &shape) in batch.iter().enumerate() {
            votes.add(shape, &batches[bi].shapes[local], &maps[bi])?;
        }
    }
    let labels = votes.winners();
    let overlaps: Vec<Overlap> = edges
        .iter()
        .map(|(a, b, counts, shapes, points)| {
            let agree: i64 = (0..k)
                .flat_map(|la| (0..k).map(move |lb| (la, lb)))
                .filter(|&(la, lb)| maps[*a][la] == maps[*b][lb])
                .map(|(la, lb)| counts[la * k + lb])
                .sum();
            let agreement = agree as f64 / (*points).max(1) as f64;
            Overlap {
                a: *a,
                b: *b,
                shared_shapes: *shapes,
                shared_points: *points,
                agreement,
                low: agreement < LOW_AGREEMENT,
            }
        })
        .collect();
    let total: usize = overlaps.iter().map(|o| o.shared_points).sum();
    let consistency = if total == 0 {
        1.0
    } else {
        overlaps.iter().map(|o| o.agreement * o.shared_points as f64).sum::<f64>() / total as f64
    };
    Ok(Stitched { labels, maps, overlaps, consistency })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_matching_of_the_wrong_size_is_an_internal_error_not_the_identity() {
        assert_eq!(best_assignment(&[1, 5, 7, 2], 2).unwrap(), vec![1, 0]);
        let err = best_assignment(&[1, 5, 7], 2).unwrap_err();
        assert!(matches!(err, StitchError::Internal(_)), "{err}");
        assert!(err.to_string().starts_with("internal error (a bug in coseg"), "{err}");
    }

    #[test]
    fn point_votes_take_the_majority_under_each_map_and_ties_go_to_the_first() {
        let mut votes = PointVotes::new(3, 3);
        // Shape 0: two later labellings, mapped 0 → 2, 1 → 0, 2 → 1, outvote the first.
        votes.add(0, &[0, 1, 2], &[0, 1, 2]).unwrap();
        votes.add(0, &[2, 2, 0], &[2, 0, 1]).unwrap();
        votes.add(0, &[2, 2, 0], &[2, 0, 1]).unwrap();
        // Shape 1: one against one, the first wins.
        votes.add(1, &[0, 2], &[0, 1, 2]).unwrap();
        votes.add(1, &[1, 1], &[0, 1, 2]).unwrap();
        assert_eq!(votes.winners(), vec![vec![1, 1, 2], vec![0, 2], vec![]]);

        let err = votes.add(0, &[3, 0, 0], &[0, 1, 2]).unwrap_err();
        assert!(matches!(err, StitchError::Internal(_)), "{err}");
        let err = votes.add(3, &[0], &[0, 1, 2]).unwrap_err();
        assert!(matches!(err, StitchError::Internal(_)), "{err}");
    }

    fn ids(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("s{i}")).collect()
    }

    /// The true labels of shape `s`: 12 points, parts 0..3 in blocks, shifted per shape.
    fn truth(s: usize) -> Vec<i32> {
        (0..12).map(|p| (((p + s) / 4) % 3) as i32).collect()
    }

    /// Each batch sees the truth under its own permutation of the labels.
    fn permuted(plan: &OverlapPlan, perms: &[[i32; 3]]) -> Vec<BatchLabels> {
        plan.batches
            .iter()
            .zip(perms)
            .map(|(b, perm)| BatchLabels {
                shapes: b.iter().map(|&s| truth(s).iter().map(|&l| perm[l as usize]).collect()).collect(),
            })
            .collect()
    }

    #[test]
    fn permuted_batches_are_stitched_back_into_one_label_space() {
        let plan = OverlapPlan::chain(&ids(20), 6, 2).unwrap();
        let perms: Vec<[i32; 3]> =
            (0..plan.batches.len()).map(|i| [[0, 1, 2], [2, 0, 1], [1, 2, 0], [0, 2, 1]][i % 4]).collect();
        let out = stitch(&plan, &permuted(&plan, &perms), 3).unwrap();
        // One label space: every shape's labels are the truth under batch 0's permutation.
        for s in 0..20 {
            assert_eq!(out.labels[s], truth(s), "shape {s}");
        }
        assert!((out.consistency - 1.0).abs() < 1e-12);
        assert!(out.overlaps.iter().all(|o| !o.low));
    }

    #[test]
    fn a_wrong_overlap_is_outvoted_and_flagged() {
        // Anchors: every batch shares the anchors with every other, so each batch has several overlaps.
        let plan = OverlapPlan::anchors(&ids(16), 6, 2).unwrap();
        let perms: Vec<[i32; 3]> = (0..plan.batches.len()).map(|i| [[0, 1, 2], [1, 2, 0], [2, 0, 1]][i % 3]).collect();
        let mut batches = permuted(&plan, &perms);
        // Batch 2 gets one anchor's labels wrong (swapped parts): its overlaps disagree there.
        let wrong: Vec<i32> = batches[2].shapes[0].iter().map(|&l| [1, 0, 2][l as usize]).collect();
        batches[2].shapes[0] = wrong;
        let out = stitch(&plan, &batches, 3).unwrap();
        for s in 2..16 {
            assert_eq!(out.labels[s], truth(s), "shape {s}");
        }
        assert!(out.consistency < 1.0);
        assert!(out.overlaps.iter().any(|o| o.b == 2 || o.a == 2));
    }

    #[test]
    fn fixed_maps_keep_an_earlier_label_space() {
        let plan = OverlapPlan::chain(&ids(12), 6, 2).unwrap();
        let perms: Vec<[i32; 3]> = (0..plan.batches.len()).map(|i| [[0, 1, 2], [2, 0, 1], [1, 2, 0]][i % 3]).collect();
        let batches = permuted(&plan, &perms);
        // Batch 0 was mapped into the category as 0→2, 1→0, 2→1 by an earlier run.
        let fixed = vec![Some(vec![2, 0, 1])];
        let out = stitch_with_fixed(&plan, &batches, 3, &fixed).unwrap();
        assert_eq!(out.maps[0], vec![2, 0, 1]);
        let relabel = |l: i32| [2, 0, 1][l as usize];
        for s in 0..12 {
            assert_eq!(out.labels[s], truth(s).into_iter().map(relabel).collect::<Vec<_>>(), "shape {s}");
        }
        let err = stitch_with_fixed(&plan, &batches, 3, &[Some(vec![0, 0, 1])]).unwrap_err();
        assert!(err.to_string().contains("permutation"), "{err}");
    }

    #[test]
    fn ties_between_batches_go_to_the_earlier_one() {
        let plan = OverlapPlan::chain(&ids(4), 3, 2).unwrap(); // {0 1 2} {1 2 3}
        // Batch 1 disagrees with batch 0 on one point of shapes 1 and 2, but agrees elsewhere.
        let a = BatchLabels { shapes: vec![vec![0, 0, 1, 1]; 3] };
        let b = BatchLabels { shapes: vec![vec![0, 0, 1, 0]; 3] };
        let out = stitch(&plan, &[a, b], 2).unwrap();
        assert_eq!(out.labels[1], vec![0, 0, 1, 1]);
        assert_eq!(out.labels[3], vec![0, 0, 1, 0]);
    }

    #[test]
    fn mismatched_inputs_are_errors() {
        let plan = OverlapPlan::chain(&ids(4), 3, 1).unwrap();
        let err = stitch(&plan, &[BatchLabels { shapes: vec![vec![0]; 3] }], 2).unwrap_err();
        assert_eq!(err.to_string(), "labels for 1 batches, the plan has 2");
        let bad = BatchLabels { shapes: vec![vec![0, 5]; 3] };
        let err = stitch(&plan, &[bad.clone(), bad], 2).unwrap_err();
        assert_eq!(err.to_string(), "batch 0 has label 5, outside 0..2");
        let a = BatchLabels { shapes: vec![vec![0, 1]; 3] };
        let b = BatchLabels { shapes: vec![vec![0, 1, 1]; 3] };
        let err = stitch(&plan, &[a, b], 2).unwrap_err().to_string();
        assert!(err.contains("points in batch 0"), "{err}");
    }
}
