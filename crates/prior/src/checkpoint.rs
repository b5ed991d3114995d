//! A trained (or partly trained) prior as one object, `prior.safetensors`: the network's
//! weights and Adam's moments as tensors, and in the safetensors header the preset it was
//! built from and what training did (data, shapes, epochs, losses). One object means one
//! atomic put: a reader sees the previous epoch's checkpoint or the new one, never a mix.
use std::collections::HashMap;

use coseg_nn::WeightMismatch;
use coseg_nn::tch::{Device, Kind, Tensor, nn};
use coseg_store::Location;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};

use crate::{PartPrior, PriorConfig, PriorError};

/// The object a prior location holds.
pub const CHECKPOINT_FILE: &str = "prior.safetensors";
const FORMAT: &str = "coseg-prior/1";
const WEIGHTS: &str = "weights/";

/// What training did, stored beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainingMetadata {
    pub category: String,
    /// The dataset location it was trained from.
    pub data: String,
    /// Shapes whose segmentations it trained on.
    pub shapes: Vec<String>,
    /// Shapes of the category kept out of training, for `coseg prior eval`.
    pub held_out: Vec<String>,
    /// Training parts (shape, segmentation, label) per epoch.
    pub samples: usize,
    pub epochs_target: usize,
    pub epochs_completed: usize,
    /// Mean training loss of each completed epoch.
    pub epoch_losses: Vec<f64>,
    /// Seconds each completed epoch took.
    pub epoch_seconds: Vec<f64>,
    /// Adam steps taken (bias correction resumes from here).
    pub adam_steps: i64,
    pub coseg_version: String,
}

/// The contents of a `prior.safetensors`.
#[derive(Debug)]
pub struct Checkpoint {
    /// The preset's TOML text, as given.
    pub preset_text: String,
    pub config: PriorConfig,
    pub metadata: TrainingMetadata,
    /// `weights/<variable>` and optimiser state (`adam/m/<variable>`, `adam/v/<variable>`).
    pub tensors: HashMap<String, Tensor>,
}

fn corrupt(file: &str, message: impl Into<String>) -> PriorError {
    PriorError::Checkpoint { file: file.to_string(), message: message.into() }
}

