//! Distilling a category model: the co-segmentation's classifier, trained with cross-entropy
//! on shapes and the labels their stitched co-segmentation gave them.
use std::time::Instant;

use coseg_cosegment::{CosegConfig, PartClassifier, epoch_order, recalibrate_batch_norm};
use coseg_nn::tch::{Kind, Reduction, Tensor, nn};
use coseg_nn::{Adam, seeded_init};
use coseg_prior::{PlanBatch, PriorConfig};
use coseg_store::{RunLayout, ShapeRecord};

use crate::ModelError;
use crate::file::{ModelFile, ModelTraining};
use crate::label::CategoryModel;

/// The presets a model is built from: the prior preset (the backbone and its grouping) and
/// the co-segmentation preset whose classifier it is, with K the category's label count.
#[derive(Debug, Clone)]
pub struct ModelPresets {
    pub prior: PriorConfig,
    pub prior_text: String,
    /// Its K is the category's label count.
    pub coseg: CosegConfig,
    pub coseg_text: String,
}

impl ModelPresets {
    /// Presets from their TOML texts (`*_file` names them in errors); `k` overrides the
    /// co-segmentation preset's K.
    pub fn from_texts(
        prior_text: &str,
        prior_file: &str,
        coseg_text: &str,
        coseg_file: &str,
        k: Option<usize>,
    ) -> Result<Self, ModelError> {
        let prior = PriorConfig::from_toml_str(prior_text, prior_file)?;
        let mut coseg = CosegConfig::from_toml_str(coseg_text, coseg_file)?;
        coseg.k = k.unwrap_or(coseg.k);
        Ok(Self { prior, prior_text: prior_text.to_string(), coseg, coseg_text: coseg_text.to_string() })
    }

    /// The category's label count, the model's outputs.
    pub fn k(&self) -> usize {
        self.coseg.k
    }

    /// Presets read from their files.
    pub fn read(prior: &std::path::Path, coseg: &std::path::Path, k: Option<usize>) -> Result<Self, ModelError> {
        let read = |path: &std::path::Path| {
            std::fs::read_to_string(path).map_err(|source| ModelError::Io { file: path.display().to_string(), source })
        };
        Self::from_texts(&read(prior)?, &prior.display().to_string(), &read(coseg)?, &coseg.display().to_string(), k)
    }
}

/// How a model is trained.
#[derive(Debug, Clone, PartialEq)]
pub struct DistilOptions {
    pub epochs: usize,
    pub learning_rate: f64,
    pub seed: u64,
    /// What the model is made from, recorded in it (a job reuses a model only for the same).
    pub key: String,
    /// One name per label; `label 0`, … when `None`.
    pub label_names: Option<Vec<String>>,
}

impl Default for DistilOptions {
    fn default() -> Self {
        Self { epochs: 30, learning_rate: 1e-3, seed: 0, key: String::new(), label_names: None }
    }
}

fn training_error(category: &str, message: String) -> ModelError {
    ModelError::Training { category: category.to_string(), message }
}

