//! The part prior of AdaCoSeg: a PointNet++ network that takes a shape and a noisy
//! indicator of one part and returns the clean part. This crate holds its presets
//! (`configs/prior-*.toml`) and the per-shape grouping plan, which every training step and
//! co-segmentation step reuses, because a shape's points never change. The network and its
//! training arrive on top of these.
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

mod config;
mod grouping;
mod network;
pub mod noise;
mod samples;

pub use config::{HeadConfig, MsgConfig, Noise, PriorConfig, SaLevel, Scale, ShapeEncoder, TrainingConfig};
pub use grouping::{GroupingPlan, LevelGrouping, Propagation};
pub use network::{PartPrior, PlanBatch, PriorOutput, seed_torch};
pub use samples::{PartSample, TrainingSet};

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
    #[error("category '{category}' has no human or component segmentations to train a prior on")]
    NoSegmentations { category: String },
    #[error("the shape has {have} points; preset '{preset}' needs exactly {need}")]
    PointCount { preset: String, have: usize, need: usize },
}
