//! Overlapping batch plans.
use std::collections::BTreeSet;

use coseg_geometry::{SeededRng, derive_seed};
use serde::{Deserialize, Serialize};

use crate::StitchError;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// Consecutive batches share `overlap` shapes.
    Chain,
    /// `overlap` anchor shapes are in every batch; the rest is split among the batches.
    Anchors,
    /// Each batch after the first takes `overlap` random shapes of the batches before it.
    RandomExpander,
}

/// Which shapes (indices into the category's shape list) each batch holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OverlapPlan {
    pub shape_ids: Vec<String>,
    pub batches: Vec<Vec<usize>>,
}

fn check(size: usize, overlap: usize, shapes: usize) -> Result<(), StitchError> {
    if shapes < 2 {
        return Err(StitchError::TooFewShapes(shapes));
    }
    if size < 2 || overlap >= size {
        return Err(StitchError::BadSizes { size, overlap });
    }
    Ok(())
}

impl OverlapPlan {
    pub fn new(
        strategy: Strategy,
        ids: &[String],
        size: usize,
        overlap: usize,
        seed: u64,
    ) -> Result<Self, StitchError> {
        match strategy {
            Strategy::Chain => Self::chain(ids, size, overlap),
            Strategy::Anchors => Self::anchors(ids, size, overlap),
            Strategy::RandomExpander => Self::random_expander(ids, size, overlap, seed),
        }
    }

    /// Batches of `size` consecutive shapes, each sharing `overlap` with the next.
    pub fn chain(ids: &[String], size: usize, overlap: usize) -> Result<Self, StitchError> {
        check(size, overlap, ids.len())?;
        let n = ids.len();
        if n <= size {
            return Self { shape_ids: ids.to_vec(), batches: vec![(0..n).collect()] }.validated();
        }
        let overlap = overlap.max(1);
        let step = size - overlap;
        let mut batches = Vec::new();
        let mut start = 0;
        loop {
            let end = (start + size).min(n);
            // The last batch is filled back to full size so that it is not a sliver.
            let begin = if end == n { n.saturating_sub(size) } else { start };
            batches.push((begin..end).collect());
            if end == n {
                break;
            }
            start += step;
        }
        Self { shape_ids: ids.to_vec(), batches }.validated()
    }

    /// The first `overlap` shapes are anchors in every batch; the others fill the batches.
    pub fn anchors(ids: &[String], size: usize, overlap: usize) -> Result<Self, StitchError> {
        check(size, overlap, ids.len())?;
        let anchors: Vec<usize> = (0..overlap.max(1).min(ids.len())).collect();
        let rest: Vec<usize> = (anchors.len()..ids.len()).collect();
        let per = size - anchors.len();
        let mut batches: Vec<Vec<usize>> =
            rest.chunks(per.max(1)).map(|chunk| anchors.iter().chain(chunk).copied().collect()).collect();
        if batches.is_empty() {
            batches.push(anchors);
        }
        Self { shape_ids: ids.to_vec(), batches }.validated()
    }

    /// A random order split into batches; each batch after the first replaces `overlap` of
    /// its shapes' slots with random shapes from earlier batches (an expander-like overlap
    /// graph: every batch links to a random earlier one).
    pub fn random_expander(ids: &[String], size: usize, overlap: usize, seed: u64) -> Result<Self, StitchError> {
        check(size, overlap, ids.len())?;
        let mut rng = SeededRng::new(derive_seed(seed, "random-expander"));
        let mut order: Vec<usize> = (0..ids.len()).collect();
        rng.shuffle(&mut order);
        let overlap = overlap.max(1);
        let fresh = size - overlap;
        let mut batches: Vec<Vec<usize>> = vec![order[..size.min(order.len())].to_vec()];
        let mut seen: Vec<usize> = batches[0].clone();
        let mut next = batches[0].len();
        while next < order.len() {
            let take = fresh.min(order.len() - next);
            let mut batch: Vec<usize> = order[next..next + take].to_vec();
            let mut pool = seen.clone();
            rng.shuffle(&mut pool);
            batch.extend(pool.into_iter().take(size - take));
            seen.extend(&order[next..next + take]);
            next += take;
            batches.push(batch);
        }
        Self { shape_ids: ids.to_vec(), batches }.validated()
    }

    /// The plan with `new_ids` added as new batches after the existing ones, which stay as
    /// they are (so their finished results are reused): each new batch holds up to
    /// `size - overlap` new shapes and `overlap` shapes of the batch before it, a chain that
    /// keeps the overlap graph connected. Ids already in the plan are refused.
    pub fn extended(mut self, new_ids: &[String], size: usize, overlap: usize) -> Result<Self, StitchError> {
        check(size, overlap, self.shape_ids.len() + new_ids.len())?;
        if let Some(id) = new_ids.iter().find(|id| self.shape_ids.contains(id)) {
            return Err(StitchError::DuplicateShape(id.clone()));
        }
        let overlap = overlap.max(1);
        let first_new = self.shape_ids.len();
        self.shape_ids.extend(new_ids.iter().cloned());
        let fresh: Vec<usize> = (first_new..self.shape_ids.len()).collect();
        for chunk in fresh.chunks(size - overlap) {
            let previous = self.batches.last().cloned().unwrap_or_default();
            // The previous batch's last shapes: for a chain, the ones nearest in order.
            let shared = previous.iter().rev().take(overlap).rev().copied();
            self.batches.push(shared.chain(chunk.iter().copied()).collect());
        }
        self.validated()
    }

