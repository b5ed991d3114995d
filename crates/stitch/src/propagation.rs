//! The label-map propagation of a stitch, as an incremental differential dataflow.
//!
//! Batches are nodes; two batches that share shapes are joined by an overlap carrying its
//! label matching and its confidence (the shared points the matching agrees on). Root batches
//! have a known map into the category's labels (batch 0 on a first stitch, the finished
//! batches after `--add`). Every other batch gets its map by composing matchings along a path
//! from a root:
//!
//! 1. the path's confidence is its weakest overlap, and each batch takes the most confident
//!    path it has (a widest path: `max` over overlaps of `min(confidence of the neighbour,
//!    overlap)`);
//! 2. among the overlaps that realise that confidence, breadth-first hops from the roots give
//!    every batch a level, so that the chosen parents form a tree (no cycles among equally
//!    confident batches);
//! 3. each batch's parent is its most confident such overlap from one level up (then the
//!    lowest batch index), and its map is the parent's map composed with the matching.
//!
//! Each step is a fixpoint (`iterate`) of monotone updates, so the result does not depend on
//! arrival order. The dataflow stays alive between [`MapPropagation::settle`] calls: overlaps
//! or roots added later only recompute the batches whose paths they change, and
//! [`MapPropagation::settle`] reports exactly those.
use std::cell::RefCell;
use std::collections::{BTreeMap, BTreeSet};
use std::rc::Rc;

use differential_dataflow::input::{Input, InputSession};
use differential_dataflow::operators::Iterate;
use timely::communication::Allocator;
use timely::communication::allocator::thread::Thread;
use timely::dataflow::operators::probe::Handle;
use timely::worker::Worker;

type Batch = u32;
/// A map of a batch's local labels: `map[local] = label` (category labels or the other batch's).
type LabelMap = Vec<u16>;
/// `(from, (to, confidence, matching))`: `matching[label of from] = label of to`.
type OverlapRecord = (Batch, (Batch, i64, LabelMap));
/// The map output's updates, `((batch, map), diff)`, as the dataflow produced them.
type MapUpdates = Rc<RefCell<Vec<((Batch, LabelMap), isize)>>>;

/// Incremental label-map propagation over a growing overlap graph (see the module docs).
pub struct MapPropagation {
    worker: Worker,
    roots: InputSession<u64, (Batch, LabelMap), isize>,
    overlaps: InputSession<u64, OverlapRecord, isize>,
    probe: Handle<u64>,
    /// Every update the map output has produced, not yet folded into `maps`.
    updates: MapUpdates,
    maps: BTreeMap<Batch, LabelMap>,
    epoch: u64,
}

impl std::fmt::Debug for MapPropagation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapPropagation").field("maps", &self.maps).field("epoch", &self.epoch).finish()
    }
}

impl Default for MapPropagation {
    fn default() -> Self {
        Self::new()
    }
}

fn compose(first: &[u16], matching: &[u16]) -> LabelMap {
    // `first` maps the parent's labels to the category's, `matching` the parent's to the
    // child's: the child's label `matching[l]` is the category's `first[l]`.
    let mut out = vec![0u16; first.len()];
    for (l, &to) in matching.iter().enumerate() {
        if let (Some(slot), Some(&label)) = (out.get_mut(to as usize), first.get(l)) {
            *slot = label;
        }
    }
    out
}

