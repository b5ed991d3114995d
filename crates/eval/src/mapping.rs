//! Consistency across a category, which per-shape Rand Index cannot see: one map from
//! predicted labels to ground-truth labels for the whole category, then the accuracy and the
//! IoU of every true part under it. A labelling that is right per shape but permuted from
//! shape to shape scores low.
//!
//! Two maps: the one-to-one map that gets the most points right (Hungarian on the pooled
//! contingency table), and the many-to-one majority vote of BAE-NET and DAE-Net (each
//! predicted label goes to the true label it overlaps most), which forgives over-segmentation.
use std::collections::{BTreeMap, BTreeSet};

use serde::Serialize;

use crate::EvalError;

/// How predicted labels are mapped onto true ones.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelMapping {
    /// One-to-one, maximising the points it gets right; extra predicted labels are wrong.
    Hungarian,
    /// Many-to-one: every predicted label to the true label it overlaps most.
    MajorityVote,
}

/// One true part's IoU under a label map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PartIou {
    pub label: i32,
    /// The part's name where the ground truth names it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    pub iou: f64,
    /// The predicted labels the map sends to this part (one at most under the Hungarian
    /// map; none where no label matched it): what names a predicted label after the part.
    pub matched: Vec<i32>,
}

/// Accuracy and per-part IoU of a category under one label map.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MappedScore {
    /// Fraction of the points whose mapped label is right.
    pub accuracy: f64,
    /// Mean over the true parts of their IoU.
    pub miou: f64,
    pub per_part: Vec<PartIou>,
    /// predicted label → true label (predicted labels left unmapped are absent).
    pub map: BTreeMap<i32, i32>,
}

/// Pooled point counts per (predicted, true) label over a category.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PooledCounts {
    counts: BTreeMap<(i32, i32), u64>,
}

impl PooledCounts {
    pub fn add(&mut self, pred: &[i32], truth: &[i32]) {
        for (&p, &t) in pred.iter().zip(truth) {
            *self.counts.entry((p, t)).or_default() += 1;
        }
    }

    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }

    fn map(&self, mapping: LabelMapping) -> Result<BTreeMap<i32, i32>, EvalError> {
        let preds: BTreeSet<i32> = self.counts.keys().map(|k| k.0).collect();
        let truths: BTreeSet<i32> = self.counts.keys().map(|k| k.1).collect();
        Ok(match mapping {
            LabelMapping::MajorityVote => preds
                .iter()
                .filter_map(|&p| {
                    // The most overlapping true label; ties go to the smaller label.
                    let best = truths
                        .iter()
                        .map(|&t| (self.counts.get(&(p, t)).copied().unwrap_or(0), std::cmp::Reverse(t)))
                        .max()?;
                    Some((p, best.1.0))
                })
                .collect(),
            LabelMapping::Hungarian => {
                let (preds, truths): (Vec<i32>, Vec<i32>) = (preds.into_iter().collect(), truths.into_iter().collect());
                let n = preds.len().max(truths.len());
                let mut weights = vec![0i64; n * n];
                for (&(p, t), &c) in &self.counts {
                    let (Ok(row), Ok(col)) = (preds.binary_search(&p), truths.binary_search(&t)) else { continue };
                    weights[row * n + col] = i64::try_from(c).unwrap_or(i64::MAX);
                }
                let assignment = coseg_stitch::best_assignment(&weights, n).map_err(EvalError::Internal)?;
                preds.iter().enumerate().filter_map(|(row, &p)| truths.get(assignment[row]).map(|&t| (p, t))).collect()
            }
        })
    }

    /// The category's score under `mapping`; `names` names true labels where known. With no
    /// points, accuracy and mIoU are 1.
    pub fn score(&self, mapping: LabelMapping, names: &BTreeMap<i32, String>) -> Result<MappedScore, EvalError> {
        let map = self.map(mapping)?;
        let total = self.total();
        let truths: BTreeSet<i32> = self.counts.keys().map(|k| k.1).collect();
        let mut right = 0u64;
        let (mut truth_size, mut mapped_size, mut hit): (BTreeMap<i32, u64>, BTreeMap<i32, u64>, BTreeMap<i32, u64>) =
            Default::default();
        for (&(p, t), &c) in &self.counts {
            *truth_size.entry(t).or_default() += c;
            if let Some(&m) = map.get(&p) {
                *mapped_size.entry(m).or_default() += c;
                if m == t {
                    right += c;
                    *hit.entry(t).or_default() += c;
                }
            }
        }
        let per_part: Vec<PartIou> = truths
            .iter()
            .map(|t| {
                let inter = hit.get(t).copied().unwrap_or(0) as f64;
                let union =
                    (truth_size.get(t).copied().unwrap_or(0) + mapped_size.get(t).copied().unwrap_or(0)) as f64 - inter;
                let matched = map.iter().filter(|&(_, m)| m == t).map(|(&p, _)| p).collect();
                PartIou {
                    label: *t,
                    name: names.get(t).cloned(),
                    iou: if union > 0.0 { inter / union } else { 1.0 },
                    matched,
                }
            })
            .collect();
        let accuracy = if total == 0 { 1.0 } else { right as f64 / total as f64 };
        let miou =
            if per_part.is_empty() { 1.0 } else { per_part.iter().map(|p| p.iou).sum::<f64>() / per_part.len() as f64 };
        Ok(MappedScore { accuracy, miou, per_part, map })
    }
}