    /// Checks that every shape is in a batch and that the overlap graph is connected.
    pub fn validated(self) -> Result<Self, StitchError> {
        let covered: BTreeSet<usize> = self.batches.iter().flatten().copied().collect();
        let uncovered: Vec<String> =
            (0..self.shape_ids.len()).filter(|i| !covered.contains(i)).map(|i| self.shape_ids[i].clone()).collect();
        if !uncovered.is_empty() {
            return Err(StitchError::Uncovered(uncovered));
        }
        let mut reached = vec![false; self.batches.len()];
        let mut stack = vec![0];
        while let Some(b) = stack.pop() {
            if std::mem::replace(&mut reached[b], true) {
                continue;
            }
            for (other, batch) in self.batches.iter().enumerate() {
                if !reached[other] && batch.iter().any(|s| self.batches[b].contains(s)) {
                    stack.push(other);
                }
            }
        }
        let unreached: Vec<usize> = (0..self.batches.len()).filter(|&b| !reached[b]).collect();
        if !unreached.is_empty() {
            return Err(StitchError::Disconnected(unreached));
        }
        Ok(self)
    }
}

/// An order in which neighbours are similar: a greedy nearest-neighbour walk over the
/// shapes' global descriptors, from the first shape. Consecutive shapes then share a batch
/// under the chain strategy, so a batch holds shapes of one kind.
pub fn similarity_order(descriptors: &[Vec<f32>]) -> Vec<usize> {
    let n = descriptors.len();
    let mut order = Vec::with_capacity(n);
    let mut left: Vec<usize> = (1..n).collect();
    if n > 0 {
        order.push(0);
    }
    while !left.is_empty() {
        let last = &descriptors[order[order.len() - 1]];
        let distance = |i: usize| -> f32 { descriptors[i].iter().zip(last).map(|(a, b)| (a - b) * (a - b)).sum() };
        // Ties go to the lower index, so the order is reproducible.
        let (pos, _) = left
            .iter()
            .enumerate()
            .map(|(pos, &i)| (pos, distance(i)))
            .fold((0, f32::INFINITY), |best, cur| if cur.1 < best.1 { cur } else { best });
        order.push(left.remove(pos));
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn extending_keeps_old_batches_and_chains_new_ones_on() {
        let plan = OverlapPlan::chain(&ids(10), 5, 2).unwrap();
        let old = plan.batches.clone();
        let new: Vec<String> = (10..17).map(|i| i.to_string()).collect();
        let grown = plan.extended(&new, 5, 2).unwrap();
        assert_eq!(&grown.batches[..old.len()], &old[..]);
        // 7 new shapes, 3 per batch: 3 new batches, each starting with 2 shapes of the one before.
        assert_eq!(grown.batches.len(), old.len() + 3);
        assert_eq!(grown.batches[old.len()], vec![8, 9, 10, 11, 12]);
        assert_eq!(grown.batches[old.len() + 1], vec![11, 12, 13, 14, 15]);
        assert_eq!(grown.batches[old.len() + 2], vec![14, 15, 16]);
        let again = grown.clone().extended(&["3".to_string()], 5, 2).unwrap_err();
        assert_eq!(again.to_string(), "shape '3' is already in the plan");
    }

    #[test]
    fn similar_shapes_end_up_next_to_each_other() {
        // Two kinds of shape, interleaved: the order groups each kind.
        let d: Vec<Vec<f32>> = (0..8).map(|i| vec![(i % 2) as f32 * 10.0 + i as f32 * 0.1]).collect();
        let order = similarity_order(&d);
        assert_eq!(order, vec![0, 2, 4, 6, 1, 3, 5, 7]);
        assert!(similarity_order(&[]).is_empty());
    }

    fn ids(n: usize) -> Vec<String> {
        (0..n).map(|i| i.to_string()).collect()
    }

    #[test]
    fn every_strategy_covers_every_shape_with_a_connected_overlap_graph() {
        for n in [2, 5, 20, 21, 57] {
            for strategy in [Strategy::Chain, Strategy::Anchors, Strategy::RandomExpander] {
                let plan = OverlapPlan::new(strategy, &ids(n), 8, 3, 1).unwrap();
                assert!(plan.batches.iter().all(|b| b.len() <= 8 && b.len() >= 2.min(n)), "{strategy:?} {n}");
                let mut all: Vec<usize> = plan.batches.iter().flatten().copied().collect();
                all.sort_unstable();
                all.dedup();
                assert_eq!(all.len(), n);
            }
        }
        let chain = OverlapPlan::chain(&ids(20), 8, 3).unwrap();
        assert_eq!(chain.batches[0], (0..8).collect::<Vec<_>>());
        assert_eq!(chain.batches[1], (5..13).collect::<Vec<_>>());
    }

    #[test]
    fn bad_plans_are_refused_before_anything_runs() {
        assert!(matches!(OverlapPlan::chain(&ids(10), 4, 4), Err(StitchError::BadSizes { .. })));
        assert!(matches!(OverlapPlan::chain(&ids(1), 4, 1), Err(StitchError::TooFewShapes(1))));
        let disconnected = OverlapPlan { shape_ids: ids(4), batches: vec![vec![0, 1], vec![2, 3]] }.validated();
        assert_eq!(
            disconnected.unwrap_err().to_string(),
            "the batch overlap graph is not connected: batches [1] share no shape with batch 0's component"
        );
        let uncovered = OverlapPlan { shape_ids: ids(3), batches: vec![vec![0, 1]] }.validated();
        assert_eq!(uncovered.unwrap_err().to_string(), "shapes [\"2\"] are in no batch");
    }
}
