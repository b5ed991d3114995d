//! The contingency table of two labellings of the same elements, and the Rand Index from it
//! in O(elements + K²) instead of over all element pairs. Elements may carry weights (face
//! areas): a pair then counts with the product of its weights, so the unweighted index is
//! the case of unit weights.
use std::collections::HashMap;

use crate::EvalError;

/// Weight sums per (label of a, label of b).
#[derive(Debug, Clone, PartialEq)]
pub struct Contingency {
    /// Distinct labels of a and of b, in first-seen order.
    pub labels_a: Vec<i32>,
    pub labels_b: Vec<i32>,
    /// Row-major `labels_a.len() × labels_b.len()`: the summed weight of each cell (its
    /// element count when unweighted).
    pub counts: Vec<f64>,
    /// The summed squared weights of each cell: a pair of distinct elements i, j in one cell
    /// weighs w_i·w_j, and Σ_{i<j} w_i w_j = ((Σw)² − Σw²) / 2.
    squares: Vec<f64>,
}

fn index_of(labels: &mut Vec<i32>, map: &mut HashMap<i32, usize>, label: i32) -> usize {
    *map.entry(label).or_insert_with(|| {
        labels.push(label);
        labels.len() - 1
    })
}

impl Contingency {
    pub fn new(a: &[i32], b: &[i32]) -> Result<Self, EvalError> {
        Self::build(a, b, None)
    }

    /// The table with element `i` weighing `weights[i]` (finite, not negative).
    pub fn weighted(a: &[i32], b: &[i32], weights: &[f64]) -> Result<Self, EvalError> {
        if weights.len() != a.len() {
            return Err(EvalError::Length { a: a.len(), b: weights.len() });
        }
        Self::build(a, b, Some(weights))
    }

    fn build(a: &[i32], b: &[i32], weights: Option<&[f64]>) -> Result<Self, EvalError> {
        if a.len() != b.len() {
            return Err(EvalError::Length { a: a.len(), b: b.len() });
        }
        let (mut labels_a, mut labels_b) = (Vec::new(), Vec::new());
        let (mut map_a, mut map_b) = (HashMap::new(), HashMap::new());
        let cells: Vec<(usize, usize)> = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (index_of(&mut labels_a, &mut map_a, x), index_of(&mut labels_b, &mut map_b, y)))
            .collect();
        let size = labels_a.len() * labels_b.len();
        let (mut counts, mut squares) = (vec![0.0; size], vec![0.0; size]);
        for (e, (i, j)) in cells.into_iter().enumerate() {
            let w = weights.map_or(1.0, |w| w[e]);
            counts[i * labels_b.len() + j] += w;
            squares[i * labels_b.len() + j] += w * w;
        }
        Ok(Self { labels_a, labels_b, counts, squares })
    }

    pub fn total(&self) -> f64 {
        self.counts.iter().sum()
    }

    /// The Rand Index: the (weighted) fraction of element pairs on which the two labellings
    /// agree (both together or both apart). 1 when there is no pair.
    pub fn rand_index(&self) -> f64 {
        let cols = self.labels_b.len().max(1);
        let sum_sq: f64 = self.squares.iter().sum();
        // The weight of the pairs inside a group of elements: (S² − Σw²) / 2.
        let pairs = |sum: f64, squares: f64| (sum * sum - squares) / 2.0;
        let all = pairs(self.total(), sum_sq);
        if all <= 0.0 {
            return 1.0;
        }
        let together_both: f64 = self.counts.iter().zip(&self.squares).map(|(&c, &s)| pairs(c, s)).sum();
        let together_a: f64 = self
            .counts
            .chunks(cols)
            .zip(self.squares.chunks(cols))
            .map(|(row, sq)| pairs(row.iter().sum(), sq.iter().sum()))
            .sum();
        let together_b: f64 = (0..self.labels_b.len())
            .map(|j| {
                let column = |v: &[f64]| v.iter().skip(j).step_by(cols).sum::<f64>();
                pairs(column(&self.counts), column(&self.squares))
            })
            .sum();
        // Disagreeing pairs: together in one labelling, apart in the other.
        let disagree = together_a + together_b - 2.0 * together_both;
        (1.0 - disagree / all).clamp(0.0, 1.0)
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

    fn brute_force(a: &[i32], b: &[i32], w: &[f64]) -> f64 {
        let n = a.len();
        let (mut agree, mut all) = (0.0, 0.0);
        for i in 0..n {
            for j in i + 1..n {
                let pair = w[i] * w[j];
                all += pair;
                if (a[i] == a[j]) == (b[i] == b[j]) {
                    agree += pair;
                }
            }
        }
        if all <= 0.0 { 1.0 } else { agree / all }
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

    #[test]
    fn weights_count_per_pair() {
        // Three faces; a joins 0 and 1, b joins 1 and 2. With weights 2, 1, 1 the pairs weigh
        // (0,1) 2, (0,2) 2, (1,2) 1; they disagree on (0,1) and (1,2) → RI = 2 / 5.
        let c = Contingency::weighted(&[0, 0, 1], &[0, 1, 1], &[2.0, 1.0, 1.0]).unwrap();
        assert!((c.rand_index() - 2.0 / 5.0).abs() < 1e-12, "{}", c.rand_index());
        // Unit weights are the unweighted index.
        let unit = Contingency::weighted(&[0, 0, 1], &[0, 1, 1], &[1.0; 3]).unwrap();
        assert_eq!(unit.rand_index(), rand_index(&[0, 0, 1], &[0, 1, 1]).unwrap());
        assert!(Contingency::weighted(&[0], &[0], &[1.0, 2.0]).is_err());
    }

    proptest! {
        #[test]
        fn matches_the_pairwise_count(labels in proptest::collection::vec((0i32..4, 0i32..5, 0.0f64..3.0), 0..120)) {
            let a: Vec<i32> = labels.iter().map(|l| l.0).collect();
            let b: Vec<i32> = labels.iter().map(|l| l.1).collect();
            let w: Vec<f64> = labels.iter().map(|l| l.2).collect();
            let fast = rand_index(&a, &b).unwrap();
            prop_assert!((fast - brute_force(&a, &b, &vec![1.0; a.len()])).abs() < 1e-9);
            prop_assert!((fast - rand_index(&b, &a).unwrap()).abs() < 1e-12, "symmetric");
            let weighted = Contingency::weighted(&a, &b, &w).unwrap().rand_index();
            prop_assert!((weighted - brute_force(&a, &b, &w)).abs() < 1e-9, "{weighted}");
        }
    }
}
