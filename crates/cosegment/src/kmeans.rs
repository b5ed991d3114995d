//! The baselines the issue compares against: per-shape K-means on point coordinates, and on
//! the frozen prior's per-point whole-shape features. Neither knows about the other shapes,
//! which is exactly what co-segmentation adds.
use std::time::Instant;

use coseg_geometry::{SeededRng, derive_seed};
use coseg_prior::TrainedPrior;
use coseg_store::Dataset;

use crate::CosegError;
use crate::run::{CosegResult, plans, prior_shape_features, select_shapes};

/// K-means (k-means++ seeding, Lloyd iterations until stable or `iterations`) over `rows`
/// vectors of `dim` values; returns a label per row.
pub fn kmeans(data: &[f32], dim: usize, k: usize, seed: u64, iterations: usize) -> Vec<i32> {
    let rows = data.len() / dim.max(1);
    if rows == 0 || k == 0 {
        return Vec::new();
    }
    let row = |i: usize| &data[i * dim..(i + 1) * dim];
    let dist = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum::<f32>();
    let mut rng = SeededRng::new(seed);
    let mut centres: Vec<Vec<f32>> = vec![row(rng.below(rows)).to_vec()];
    let mut nearest: Vec<f32> = (0..rows).map(|i| dist(row(i), &centres[0])).collect();
    while centres.len() < k.min(rows) {
        let total: f64 = nearest.iter().map(|&d| f64::from(d)).sum();
        let next = if total <= 0.0 {
            rng.below(rows)
        } else {
            let mut target = rng.unit_f64() * total;
            let mut pick = rows - 1;
            for (i, &d) in nearest.iter().enumerate() {
                target -= f64::from(d);
                if target <= 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        };
        centres.push(row(next).to_vec());
        for (i, n) in nearest.iter_mut().enumerate() {
            *n = n.min(dist(row(i), &centres[centres.len() - 1]));
        }
    }
    let mut labels = vec![0i32; rows];
    for _ in 0..iterations {
        let mut changed = false;
        for (i, label) in labels.iter_mut().enumerate() {
            let best = (0..centres.len())
                .min_by(|&a, &b| dist(row(i), &centres[a]).total_cmp(&dist(row(i), &centres[b])))
                .unwrap_or(0) as i32;
            changed |= best != *label;
            *label = best;
        }
        let mut sums = vec![vec![0f64; dim]; centres.len()];
        let mut counts = vec![0usize; centres.len()];
        for (i, &l) in labels.iter().enumerate() {
            counts[l as usize] += 1;
            for (s, &x) in sums[l as usize].iter_mut().zip(row(i)) {
                *s += f64::from(x);
            }
        }
        for ((c, s), &n) in centres.iter_mut().zip(&sums).zip(&counts) {
            if n > 0 {
                *c = s.iter().map(|&v| (v / n as f64) as f32).collect();
            }
        }
        if !changed {
            break;
        }
    }
    labels
}

/// One K-means clustering of every point of a set, on the L2-normalised per-point features
/// `[C, N]` of each shape: labels per shape and point, in one label space for the set.
pub(crate) fn set_kmeans(features: &[coseg_nn::tch::Tensor], k: usize, seed: u64) -> Result<Vec<Vec<i32>>, CosegError> {
    let mut data = Vec::new();
    let mut points = Vec::with_capacity(features.len());
    let mut dim = 0;
    for f in features {
        let rows = f.transpose(0, 1).contiguous();
        let norms = rows.norm_scalaropt_dim(2, &[1i64][..], true).clamp_min(1e-8);
        let normalised = (&rows / norms).flatten(0, -1);
        dim = f.size()[0] as usize;
        points.push(f.size()[1] as usize);
        data.extend(Vec::<f32>::try_from(normalised)?);
    }
    let labels = kmeans(&data, dim, k, derive_seed(seed, "set-kmeans"), 50);
    let mut per_shape = Vec::with_capacity(points.len());
    let mut start = 0;
    for n in points {
        per_shape.push(labels[start..start + n].to_vec());
        start += n;
    }
    Ok(per_shape)
}

/// The baselines of `coseg cosegment --baseline`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Baseline {
    /// K-means on each shape's point coordinates.
    KmeansXyz,
    /// K-means on each shape's frozen-prior whole-shape features.
    KmeansPrior,
}

impl Baseline {
    pub fn name(self) -> &'static str {
        match self {
            Baseline::KmeansXyz => "kmeans-xyz",
            Baseline::KmeansPrior => "kmeans-prior",
        }
    }
}

/// Labels every shape of the set with a per-shape K-means baseline.
pub fn baseline(
    prior: &TrainedPrior,
    dataset: &Dataset,
    category: &str,
    ids: &[String],
    k: usize,
    kind: Baseline,
    seed: u64,
) -> Result<CosegResult, CosegError> {
    if k < 2 {
        return Err(CosegError::BadK { k });
    }
    let started = Instant::now();
    let (category, shapes) = select_shapes(dataset, prior, category, ids)?;
    let features: Vec<(Vec<f32>, usize)> = match kind {
        Baseline::KmeansXyz => shapes.iter().map(|s| (s.points.iter().flatten().copied().collect(), 3)).collect(),
        Baseline::KmeansPrior => {
            let plans = plans(&shapes, prior, dataset)?;
            prior_shape_features(prior, &shapes, &plans)?
                .into_iter()
                .map(|f| {
                    let dim = f.size()[0] as usize;
                    let rows = f.transpose(0, 1).contiguous().flatten(0, -1);
                    Vec::<f32>::try_from(rows).map(|v| (v, dim))
                })
                .collect::<Result<_, _>>()?
        }
    };
    let labels: Vec<Vec<i32>> = features
        .iter()
        .zip(&shapes)
        .map(|((data, dim), s)| kmeans(data, *dim, k, derive_seed(seed, &s.shape_id), 100))
        .collect();
    Ok(CosegResult::from_labels(kind.name(), category, shapes, labels, k, seed, started))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kmeans_separates_well_separated_blobs() {
        let mut data = Vec::new();
        for (i, centre) in [[0.0f32, 0.0], [10.0, 0.0], [0.0, 10.0]].iter().enumerate() {
            for j in 0..20 {
                let d = (j as f32 * 0.37 + i as f32).sin() * 0.5;
                data.extend([centre[0] + d, centre[1] - d]);
            }
        }
        let labels = kmeans(&data, 2, 3, 7, 50);
        for blob in labels.chunks(20) {
            assert!(blob.iter().all(|&l| l == blob[0]), "{blob:?}");
        }
        assert_ne!(labels[0], labels[20]);
        assert_ne!(labels[20], labels[40]);
        assert_eq!(labels, kmeans(&data, 2, 3, 7, 50), "deterministic");
    }
}
