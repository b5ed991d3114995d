//! The part prior of AdaCoSeg: a PointNet++ network that takes a shape and a noisy
//! indicator of one part and returns the clean part. This crate holds its presets
//! (`configs/prior-*.toml`), the per-shape grouping plan (computed once, because a shape's
//! points never change, and reused by every training and co-segmentation step; an augmented
//! training epoch computes its turned and stretched shapes' plans once), the network, its
//! training with resumable checkpoints (on one thread, or with its two encoders side by side
//! on two, to the same bits), and its evaluation.
//!
//! ```
//! use coseg_prior::{GroupingPlan, PriorConfig};
//!
//! let config: PriorConfig = PriorConfig::from_toml_str(include_str!("../../../configs/prior-fast.toml"), "prior-fast.toml")?;
//! let points: Vec<[f32; 3]> = (0..2048).map(|i| {
//!     let t = i as f32 * 0.01;
//!     [t.sin(), t.cos(), (i % 7) as f32 * 0.1]
//! }).collect();
//! let plan = GroupingPlan::compute(&points, &config)?;
//! assert_eq!(plan.msg.centroids.len(), config.msg.centroids);
//! assert_eq!(plan.msg.neighbors[0].len(), config.msg.centroids * config.msg.scales[0].samples);
//! # Ok::<(), coseg_prior::PriorError>(())
//! ```

pub mod augment;
mod checkpoint;
mod config;
mod eval;
mod grouping;
mod network;
pub mod noise;
mod samples;
mod side_by_side;
mod train;

pub use checkpoint::{CHECKPOINT_FILE, Checkpoint, TrainedPrior, TrainingMetadata};
pub use config::{
    Augmentation, HeadConfig, MsgConfig, Noise, PartRules, PriorConfig, SaLevel, Scale, ShapeEncoder, TrainingConfig,
};
pub use eval::{EVAL_NOISE, EvalOptions, EvalReport, evaluate, same_category};
pub use grouping::{GroupingPlan, LevelGrouping, Propagation, grouping_plans};
pub use network::{PartPrior, PlanBatch, PriorOutput, ShapeEncoderNet};
pub use samples::{PartSample, TrainingSet};
pub use train::{TrainEvent, TrainOptions, TrainSummary, held_out_shapes, train};

#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    #[error(
        "category '{category}' has no human or component segmentations to train a prior on; `coseg ingest --geometric-parts 4,6,8` adds label-free cuts of its meshes"
    )]
    NoSegmentations { category: String },
    #[error("the shape has {have} points; preset '{preset}' needs exactly {need}")]
    PointCount { preset: String, have: usize, need: usize },
    #[error("{data}: shape '{shape}': {source}")]
    Shape {
        data: String,
        shape: String,
        #[source]
        source: Box<PriorError>,
    },
    #[error("{file}: {message}")]
    Checkpoint { file: String, message: String },
    #[error("{file}: no prior checkpoint there (train one with `coseg prior train`)")]
    NoCheckpoint { file: String },
    #[error(
        "{file}: the loss became NaN or infinite at epoch {epoch}, step {step}; \
         the checkpoint of the last good epoch ({kept} completed) was kept"
    )]
    Diverged { file: String, epoch: usize, step: usize, kept: usize },
    #[error("the prior was trained on category '{prior}', the shapes are '{data}'")]
    CategoryMismatch { prior: String, data: String },
    #[error("{data}: category '{category}' has no segmented shapes the prior did not train on")]
    NothingToEvaluate { data: String, category: String },
    #[error("libtorch: {0}")]
    Torch(#[from] coseg_nn::tch::TchError),
    /// A state the code should never reach: a bug in coseg, not in the input.
    #[error("internal error (a bug in coseg, please report it): {0}")]
    Internal(String),
}