/// The accuracy of `pairs` (predicted, truth labels per shape) under the best one-to-one
/// label map for all of them; predicted labels left without a true label count as wrong.
/// 1 for no points.
pub fn label_map_accuracy<'a>(pairs: impl IntoIterator<Item = (&'a [i32], &'a [i32])>) -> Result<f64, EvalError> {
    let mut pooled = PooledCounts::default();
    for (pred, truth) in pairs {
        pooled.add(pred, truth);
    }
    Ok(pooled.score(LabelMapping::Hungarian, &BTreeMap::new())?.accuracy)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every map from the predicted labels into the true ones (injective when `one_to_one`),
    /// the best accuracy among them: what the Hungarian and the vote must find.
    fn brute_force_best(pred: &[i32], truth: &[i32], one_to_one: bool) -> f64 {
        let ps: Vec<i32> = pred.iter().copied().collect::<BTreeSet<_>>().into_iter().collect();
        let ts: Vec<i32> = truth.iter().copied().collect::<BTreeSet<_>>().into_iter().collect();
        // Each predicted label maps to a true label or (index ts.len()) to none.
        let choices = ts.len() + 1;
        let mut best = 0.0f64;
        for code in 0..choices.pow(ps.len() as u32) {
            let map: Vec<usize> = (0..ps.len()).map(|i| code / choices.pow(i as u32) % choices).collect();
            let used: Vec<&usize> = map.iter().filter(|&&m| m < ts.len()).collect();
            if one_to_one && used.iter().collect::<BTreeSet<_>>().len() != used.len() {
                continue;
            }
            let right = pred
                .iter()
                .zip(truth)
                .filter(|(p, t)| {
                    let m = map[ps.iter().position(|x| x == *p).unwrap_or(0)];
                    m < ts.len() && ts[m] == **t
                })
                .count();
            best = best.max(right as f64 / pred.len() as f64);
        }
        best
    }

    #[test]
    fn one_map_for_the_whole_category() {
        let truth: Vec<i32> = vec![0, 0, 1, 1, 2, 2];
        // Consistent under renaming: right everywhere.
        let renamed: Vec<i32> = truth.iter().map(|l| [5, 3, 9][*l as usize]).collect();
        assert_eq!(label_map_accuracy([(&renamed[..], &truth[..]), (&renamed[..], &truth[..])]).unwrap(), 1.0);
        // The second shape permuted differently: no single map fits both.
        let permuted: Vec<i32> = truth.iter().map(|l| [1, 2, 0][*l as usize]).collect();
        let acc = label_map_accuracy([(&truth[..], &truth[..]), (&permuted[..], &truth[..])]).unwrap();
        assert!((acc - 0.5).abs() < 1e-12, "{acc}");
        // More predicted labels than true ones: the extra label's points are wrong.
        let split: Vec<i32> = vec![0, 3, 1, 1, 2, 2];
        assert!((label_map_accuracy([(&split[..], &truth[..])]).unwrap() - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(label_map_accuracy(std::iter::empty()).unwrap(), 1.0);
    }

    #[test]
    fn iou_per_part_and_the_majority_vote_by_hand() {
        // Truth: part 0 has 4 points, part 1 has 2. The prediction splits part 0 in two (7, 8)
        // and gets part 1 right (9).
        let truth = [0, 0, 0, 0, 1, 1];
        let pred = [7, 7, 8, 8, 9, 9];
        let mut pooled = PooledCounts::default();
        pooled.add(&pred, &truth);
        let names: BTreeMap<i32, String> = [(0, "seat".to_string())].into();
        // Hungarian: 7 → 0 (or 8), 9 → 1; part 0 IoU 2/4, part 1 IoU 1.
        let h = pooled.score(LabelMapping::Hungarian, &names).unwrap();
        assert!((h.accuracy - 4.0 / 6.0).abs() < 1e-12);
        assert!((h.per_part[0].iou - 0.5).abs() < 1e-12 && h.per_part[0].name.as_deref() == Some("seat"));
        assert!((h.miou - 0.75).abs() < 1e-12);
        // One label matched to each part, the other half of part 0 to none.
        assert_eq!(h.per_part[1].matched, vec![9]);
        assert!(h.per_part[0].matched == vec![7] || h.per_part[0].matched == vec![8], "{:?}", h.per_part);
        // Majority vote: 7 and 8 both → 0; everything right.
        let v = pooled.score(LabelMapping::MajorityVote, &names).unwrap();
        assert_eq!((v.accuracy, v.miou), (1.0, 1.0));
        assert_eq!(v.map, [(7, 0), (8, 0), (9, 1)].into());
        assert_eq!((v.per_part[0].matched.clone(), v.per_part[1].matched.clone()), (vec![7, 8], vec![9]));
        // A predicted label over two parts: the vote takes the larger overlap; IoU of part 1
        // is then 0 (nothing maps to it).
        let mut merged = PooledCounts::default();
        merged.add(&[3, 3, 3, 3, 3, 3], &truth);
        let v = merged.score(LabelMapping::MajorityVote, &names).unwrap();
        assert!((v.per_part[0].iou - 4.0 / 6.0).abs() < 1e-12 && v.per_part[1].iou == 0.0);
    }

    #[test]
    fn maps_are_the_best_ones_on_small_cases() {
        let mut seed = 17u64;
        let mut next = |m: u64| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 33) % m) as i32
        };
        for _ in 0..200 {
            let n = 1 + next(12) as usize;
            let truth: Vec<i32> = (0..n).map(|_| next(3)).collect();
            let pred: Vec<i32> = (0..n).map(|_| next(4)).collect();
            let mut pooled = PooledCounts::default();
            pooled.add(&pred, &truth);
            let none = BTreeMap::new();
            let h = pooled.score(LabelMapping::Hungarian, &none).unwrap().accuracy;
            let v = pooled.score(LabelMapping::MajorityVote, &none).unwrap().accuracy;
            assert!((h - brute_force_best(&pred, &truth, true)).abs() < 1e-12, "{pred:?} {truth:?}");
            assert!((v - brute_force_best(&pred, &truth, false)).abs() < 1e-12, "{pred:?} {truth:?}");
        }
    }
}
