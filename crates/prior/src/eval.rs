//! How much a trained prior denoises parts it has not seen: on the shapes kept out of
//! training, every part of every inconsistent segmentation is corrupted, and the IoU of the
//! noisy indicator and of the prior's output against the clean part are averaged over parts.
use coseg_geometry::{SeededRng, derive_seed};
use coseg_store::Dataset;
use serde::Serialize;

use crate::noise::{corrupt, iou};
use crate::train::TrainingBatch;
use crate::{Noise, PriorError, TrainedPrior, TrainingSet};

/// The noise evaluation uses when the preset trains with soft jitter (a jittered indicator
/// thresholds back to the clean part, so its IoU would say nothing): the paper's flips.
pub const EVAL_NOISE: Noise = Noise::Flip { min: 0.2, max: 0.3 };

#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub noise: Noise,
    pub seed: u64,
    /// Evaluate on the shapes the prior trained on instead (to tell under- from over-fitting).
    pub training_shapes: bool,
}

impl EvalOptions {
    /// The preset's own noise when it flips, the paper's flips otherwise.
    pub fn for_prior(prior: &TrainedPrior) -> Self {
        let noise = match prior.config.training.noise {
            flip @ Noise::Flip { .. } => flip,
            Noise::Jitter { .. } => EVAL_NOISE,
        };
        Self { noise, seed: 1, training_shapes: false }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    /// Mean IoU of the noisy indicators against the clean parts.
    pub noisy_iou: f64,
    /// Mean IoU of the prior's output against the clean parts.
    pub denoised_iou: f64,
    pub parts: usize,
    pub shapes: usize,
}

/// True when two category names denote the same category ("Chair", "chairs"), also where one
/// is the other with a collection's prefix (MeshCNN's set `coseg_chairs` is of "Chair").
pub fn same_category(a: &str, b: &str) -> bool {
    // Compared by the store's category key, so that a folder named by the key (`{category}`
    // in a job's paths) matches the name its data spells (`four-leg` ~ `Four Leg`).
    let norm = |s: &str| {
        let s = coseg_store::CategoryKey::of(s.trim()).as_str().to_string();
        s.strip_suffix('s').map(str::to_string).unwrap_or(s)
    };
    let (a, b) = (norm(a), norm(b));
    let prefixed =
        |long: &str, short: &str| !short.is_empty() && long.strip_suffix(short).is_some_and(|p| p.ends_with('_'));
    a == b || prefixed(&a, &b) || prefixed(&b, &a)
}

/// Evaluates on the shapes of `category` in `dataset` that the prior did not train on (or,
/// with `training_shapes`, on those it did).
pub fn evaluate(
    prior: &TrainedPrior,
    dataset: &Dataset,
    category: &str,
    options: &EvalOptions,
    on_batch: &mut dyn FnMut(usize, usize),
) -> Result<EvalReport, PriorError> {
    let category = dataset.category(category)?.name.clone();
    if !same_category(&category, &prior.metadata.category) {
        return Err(PriorError::CategoryMismatch { prior: prior.metadata.category.clone(), data: category });
    }
    let trained = &prior.metadata.shapes;
    let keep = |id: &str| trained.iter().any(|t| t == id) == options.training_shapes;
    let set = match TrainingSet::from_dataset(dataset, &category, prior.config.part_rules(), &keep) {
        Err(PriorError::NoSegmentations { .. }) => {
            return Err(PriorError::NothingToEvaluate { data: dataset.location().url().to_string(), category });
        }
        other => other?,
    };
    let plans = crate::grouping_plans(&set.shapes, &prior.config, dataset.location().url())?;
    let mut rng = SeededRng::new(derive_seed(options.seed, "prior-eval"));
    let (mut noisy_sum, mut denoised_sum) = (0.0, 0.0);
    let order: Vec<usize> = (0..set.samples.len()).collect();
    let chunks: Vec<&[usize]> = order.chunks(prior.config.training.batch).collect();
    for (done, chunk) in chunks.iter().enumerate() {
        let noisy: Vec<Vec<f32>> =
            chunk.iter().map(|&i| corrupt(&set.samples[i].indicator, &options.noise, &mut rng)).collect();
        let batch = TrainingBatch::new(&set, &set.shapes, &plans, chunk, &noisy, prior.vs.device());
        let out = coseg_nn::tch::no_grad(|| batch.forward(&prior.network, false))?;
        let predicted: Vec<i64> = Vec::<i64>::try_from(out.log_probs.argmax(1, false).flatten(0, -1))?;
        let n = batch.rows.points as usize;
        for (row, &i) in chunk.iter().enumerate() {
            let clean = &set.samples[i].indicator;
            let noisy_part: Vec<bool> = noisy[row].iter().map(|&x| x > 0.5).collect();
            let denoised: Vec<bool> = predicted[row * n..(row + 1) * n].iter().map(|&x| x == 1).collect();
            noisy_sum += iou(&noisy_part, clean);
            denoised_sum += iou(&denoised, clean);
        }
        on_batch(done + 1, chunks.len());
    }
    let parts = set.samples.len();
    Ok(EvalReport {
        noisy_iou: noisy_sum / parts as f64,
        denoised_iou: denoised_sum / parts as f64,
        parts,
        shapes: set.shapes.len(),
    })
}

#[cfg(test)]
mod category_tests {
    use super::same_category;

    #[test]
    fn plurals_case_and_collection_prefixes_match() {
        assert!(same_category("Chair", "chairs"));
        assert!(same_category("coseg_chairs", "Chair"));
        assert!(same_category("Chair", "coseg_chairs"));
        assert!(!same_category("coseg_vases", "Chair"));
        assert!(!same_category("armchair", "chair"));
        assert!(!same_category("Table", "chairs"));
    }
}
