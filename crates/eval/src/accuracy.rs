//! Category-wide accuracy: one map from predicted labels to ground-truth labels for the whole
//! category (Hungarian on the point counts), then the fraction of points it gets right. Unlike
//! the Rand Index, it needs the labels to be consistent across shapes: a labelling that is
//! right per shape but permuted from shape to shape scores low.
use std::collections::{BTreeMap, BTreeSet};

/// The accuracy of `pairs` (predicted, truth labels per shape) under the best single label
/// map; predicted labels left without a truth label count as wrong. 1 for no points.
pub fn label_map_accuracy<'a>(pairs: impl IntoIterator<Item = (&'a [i32], &'a [i32])>) -> f64 {
    let mut counts: BTreeMap<(i32, i32), i64> = BTreeMap::new();
    let mut total = 0i64;
    for (pred, truth) in pairs {
        for (&p, &t) in pred.iter().zip(truth) {
            *counts.entry((p, t)).or_default() += 1;
            total += 1;
        }
    }
    if total == 0 {
        return 1.0;
    }
    // Dense row and column indices of the labels that occur.
    let index = |labels: BTreeSet<i32>| -> BTreeMap<i32, usize> {
        labels.into_iter().enumerate().map(|(i, l)| (l, i)).collect()
    };
    let preds = index(counts.keys().map(|k| k.0).collect());
    let truths = index(counts.keys().map(|k| k.1).collect());
    let n = preds.len().max(truths.len());
    let mut weights = vec![0i64; n * n];
    for (&(p, t), &c) in &counts {
        weights[preds[&p] * n + truths[&t]] = c;
    }
    let map = coseg_stitch::best_assignment(&weights, n);
    let right: i64 = (0..n).map(|row| weights[row * n + map[row]]).sum();
    right as f64 / total as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_map_for_the_whole_category() {
        let truth: Vec<i32> = vec![0, 0, 1, 1, 2, 2];
        // Consistent under renaming: right everywhere.
        let renamed: Vec<i32> = truth.iter().map(|l| [5, 3, 9][*l as usize]).collect();
        assert_eq!(label_map_accuracy([(&renamed[..], &truth[..]), (&renamed[..], &truth[..])]), 1.0);
        // The second shape permuted differently: no single map fits both.
        let permuted: Vec<i32> = truth.iter().map(|l| [1, 2, 0][*l as usize]).collect();
        let acc = label_map_accuracy([(&truth[..], &truth[..]), (&permuted[..], &truth[..])]);
        assert!((acc - 0.5).abs() < 1e-12, "{acc}");
        // More predicted labels than true ones: the extra label's points are wrong.
        let split: Vec<i32> = vec![0, 3, 1, 1, 2, 2];
        assert!((label_map_accuracy([(&split[..], &truth[..])]) - 5.0 / 6.0).abs() < 1e-12);
        assert_eq!(label_map_accuracy(std::iter::empty()), 1.0);
    }
}
