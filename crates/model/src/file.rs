//! `model.json`, beside the model's weights: what the model labels (category, K, label
//! names), the presets it was built from (their whole text, so a model folder is all that
//! `coseg label` needs), and how it was trained.
use coseg_store::{Location, RunLayout};
use serde::{Deserialize, Serialize};

use crate::ModelError;

/// The model's record in its folder, written after its weights: its presence says the model
/// is complete.
pub const MODEL_FILE: &str = "model.json";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelFile {
    pub layout_version: u32,
    /// The category's name as its data spells it.
    pub category: String,
    /// The size of the category's label space (the model's outputs).
    pub k: usize,
    /// One name per label (`label 0`, … when the data has none).
    pub label_names: Vec<String>,
    /// The prior preset's name; the model's backbone and grouping are that preset's.
    pub prior_preset: String,
    pub prior_preset_text: String,
    /// The co-segmentation preset whose classifier the model is.
    pub classifier_preset: String,
    pub classifier_preset_text: String,
    /// What the model was made from (the job's key of its inputs), to reuse it only for them.
    pub key: String,
    pub training: ModelTraining,
}

/// How a model was trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelTraining {
    /// Shapes whose (stitched) labels it learnt.
    pub shapes: usize,
    pub epochs: usize,
    pub learning_rate: f64,
    pub seed: u64,
    /// Mean cross-entropy of each epoch.
    pub epoch_losses: Vec<f64>,
    /// Share of the training points whose label the model gives as its targets, after
    /// training, in labelling mode.
    pub agreement: f64,
    pub seconds: f64,
}

impl ModelFile {
    /// The record under `at`; `None` when there is no (finished) model there.
    pub fn read(at: &Location) -> Result<Option<Self>, ModelError> {
        Ok(RunLayout::read_json(at, MODEL_FILE)?)
    }

    pub(crate) fn write(&self, at: &Location) -> Result<(), ModelError> {
        let bytes = serde_json::to_vec_pretty(self).map_err(|e| ModelError::Internal(e.to_string()))?;
        at.put(MODEL_FILE, bytes.into())?;
        Ok(())
    }
}