impl MapPropagation {
    pub fn new() -> Self {
        let mut worker = Worker::new(
            timely::WorkerConfig::default(),
            Allocator::Thread(Thread::default()),
            Some(std::time::Instant::now()),
        );
        let probe = Handle::new();
        let updates: MapUpdates = Rc::default();
        let sink = Rc::clone(&updates);
        let (roots, overlaps) = worker.dataflow::<u64, _, _>(|scope| {
            let (root_input, roots) = scope.new_collection::<(Batch, LabelMap), isize>();
            let (overlap_input, overlaps) = scope.new_collection::<OverlapRecord, isize>();

            // 1. Widest paths: the confidence of each batch's most confident path from a root.
            let root_confidence = roots.clone().map(|(b, _)| (b, i64::MAX));
            let confidence = root_confidence.clone().iterate(|scope, inner| {
                let overlaps = overlaps.clone().enter(scope);
                inner
                    .join_map(overlaps, |_, &c, (to, w, _)| (*to, c.min(*w)))
                    .concat(root_confidence.enter(scope))
                    .reduce(|_, s, t| t.push((*s[s.len() - 1].0, 1)))
            });
            // Overlaps that realise the confidence of the batch they lead to.
            let tight = overlaps
                .clone()
                .join_map(confidence.clone(), |&from, (to, w, m), &c| (*to, (from, c.min(*w), *w, m.clone())))
                .join_map(confidence, |&to, (from, reached, w, m), &c| (to, *from, *reached == c, *w, m.clone()))
                .filter(|(_, _, tight, _, _)| *tight)
                .map(|(to, from, _, w, m)| (from, (to, w, m)));

            // 2. Levels: breadth-first hops from the roots over the tight overlaps.
            let root_level = roots.clone().map(|(b, _)| (b, 0u32));
            let level = root_level.clone().iterate(|scope, inner| {
                let tight = tight.clone().enter(scope);
                inner
                    .join_map(tight, |_, &h, (to, _, _)| (*to, h + 1))
                    .concat(root_level.enter(scope))
                    .reduce(|_, s, t| t.push((*s[0].0, 1)))
            });

            // 3. Parents: the most confident tight overlap from one level up, then the lowest batch.
            let parents = tight
                .join_map(level.clone(), |&from, (to, w, m), &h| (*to, (h + 1, -*w, from, m.clone())))
                .join_map(level, |&to, (h, nw, from, m), &level| (to, (*h == level, *nw, *from, m.clone())))
                .filter(|(_, (one_up, _, _, _))| *one_up)
                .map(|(to, (_, nw, from, m))| (to, (nw, from, m)))
                .reduce(|_, s, t| {
                    let (_, from, m) = s[0].0;
                    t.push(((*from, m.clone()), 1));
                })
                .map(|(to, (from, m))| (from, (to, m)));

            // Maps down the tree of parents.
            let root_maps = roots;
            let maps = root_maps.clone().iterate(|scope, inner| {
                let parents = parents.enter(scope);
                inner
                    .join_map(parents, |_, map, (to, m)| (*to, compose(map, m)))
                    .concat(root_maps.enter(scope))
                    .reduce(|_, s, t| t.push((s[0].0.clone(), 1)))
            });
            maps.inspect(move |(record, _time, diff)| sink.borrow_mut().push((record.clone(), *diff)))
                .probe_with(&probe);
            (root_input, overlap_input)
        });
        Self { worker, roots, overlaps, probe, updates, maps: BTreeMap::new(), epoch: 0 }
    }

    /// Gives `batch` a known map into the category's labels (`map[local] = label`).
    pub fn add_root(&mut self, batch: usize, map: &[usize]) {
        self.roots.insert((batch as Batch, map.iter().map(|&l| l as u16).collect()));
    }

    /// An overlap between batches `a` and `b`: `matching[label of a] = label of b` (a
    /// permutation), agreed on by `confidence` shared points.
    pub fn add_overlap(&mut self, a: usize, b: usize, matching: &[usize], confidence: i64) {
        let forward: LabelMap = matching.iter().map(|&l| l as u16).collect();
        let mut backward = vec![0u16; matching.len()];
        for (la, &lb) in matching.iter().enumerate() {
            if let Some(slot) = backward.get_mut(lb) {
                *slot = la as u16;
            }
        }
        self.overlaps.insert((a as Batch, (b as Batch, confidence, forward)));
        self.overlaps.insert((b as Batch, (a as Batch, confidence, backward)));
    }

