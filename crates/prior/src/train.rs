//! Training the prior: epochs over every part of every inconsistent segmentation, each
//! corrupted afresh by the preset's noise, class-weighted NLL, Adam. A checkpoint is written
//! after every epoch; a rerun resumes from the last one and ends where an uninterrupted run
//! would, because every epoch's randomness is derived from (seed, epoch) alone and the
//! optimiser's moments are part of the checkpoint.
use std::time::Instant;

use coseg_geometry::{SeededRng, derive_seed};
use coseg_nn::Adam;
use coseg_nn::tch::{self, Device, Tensor, nn};
use coseg_store::{Dataset, Location};

use crate::checkpoint::{CHECKPOINT_FILE, Checkpoint, TrainingMetadata};
use crate::noise::corrupt;
use crate::side_by_side::ShapeBranch;
use crate::{GroupingPlan, PartPrior, PlanBatch, PriorConfig, PriorError, TrainingSet, grouping_plans};

#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub category: String,
    /// Fraction of the category's shapes kept out of training for evaluation.
    pub holdout: f64,
    /// Overrides the preset's epoch count.
    pub epochs: Option<usize>,
    /// Runs the whole-shape encoder's half of each step on a second thread, beside the MSG
    /// encoder's and the head's (presets whose MSG encoder does not see the indicator; others
    /// train on one thread). The prior is the same to the bit either way (`side_by_side`): a job gives a
    /// task the second thread when a worker of its process has nothing to do in the stage.
    pub second_thread: bool,
}

/// What the training loop reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum TrainEvent {
    /// Training starts (or resumes) at `epoch` of `epochs`, with `steps` batches per epoch.
    Start {
        epoch: usize,
        epochs: usize,
        steps: usize,
        samples: usize,
    },
    Step {
        epoch: usize,
        step: usize,
        loss: f64,
    },
    Epoch {
        epoch: usize,
        loss: f64,
        seconds: f64,
    },
}

/// The outcome of `train`.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub metadata: TrainingMetadata,
    /// Epochs this call ran (0 when the checkpoint was already complete).
    pub epochs_run: usize,
    pub resumed_from: usize,
}

/// The held-out shapes of a category: a seeded choice, so that training and evaluation agree
/// and reruns choose the same.
pub fn held_out_shapes(mut ids: Vec<String>, fraction: f64, seed: u64) -> Vec<String> {
    ids.sort();
    if fraction <= 0.0 || ids.len() < 2 {
        return Vec::new();
    }
    let count = ((fraction * ids.len() as f64).round() as usize).clamp(1, ids.len() - 1);
    SeededRng::new(derive_seed(seed, "held-out")).shuffle(&mut ids);
    let mut held: Vec<String> = ids.into_iter().take(count).collect();
    held.sort();
    held
}

/// One batch's inputs: per row (sample) its shape's plans, per distinct shape its plans
/// again (the whole-shape encoder runs on those), the row → distinct shape map, noisy
/// indicators `[B, N]` and clean labels `[B, N]`.
pub(crate) struct TrainingBatch {
    pub rows: PlanBatch,
    pub shapes: PlanBatch,
    pub shape_rows: Tensor,
    pub indicator: Tensor,
    pub clean: Tensor,
}