/// Trains a category model on `shapes` with `labels` (per point, in `0..presets.k()`) as
/// targets. Deterministic for a fixed seed and thread count.
pub fn distil(
    presets: &ModelPresets,
    category: &str,
    shapes: &[ShapeRecord],
    labels: &[Vec<i32>],
    options: &DistilOptions,
) -> Result<CategoryModel, ModelError> {
    let started = Instant::now();
    let k = presets.k();
    if shapes.is_empty() {
        return Err(training_error(category, "no shapes to learn from".into()));
    }
    if labels.len() != shapes.len() {
        return Err(ModelError::Internal(format!("{} shapes but {} label rows", shapes.len(), labels.len())));
    }
    for (shape, row) in shapes.iter().zip(labels) {
        if row.len() != shape.points.len() {
            return Err(training_error(
                category,
                format!("shape '{}' has {} points but {} labels", shape.shape_id, shape.points.len(), row.len()),
            ));
        }
        if let Some(bad) = row.iter().find(|&&l| l < 0 || l as usize >= k) {
            return Err(training_error(
                category,
                format!("shape '{}' has label {bad}, outside 0..{k}", shape.shape_id),
            ));
        }
    }
    if let Some(names) = &options.label_names
        && names.len() != k
    {
        return Err(ModelError::Internal(format!("{} label names for K = {k}", names.len())));
    }
    let plans = coseg_prior::grouping_plans(shapes, &presets.prior, category)?;
    let device = coseg_nn::tch::Device::Cpu;
    let vs = nn::VarStore::new(device);
    let classifier = PartClassifier::new(&vs.root(), &presets.prior, &presets.coseg);
    seeded_init(&vs, options.seed);
    let mut adam = Adam::new(&vs, options.learning_rate);
    let minibatch = presets.coseg.schedule.minibatch.min(shapes.len()).max(1);
    let mut epoch_losses = Vec::with_capacity(options.epochs);
    for epoch in 0..options.epochs {
        let order = epoch_order(options.seed, "distil-epoch", epoch, shapes.len());
        let mut total = 0.0;
        let chunks: Vec<&[usize]> = order.chunks(minibatch).collect();
        for chunk in &chunks {
            let batch = PlanBatch::for_shapes(shapes, &plans, chunk, device);
            let loss = cross_entropy(&classifier, &batch, &targets(labels, chunk, &batch))?;
            total += loss.double_value(&[]);
            adam.zero_grad();
            loss.backward();
            adam.step();
        }
        let mean = total / chunks.len() as f64;
        if !mean.is_finite() {
            return Err(training_error(category, format!("the loss became {mean} in epoch {}", epoch + 1)));
        }
        tracing::info!(category, epoch, loss = mean, "distillation epoch");
        epoch_losses.push(mean);
    }
    // Labelling runs in eval mode: its batch-norm statistics must be those of the final
    // weights (the co-segmentation's finding, `recalibrate_batch_norm`).
    if options.epochs > 0 {
        recalibrate_batch_norm(&vs, &classifier, shapes, &plans, minibatch.max(2), device)?;
    }
    let file = ModelFile {
        layout_version: RunLayout::VERSION,
        category: category.to_string(),
        k,
        label_names: options.label_names.clone().unwrap_or_else(|| (0..k).map(|l| format!("label {l}")).collect()),
        prior_preset: presets.prior.name.clone(),
        prior_preset_text: presets.prior_text.clone(),
        classifier_preset: presets.coseg.name.clone(),
        classifier_preset_text: presets.coseg_text.clone(),
        key: options.key.clone(),
        training: ModelTraining {
            shapes: shapes.len(),
            epochs: options.epochs,
            learning_rate: options.learning_rate,
            seed: options.seed,
            epoch_losses,
            agreement: 0.0,
            seconds: 0.0,
        },
    };
    let mut model = CategoryModel::from_parts(file, vs, classifier, presets.clone());
    let labelled = model.label_with_plans(shapes, &plans)?;
    let (agree, total) = labelled.iter().zip(labels).fold((0usize, 0usize), |(a, t), (got, want)| {
        (a + got.labels.iter().zip(want).filter(|(g, w)| g == w).count(), t + want.len())
    });
    model.file.training.agreement = agree as f64 / total.max(1) as f64;
    model.file.training.seconds = started.elapsed().as_secs_f64();
    Ok(model)
}

/// The targets of a minibatch's shapes, `[B, N]`.
fn targets(labels: &[Vec<i32>], chunk: &[usize], batch: &PlanBatch) -> Tensor {
    let flat: Vec<i64> = chunk.iter().flat_map(|&s| labels[s].iter().map(|&l| i64::from(l))).collect();
    Tensor::from_slice(&flat).view([batch.batch, batch.points])
}

fn cross_entropy(classifier: &PartClassifier, batch: &PlanBatch, target: &Tensor) -> Result<Tensor, ModelError> {
    let logits = classifier.forward_t(batch, true)?;
    Ok(logits.log_softmax(1, Kind::Float).nll_loss_nd::<Tensor>(target, None, Reduction::Mean, -100))
}