    /// Runs the dataflow until it has taken in everything added so far; returns the batches
    /// whose map this changed (new or different), in order.
    pub fn settle(&mut self) -> Vec<usize> {
        self.epoch += 1;
        self.roots.advance_to(self.epoch);
        self.overlaps.advance_to(self.epoch);
        self.roots.flush();
        self.overlaps.flush();
        let epoch = self.epoch;
        let probe = self.probe.clone();
        self.worker.step_while(|| probe.less_than(&epoch));
        let mut changed = BTreeSet::new();
        let mut net: BTreeMap<(Batch, LabelMap), isize> = BTreeMap::new();
        for (record, diff) in self.updates.borrow_mut().drain(..) {
            *net.entry(record).or_default() += diff;
        }
        for ((batch, map), diff) in net {
            if diff > 0 {
                self.maps.insert(batch, map);
                changed.insert(batch as usize);
            } else if diff < 0 && self.maps.get(&batch) == Some(&map) {
                self.maps.remove(&batch);
                changed.insert(batch as usize);
            }
        }
        changed.into_iter().collect()
    }

    /// The map of `batch` into the category's labels, once a root reaches it.
    pub fn map(&self, batch: usize) -> Option<Vec<usize>> {
        self.maps.get(&(batch as Batch)).map(|m| m.iter().map(|&l| l as usize).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_compose_along_the_most_confident_paths() {
        // 0 — 1 — 2 and 0 — 2 directly but weakly: 2 takes the path through 1.
        let mut p = MapPropagation::new();
        p.add_root(0, &[0, 1, 2]);
        p.add_overlap(0, 1, &[1, 2, 0], 100); // label l of 0 is label m[l] of 1
        p.add_overlap(1, 2, &[2, 0, 1], 90);
        p.add_overlap(0, 2, &[0, 1, 2], 10); // a wrong match, outweighed
        assert_eq!(p.settle(), vec![0, 1, 2]);
        assert_eq!(p.map(0), Some(vec![0, 1, 2]));
        // Batch 1's label 1 is batch 0's label 0 → category 0.
        assert_eq!(p.map(1), Some(vec![2, 0, 1]));
        // Through 1: 0's l → 1's m1[l] → 2's m2[m1[l]]; that is the identity here.
        assert_eq!(p.map(2), Some(vec![0, 1, 2]));
    }

    #[test]
    fn an_added_batch_recomputes_only_what_it_touches() {
        let mut p = MapPropagation::new();
        p.add_root(0, &[0, 1]);
        for b in 0..5 {
            p.add_overlap(b, b + 1, &[1, 0], 50);
        }
        assert_eq!(p.settle(), vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(p.map(5), Some(vec![1, 0]));
        // A new batch hanging off batch 5: nothing else changes.
        p.add_overlap(5, 6, &[0, 1], 40);
        assert_eq!(p.settle(), vec![6]);
        assert_eq!(p.map(6), Some(vec![1, 0]));
        // The chain gives batch 4 the map [0, 1]. A strong shortcut 0 — 4 that disagrees
        // changes 4 and what hangs off it (5, 6), and 3, which is now as confidently reached
        // in fewer hops through 4; 1 and 2 keep theirs.
        assert_eq!(p.map(4), Some(vec![0, 1]));
        p.add_overlap(0, 4, &[1, 0], 80);
        assert_eq!(p.settle(), vec![3, 4, 5, 6]);
        assert_eq!(p.map(4), Some(vec![1, 0]));
        assert_eq!(p.map(3), Some(vec![0, 1]));
        assert_eq!(p.map(6), Some(vec![0, 1]));
        assert_eq!(p.map(2), Some(vec![0, 1]));
        // Nothing new: nothing changes.
        assert!(p.settle().is_empty());
    }

    #[test]
    fn equally_confident_batches_still_form_a_tree() {
        // A ring of equal overlaps: every batch is reached, none through a cycle.
        let mut p = MapPropagation::new();
        p.add_root(0, &[0, 1]);
        for b in 0..6 {
            p.add_overlap(b, (b + 1) % 6, &[0, 1], 7);
        }
        p.settle();
        for b in 0..6 {
            assert_eq!(p.map(b), Some(vec![0, 1]), "batch {b}");
        }
        // Unreached batches have no map.
        p.add_overlap(10, 11, &[0, 1], 7);
        p.settle();
        assert_eq!(p.map(10), None);
    }
}