impl TrainingBatch {
    /// `shapes` and `plans` are `set.shapes` and their plans, or an epoch's augmented
    /// copies of them (the same points in the same order, so the samples' indicators hold).
    pub(crate) fn new(
        set: &TrainingSet,
        shapes: &[coseg_store::ShapeRecord],
        plans: &[GroupingPlan],
        chunk: &[usize],
        noisy: &[Vec<f32>],
        device: Device,
    ) -> Self {
        let samples: Vec<&crate::PartSample> = chunk.iter().map(|&i| &set.samples[i]).collect();
        let rows: Vec<usize> = samples.iter().map(|s| s.shape).collect();
        let mut distinct: Vec<usize> = Vec::new();
        let shape_rows: Vec<i64> = rows
            .iter()
            .map(|&shape| {
                let at = distinct.iter().position(|&d| d == shape).unwrap_or_else(|| {
                    distinct.push(shape);
                    distinct.len() - 1
                });
                at as i64
            })
            .collect();
        let batch = PlanBatch::for_shapes(shapes, plans, &rows, device);
        let (b, n) = (batch.batch, batch.points);
        let flat_noisy: Vec<f32> = noisy.iter().flatten().copied().collect();
        let flat_clean: Vec<i64> = samples.iter().flat_map(|s| s.indicator.iter().map(|&c| i64::from(c))).collect();
        Self {
            shapes: PlanBatch::for_shapes(shapes, plans, &distinct, device),
            rows: batch,
            shape_rows: Tensor::from_slice(&shape_rows).to_device(device),
            indicator: Tensor::from_slice(&flat_noisy).view([b, n]).to_device(device),
            clean: Tensor::from_slice(&flat_clean).view([b, n]).to_device(device),
        }
    }

    pub(crate) fn forward(&self, network: &PartPrior, train: bool) -> Result<crate::network::PriorOutput, PriorError> {
        network.forward_shared(&self.rows, &self.shapes, &self.shape_rows, &self.indicator, train)
    }
}

/// One epoch's sample order. Free: a shuffle of every sample. With `shapes_per_batch`: each
/// shape's samples shuffled and cut into runs of `batch / shapes_per_batch`, the runs of all
/// shapes shuffled and laid end to end, so a batch of `batch` consecutive samples spans about
/// `shapes_per_batch` shapes. Every sample appears once either way.
pub(crate) fn epoch_order(
    set: &TrainingSet,
    batch: usize,
    shapes_per_batch: Option<usize>,
    rng: &mut SeededRng,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..set.samples.len()).collect();
    rng.shuffle(&mut order);
    let Some(per_batch) = shapes_per_batch else { return order };
    let run = batch.div_ceil(per_batch.max(1)).max(1);
    let mut by_shape: Vec<Vec<usize>> = vec![Vec::new(); set.shapes.len()];
    for i in order {
        by_shape[set.samples[i].shape].push(i);
    }
    let mut runs: Vec<Vec<usize>> = by_shape.iter().flat_map(|s| s.chunks(run).map(<[usize]>::to_vec)).collect();
    rng.shuffle(&mut runs);
    runs.into_iter().flatten().collect()
}

