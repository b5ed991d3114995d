//! The contingency table of two labellings of the same points, and the Rand Index from it in
//! O(points + K²) instead of over all point pairs.
use std::collections::HashMap;

use crate::EvalError;

/// Counts of points per (label of a, label of b).
#[derive(Debug, Clone, PartialEq)]
pub struct Contingency {
    /// Distinct labels of a and of b, in first-seen order.
    pub labels_a: Vec<i32>,
    pub labels_b: Vec<i32>,
    /// Row-major `labels_a.len() × labels_b.len()`.
    pub counts: Vec<u64>,
}

fn index_of(labels: &mut Vec<i32>, map: &mut HashMap<i32, usize>, label: i32) -> usize {
    *map.entry(label).or_insert_with(|| {
        labels.push(label);
        labels.len() - 1
    })
}

impl Contingency {
    pub fn new(a: &[i32], b: &[i32]) -> Result<Self, EvalError> {
        if a.len() != b.len() {
            return Err(EvalError::Length { a: a.len(), b: b.len() });
        }
        let (mut labels_a, mut labels_b) = (Vec::new(), Vec::new());
        let (mut map_a, mut map_b) = (HashMap::new(), HashMap::new());
        let pairs: Vec<(usize, usize)> = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (index_of(&mut labels_a, &mut map_a, x), index_of(&mut labels_b, &mut map_b, y)))
            .collect();
        let mut counts = vec![0u64; labels_a.len() * labels_b.len()];
        for (i, j) in pairs {
            counts[i * labels_b.len() + j] += 1;
        }
        Ok(Self { labels_a, labels_b, counts })
    }

    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// The Rand Index: the fraction of point pairs on which the two labellings agree (both
    /// together or both apart). 1 for fewer than two points.
    pub fn rand_index(&self) -> f64 {
        let pairs = |n: u64| (n as f64) * (n as f64 - 1.0) / 2.0;
        let n = self.total();
        if n < 2 {
            return 1.0;
        }
        let cols = self.labels_b.len();
        let together_both: f64 = self.counts.iter().map(|&c| pairs(c)).sum();
        let together_a: f64 = self.counts.chunks(cols.max(1)).map(|row| pairs(row.iter().sum())).sum();
        let together_b: f64 = (0..cols).map(|j| pairs(self.counts.iter().skip(j).step_by(cols).sum())).sum();
        // Disagreeing pairs: together in one labelling, apart in the other.
        let disagree = together_a + together_b - 2.0 * together_both;
        1.0 - disagree / pairs(n)
    }
}

/// The Rand Index of two labellings of the same points.
pub fn rand_index(a: &[i32], b: &[i32]) -> Result<f64, EvalError> {
    Ok(Contingency::new(a, b)?.rand_index())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute_force(a: &[i32], b: &[i32]) -> f64 {
        let n = a.len();
        if n < 2 {
            return 1.0;
        }
        let mut agree = 0u64;
        for i in 0..n {
            for j in i + 1..n {
                agree += u64::from((a[i] == a[j]) == (b[i] == b[j]));
            }
        }
        agree as f64 / (n * (n - 1) / 2) as f64
    }

    #[test]
    fn known_values() {
        assert_eq!(rand_index(&[1, 1, 2, 2, 3], &[5, 5, 6, 6, 7]).unwrap(), 1.0);
        // a = {0,1,2}{3,4,5}, b = {0,1}{2,3}{4,5}, 15 pairs. Together in a: 6 pairs, in b: 3,
        // in both: 2 ((0,1) and (4,5)) → disagreeing pairs 6 + 3 − 2·2 = 5.
        let ri = rand_index(&[0, 0, 0, 1, 1, 1], &[0, 0, 1, 1, 2, 2]).unwrap();
        assert!((ri - 10.0 / 15.0).abs() < 1e-12, "{ri}");
        // Everything in one part vs every point alone: every pair disagrees.
        assert_eq!(rand_index(&[0, 0, 0], &[1, 2, 3]).unwrap(), 0.0);
        assert_eq!(rand_index(&[4], &[9]).unwrap(), 1.0);
        assert!(rand_index(&[1, 2], &[1]).is_err());
    }

    proptest! {
        #[test]
        fn matches_the_pairwise_count(labels in proptest::collection::vec((0i32..4, 0i32..5), 0..120)) {
            let (a, b): (Vec<i32>, Vec<i32>) = labels.into_iter().unzip();
            let fast = rand_index(&a, &b).unwrap();
            prop_assert!((fast - brute_force(&a, &b)).abs() < 1e-9);
            prop_assert!((fast - rand_index(&b, &a).unwrap()).abs() < 1e-12, "symmetric");
        }
    }
}