impl Checkpoint {
    pub fn to_bytes(&self) -> Result<Vec<u8>, PriorError> {
        let mut buffers: Vec<(String, Vec<usize>, Vec<u8>)> = Vec::with_capacity(self.tensors.len());
        for (name, tensor) in &self.tensors {
            let t = tensor.to_kind(Kind::Float).contiguous();
            let count = t.numel();
            let mut data = vec![0u8; count * 4];
            t.f_copy_data_u8(&mut data, count)?;
            buffers.push((name.clone(), t.size().iter().map(|&d| d as usize).collect(), data));
        }
        let views = buffers
            .iter()
            .map(|(name, shape, data)| {
                TensorView::new(Dtype::F32, shape.clone(), data).map(|v| (name.as_str(), v)).map_err(|e| {
                    PriorError::Checkpoint { file: CHECKPOINT_FILE.into(), message: format!("{name}: {e:?}") }
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let metadata = serde_json::to_string(&self.metadata)
            .map_err(|e| corrupt(CHECKPOINT_FILE, format!("cannot encode metadata: {e}")))?;
        let header = HashMap::from([
            ("format".to_string(), FORMAT.to_string()),
            ("preset".to_string(), self.preset_text.clone()),
            ("training".to_string(), metadata),
        ]);
        safetensors::tensor::serialize(views, &Some(header))
            .map_err(|e| corrupt(CHECKPOINT_FILE, format!("cannot serialise: {e:?}")))
    }

    /// The checkpoint's header: its preset's text and its training record.
    fn header(bytes: &[u8], file: &str) -> Result<(String, TrainingMetadata), PriorError> {
        let not_ours = || corrupt(file, "not a coseg prior checkpoint (no coseg-prior header)");
        let (_, header) =
            SafeTensors::read_metadata(bytes).map_err(|e| corrupt(file, format!("not a safetensors file: {e:?}")))?;
        let header = header.metadata().as_ref().ok_or_else(not_ours)?;
        match header.get("format").map(String::as_str) {
            Some(FORMAT) => {}
            Some(other) => return Err(corrupt(file, format!("format '{other}', this coseg reads '{FORMAT}'"))),
            None => return Err(not_ours()),
        }
        let preset_text = header.get("preset").ok_or_else(not_ours)?.clone();
        let metadata: TrainingMetadata = serde_json::from_str(header.get("training").ok_or_else(not_ours)?)
            .map_err(|e| corrupt(file, format!("training metadata: {e}")))?;
        Ok((preset_text, metadata))
    }

    /// The training record of the checkpoint under `location`, without its weights; `None`
    /// when there is none.
    pub fn read_metadata(location: &Location) -> Result<Option<TrainingMetadata>, PriorError> {
        let file = location.child(CHECKPOINT_FILE).url().to_string();
        location.get(CHECKPOINT_FILE)?.map(|bytes| Self::header(&bytes, &file).map(|(_, m)| m)).transpose()
    }

    /// Parses a checkpoint; `file` names it in errors.
    pub fn from_bytes(bytes: &[u8], file: &str) -> Result<Self, PriorError> {
        let (preset_text, metadata) = Self::header(bytes, file)?;
        let config = PriorConfig::from_toml_str(&preset_text, &format!("{file} (stored preset)"))?;
        let tensors = SafeTensors::deserialize(bytes)
            .map_err(|e| corrupt(file, format!("truncated or damaged tensors: {e:?}")))?
            .tensors()
            .into_iter()
            .map(|(name, view)| Tensor::try_from(view).map(|t| (name, t)))
            .collect::<Result<HashMap<_, _>, _>>()?;
        Ok(Self { preset_text, config, metadata, tensors })
    }

    /// Reads `prior.safetensors` under `location`; `None` when there is none.
    pub fn read(location: &Location) -> Result<Option<Self>, PriorError> {
        let file = location.child(CHECKPOINT_FILE).url().to_string();
        location.get(CHECKPOINT_FILE)?.map(|bytes| Self::from_bytes(&bytes, &file)).transpose()
    }

    /// Writes `prior.safetensors` under `location` in one put.
    pub fn write(&self, location: &Location) -> Result<(), PriorError> {
        location.put(CHECKPOINT_FILE, self.to_bytes()?.into())?;
        Ok(())
    }

    /// Copies the stored weights into a network built from the stored preset. Every variable
    /// must be present with its shape, and no stored weight may be left over: weights of
    /// another preset are refused, not half-loaded.
    pub fn load_weights(&self, vs: &nn::VarStore, file: &str) -> Result<(), PriorError> {
        let weights: HashMap<String, Tensor> = self
            .tensors
            .iter()
            .filter_map(|(name, t)| name.strip_prefix(WEIGHTS).map(|n| (n.to_string(), t.shallow_clone())))
            .collect();
        let preset = &self.config.name;
        coseg_nn::load_exact(vs, &weights).map_err(|mismatch| match mismatch {
            WeightMismatch::Missing { name } => {
                corrupt(file, format!("no weights for '{name}': made by another preset or damaged"))
            }
            WeightMismatch::Shape { name, stored, needed } => {
                corrupt(file, format!("'{name}' has shape {stored:?}, preset '{preset}' needs {needed:?}"))
            }
            WeightMismatch::Extra { name } => {
                corrupt(file, format!("weights '{name}' belong to no layer of preset '{preset}'"))
            }
            WeightMismatch::Torch(e) | WeightMismatch::NotAnArchive(e) => PriorError::Torch(e),
        })
    }

    /// The network's current weights as checkpoint tensors.
    pub fn weights_of(vs: &nn::VarStore) -> HashMap<String, Tensor> {
        vs.variables().into_iter().map(|(name, t)| (format!("{WEIGHTS}{name}"), t.detach().copy())).collect()
    }
}

/// A trained prior ready to run, frozen.
#[derive(Debug)]
pub struct TrainedPrior {
    pub config: PriorConfig,
    pub metadata: TrainingMetadata,
    pub vs: nn::VarStore,
    pub network: PartPrior,
}

impl TrainedPrior {
    /// Loads the prior stored under `location` (a folder holding `prior.safetensors`).
    pub fn load(location: &Location, device: Device) -> Result<Self, PriorError> {
        let file = location.child(CHECKPOINT_FILE).url().to_string();
        let checkpoint = Checkpoint::read(location)?.ok_or_else(|| PriorError::NoCheckpoint { file: file.clone() })?;
        if checkpoint.metadata.epochs_completed == 0 {
            return Err(corrupt(&file, "no training epoch was completed"));
        }
        let vs = nn::VarStore::new(device);
        let network = PartPrior::new(&vs.root(), &checkpoint.config);
        checkpoint.load_weights(&vs, &file)?;
        Ok(Self::frozen(checkpoint.config, checkpoint.metadata, vs, network))
    }

    /// A prior whose weights are final: its variables frozen and its batch norms folded into
    /// its convolutions (`PartPrior::fold_batch_norm`).
    pub fn frozen(
        config: PriorConfig,
        metadata: TrainingMetadata,
        mut vs: nn::VarStore,
        mut network: PartPrior,
    ) -> Self {
        vs.freeze();
        network.fold_batch_norm();
        Self { config, metadata, vs, network }
    }
}