/// Trains (or resumes training of) the prior of `options.category` from `dataset`, writing
/// the checkpoint to `out` after every epoch. A checkpoint of another preset or of other
/// training data under `out` is an error and is left as it is.
pub fn train(
    config: &PriorConfig,
    preset_text: &str,
    dataset: &Dataset,
    out: &Location,
    options: &TrainOptions,
    on_event: &mut dyn FnMut(&TrainEvent),
) -> Result<TrainSummary, PriorError> {
    let file = out.child(CHECKPOINT_FILE).url().to_string();
    let existing = Checkpoint::read(out)?;
    let t = &config.training;
    let epochs = options.epochs.unwrap_or(t.epochs);
    let category = dataset.category(&options.category)?.name.clone();

    let all_ids: Vec<String> = dataset.read_shapes(&category)?.into_iter().map(|s| s.shape_id).collect();
    let held_out = held_out_shapes(all_ids, options.holdout, t.seed);
    let set =
        TrainingSet::from_dataset(dataset, &category, config.part_rules(), &|id| !held_out.iter().any(|h| h == id))?;
    let shapes: Vec<String> = set.shapes.iter().map(|s| s.shape_id.clone()).collect();

    if let Some(previous) = &existing {
        if previous.config != *config {
            return Err(PriorError::Checkpoint {
                file,
                message: format!(
                    "holds a prior of preset '{}', not '{}'; nothing was overwritten (choose another --out)",
                    previous.config.name, config.name
                ),
            });
        }
        let m = &previous.metadata;
        if m.category != category || m.shapes != shapes || m.samples != set.samples.len() {
            return Err(PriorError::Checkpoint {
                file,
                message: format!(
                    "holds a prior trained on other data ({} shapes of '{}'); nothing was overwritten (choose another --out)",
                    m.shapes.len(),
                    m.category
                ),
            });
        }
    }

    let plans = grouping_plans(&set.shapes, config, dataset.location().url())?;
    let device = Device::Cpu;
    let vs = nn::VarStore::new(device);
    let network = PartPrior::new(&vs.root(), config);
    coseg_nn::seeded_init(&vs, t.seed);
    let mut adam = Adam::new(&vs, t.learning_rate);
    let mut metadata = TrainingMetadata {
        category: category.clone(),
        data: dataset.location().url().to_string(),
        shapes,
        held_out,
        samples: set.samples.len(),
        epochs_target: epochs,
        epochs_completed: 0,
        epoch_losses: Vec::new(),
        epoch_seconds: Vec::new(),
        adam_steps: 0,
        coseg_version: env!("CARGO_PKG_VERSION").to_string(),
    };
    if let Some(previous) = &existing {
        previous.load_weights(&vs, &file)?;
        adam.restore(previous.metadata.adam_steps, |name| previous.tensors.get(&format!("adam/{name}"))).map_err(
            |name| PriorError::Checkpoint { file: file.clone(), message: format!("no optimiser state for '{name}'") },
        )?;
        metadata.epochs_completed = previous.metadata.epochs_completed;
        metadata.epoch_losses = previous.metadata.epoch_losses.clone();
        metadata.epoch_seconds = previous.metadata.epoch_seconds.clone();
        metadata.adam_steps = previous.metadata.adam_steps;
    }
    let resumed_from = metadata.epochs_completed;
    let steps = set.samples.len().div_ceil(t.batch);
    on_event(&TrainEvent::Start { epoch: resumed_from, epochs, steps, samples: set.samples.len() });
    let class_weights = Tensor::from_slice(&t.class_weights.map(|w| w as f32)).to_device(device);
    let threads = tch::get_num_threads().max(1) as usize;
    let mut apart = network
        .shape_encoder_apart()
        .map(|encoder| ShapeBranch::new(encoder, options.second_thread, threads))
        .transpose()?;

    for epoch in resumed_from..epochs {
        let started = Instant::now();
        // Reseeded per epoch, so a resumed run draws the masks an uninterrupted one does.
        network.seed_dropout(derive_seed(t.seed, &format!("dropout-{epoch}")));
        let mut rng = SeededRng::new(derive_seed(t.seed, &format!("epoch-{epoch}")));
        let order = epoch_order(&set, t.batch, t.shapes_per_batch, &mut rng);
        let augmented = t
            .augment
            .map(|augmentation| {
                let shapes = crate::augment::epoch_shapes(&set.shapes, &augmentation, t.seed, epoch);
                grouping_plans(&shapes, config, dataset.location().url()).map(|plans| (shapes, plans))
            })
            .transpose()?;
        let (epoch_shapes, epoch_plans) =
            augmented.as_ref().map_or((&set.shapes[..], &plans[..]), |(shapes, plans)| (&shapes[..], &plans[..]));
        let mut total = 0.0;
        for (step, chunk) in order.chunks(t.batch).enumerate() {
            let noisy: Vec<Vec<f32>> =
                chunk.iter().map(|&i| corrupt(&set.samples[i].indicator, &t.noise, &mut rng)).collect();
            let batch = TrainingBatch::new(&set, epoch_shapes, epoch_plans, chunk, &noisy, device);
            let (out, encoders) = match &mut apart {
                Some(branch) => batch.forward_apart(&network, branch).map(|(out, apart)| (out, Some(apart)))?,
                None => (batch.forward(&network, true)?, None),
            };
            let loss = out.log_probs.nll_loss_nd::<Tensor>(
                &batch.clean,
                Some(class_weights.shallow_clone()),
                tch::Reduction::Mean,
                -100,
            );
            let value = loss.f_double_value(&[])?;
            if !value.is_finite() {
                return Err(PriorError::Diverged { file, epoch, step, kept: metadata.epochs_completed });
            }
            adam.zero_grad();
            loss.backward();
            if let (Some(branch), Some(encoders)) = (&mut apart, encoders) {
                encoders.backward(branch)?;
            }
            adam.step();
            total += value;
            on_event(&TrainEvent::Step { epoch, step, loss: value });
        }
        let loss = total / steps as f64;
        let seconds = started.elapsed().as_secs_f64();
        metadata.epochs_completed = epoch + 1;
        metadata.epoch_losses.push(loss);
        metadata.epoch_seconds.push(seconds);
        metadata.adam_steps = adam.steps();
        let mut tensors = Checkpoint::weights_of(&vs);
        tensors.extend(adam.state().into_iter().map(|(name, t)| (format!("adam/{name}"), t)));
        let checkpoint = Checkpoint {
            preset_text: preset_text.to_string(),
            config: config.clone(),
            metadata: metadata.clone(),
            tensors,
        };
        checkpoint.write(out)?;
        tracing::info!(epoch, loss, seconds, "prior epoch done");
        on_event(&TrainEvent::Epoch { epoch, loss, seconds });
    }
    Ok(TrainSummary { epochs_run: epochs.saturating_sub(resumed_from), resumed_from, metadata })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PartSample;
    use coseg_store::ShapeRecord;

    /// `parts[s]` samples of shape s.
    fn set(parts: &[usize]) -> TrainingSet {
        let shapes = (0..parts.len()).map(|s| ShapeRecord::example("chair", &format!("c{s}"))).collect();
        let samples = parts
            .iter()
            .enumerate()
            .flat_map(|(shape, &n)| {
                (0..n).map(move |label| PartSample {
                    shape,
                    segmentation_id: "human-0".into(),
                    label: label as i32,
                    indicator: Vec::new(),
                })
            })
            .collect();
        TrainingSet { shapes, samples }
    }

    fn distinct_shapes(set: &TrainingSet, chunk: &[usize]) -> usize {
        let mut shapes: Vec<usize> = chunk.iter().map(|&i| set.samples[i].shape).collect();
        shapes.sort_unstable();
        shapes.dedup();
        shapes.len()
    }

    #[test]
    fn shape_grouped_batches_hold_every_sample_once_and_few_shapes() {
        let set = set(&[30, 17, 25, 8, 40, 12, 33, 21]);
        let free = epoch_order(&set, 16, None, &mut SeededRng::new(3));
        let grouped = epoch_order(&set, 16, Some(4), &mut SeededRng::new(3));
        for order in [&free, &grouped] {
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(sorted, (0..set.samples.len()).collect::<Vec<_>>());
        }
        // Runs of 4 parts of one shape: a batch of 16 meets at most 5 shapes (a run can
        // straddle two batches, and a shape's last run can be short).
        let most = grouped.chunks(16).map(|c| distinct_shapes(&set, c)).max().unwrap();
        assert!(most <= 8, "{most}");
        let mean_grouped: f64 =
            grouped.chunks(16).map(|c| distinct_shapes(&set, c) as f64).sum::<f64>() / grouped.chunks(16).len() as f64;
        let mean_free: f64 =
            free.chunks(16).map(|c| distinct_shapes(&set, c) as f64).sum::<f64>() / free.chunks(16).len() as f64;
        assert!(mean_grouped <= 5.0 && mean_free > 6.0, "grouped {mean_grouped}, free {mean_free}");
        // Deterministic for a seed, different across seeds.
        assert_eq!(grouped, epoch_order(&set, 16, Some(4), &mut SeededRng::new(3)));
        assert_ne!(grouped, epoch_order(&set, 16, Some(4), &mut SeededRng::new(4)));
    }
}
