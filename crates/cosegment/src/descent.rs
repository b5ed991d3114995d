//! Fixed labels moved region by region while the co-segmentation loss falls: how far a
//! labelling is from a local minimum of the objective, with no optimiser in the way.
//!
//! Issue 14 asks whether wrong labels come from the objective or from the search. Scoring a
//! few fixed labellings (`coseg-bench group-loss`) compares the truth with what runs found;
//! this asks the objective itself which labellings near a given one it prefers. Started from
//! the ground truth, a descent that lowers the loss while leaving the truth says the
//! objective, not the search, is what stands between the runs and the truth.

use crate::run::{SetInputs, scoring_passes, with_labelled_set};
use crate::{CosegConfig, CosegError, PointRegions};
use coseg_prior::TrainedPrior;
use coseg_store::Dataset;

/// What [`descend_over_regions`] did.
#[derive(Debug, Clone)]
pub struct Descent {
    /// The labels after the descent, shape by shape, in the order given.
    pub labels: Vec<(String, Vec<i32>)>,
    pub before: f64,
    pub after: f64,
    /// Regions moved to another label, over all sweeps.
    pub moves: usize,
    pub sweeps: usize,
    /// Every move, in the order taken.
    pub log: Vec<RegionMove>,
}

/// One region of one shape given another label by [`descend_over_regions`].
#[derive(Debug, Clone, PartialEq)]
pub struct RegionMove {
    pub shape: String,
    /// The region's points.
    pub points: usize,
    pub from: i32,
    pub to: i32,
    /// The loss's change (negative).
    pub change: f64,
}

/// A shape's best move so far: its labels after it, the losses of the minibatches the shape
/// is in, and the move.
struct Candidate {
    labels: Vec<i32>,
    losses: Vec<f64>,
    change: f64,
    points: usize,
    from: i32,
    to: i32,
}

/// Each shape's best single move of one region (the preset's `regions`, as final labels are
/// made whole over) to another label, taken when it lowers the loss the labels score
/// ([`crate::labeling_loss`]'s: the minibatches of its fixed orders), shape after shape,
/// sweep after sweep until a sweep moves nothing or `max_sweeps` are done. `progress` gets
/// the sweep, the shapes it moved and the loss after it.
///
/// Each candidate rescoring the minibatches its shape is in, a sweep costs regions × (K − 1)
/// × four scoring orders' minibatch passes per shape: about 20 s for the demo's
/// 16 chairs and 120 s for the 22 COSEG chairs on 2 cores. A measuring instrument, not a
/// stage of the job.
pub fn descend_over_regions(
    prior: &TrainedPrior,
    dataset: &Dataset,
    config: &CosegConfig,
    category: &str,
    labelled: &[(String, Vec<i32>)],
    max_sweeps: usize,
    progress: impl FnMut(usize, usize, f64),
) -> Result<Descent, CosegError> {
    with_labelled_set(prior, dataset, config, category, labelled, |set, labels| {
        descend(set, labels, config, max_sweeps, progress)
    })
}

/// [`descend_over_regions`] of the set's `labels` (in the set's order).
fn descend(
    set: &SetInputs<'_>,
    mut labels: Vec<Vec<i32>>,
    config: &CosegConfig,
    max_sweeps: usize,
    mut progress: impl FnMut(usize, usize, f64),
) -> Result<Descent, CosegError> {
    let shapes = set.shapes;
    let regions = PointRegions::read(shapes, config.regions)?;
    let per_shape_regions: Vec<Vec<Vec<usize>>> = match regions.per_shape() {
        Some(per_shape) => per_shape.iter().map(|r| points_by_region(r)).collect(),
        None => {
            return Err(CosegError::Config {
                file: config.name.clone(),
                message: "a descent over regions needs `regions` > 0".into(),
            });
        }
    };
    let chunks: Vec<Vec<usize>> = scoring_passes(shapes.len(), config).into_iter().flatten().collect();
    let score = |labels: &[Vec<i32>], chunk: &[usize]| set.score_fixed(labels, chunk, config).1.terms.total;
    let mut chunk_loss: Vec<f64> = chunks.iter().map(|c| score(&labels, c)).collect();
    let members: Vec<Vec<usize>> =
        (0..shapes.len()).map(|s| (0..chunks.len()).filter(|&c| chunks[c].contains(&s)).collect()).collect();
    let total = |chunk_loss: &[f64]| chunk_loss.iter().sum::<f64>() / chunk_loss.len().max(1) as f64;
    let before = total(&chunk_loss);
    let (mut moves, mut sweeps, mut log) = (0, 0, Vec::new());
    while sweeps < max_sweeps {
        sweeps += 1;
        let mut moved = 0;
        for s in 0..shapes.len() {
            let mut best: Option<Candidate> = None;
            for points in &per_shape_regions[s] {
                let from = labels[s][points[0]];
                for to in 0..config.k as i32 {
                    if to == from {
                        continue;
                    }
                    let mut moved_labels = labels[s].clone();
                    for &p in points {
                        moved_labels[p] = to;
                    }
                    let kept = std::mem::replace(&mut labels[s], moved_labels);
                    let losses: Vec<f64> = members[s].iter().map(|&c| score(&labels, &chunks[c])).collect();
                    let moved_labels = std::mem::replace(&mut labels[s], kept);
                    let change: f64 = members[s].iter().zip(&losses).map(|(&c, l)| l - chunk_loss[c]).sum::<f64>()
                        / chunks.len() as f64;
                    if change < -1e-7 && best.as_ref().is_none_or(|b| change < b.change) {
                        best = Some(Candidate { labels: moved_labels, losses, change, points: points.len(), from, to });
                    }
                }
            }
            if let Some(best) = best {
                log.push(RegionMove {
                    shape: shapes[s].shape_id.clone(),
                    points: best.points,
                    from: best.from,
                    to: best.to,
                    change: best.change,
                });
                labels[s] = best.labels;
                for (&c, l) in members[s].iter().zip(best.losses) {
                    chunk_loss[c] = l;
                }
                moved += 1;
            }
        }
        moves += moved;
        progress(sweeps, moved, total(&chunk_loss));
        if moved == 0 {
            break;
        }
    }
    let after = total(&chunk_loss);
    let labels = shapes.iter().map(|s| s.shape_id.clone()).zip(labels).collect();
    Ok(Descent { labels, before, after, moves, sweeps, log })
}

/// The points of each region, in region order.
fn points_by_region(regions: &[u32]) -> Vec<Vec<usize>> {
    let mut points: std::collections::BTreeMap<u32, Vec<usize>> = std::collections::BTreeMap::new();
    for (p, &r) in regions.iter().enumerate() {
        points.entry(r).or_default().push(p);
    }
    points.into_values().collect()
}
