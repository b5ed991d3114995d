//! AdaCoSeg's online stage: given a set of unsegmented shapes of one category and the
//! category's trained part prior, optimise a fresh K-way classifier until its parts are
//! consistent across the set (the group consistency loss), and label every point.
//!
//! ```no_run
//! use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
//! use coseg_prior::TrainedPrior;
//! use coseg_store::{Dataset, Location};
//!
//! let prior = TrainedPrior::load(&Location::parse("out/prior-chair")?, coseg_nn::tch::Device::Cpu)?;
//! let data = Dataset::open(&Location::parse("out/dataset")?)?;
//! let config = CosegConfig::from_file("configs/coseg-fast.toml".as_ref())?;
//! let options = CosegOptions { category: "chair".into(), ..CosegOptions::default() };
//! let result = cosegment(&prior, &data, &config, &options, &mut |_| {})?;
//! println!("{} labels over {} shapes", result.label_stats.len(), result.shape_ids.len());
//! write_result(&result, &Location::parse("out/coseg-chair")?, &serde_json::json!({"stage": "cosegment"}))?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod config;
mod descent;
mod kmeans;
mod mirror;
mod model;
mod run;

pub use config::{
    Ablation, ClassifierConfig, CosegConfig, Descriptor, LabelPairs, LabelSource, LossConfig, Pooling, Rank, Recompose,
    RestartChoice, Schedule, Sharpen, USED_LABEL_SHARE,
};
pub use descent::{Descent, RegionMove, descend_over_regions};
pub use kmeans::{Baseline, baseline, kmeans};
pub use mirror::{MIRRORED_SHARE, MirroredMerge, merge_mirrored_labels, symmetry_plane};
pub use model::{LossTerms, PartClassifier};
pub use run::{
    BatchResultFile, CLASSIFIER_FILE, CosegEvent, CosegOptions, CosegResult, LabelMerge, LabelStat, LabellingScore,
    MergedLabels, PointRegions, RestartScore, cosegment, epoch_order, labeling_loss, merge_labels,
    recalibrate_batch_norm, write_result,
};

/// What the co-segmentation computes beyond its presets' text: a new value whenever a change
/// of the code gives the same presets, data and seeds other labels. A job keys its batches by
/// it, so a job rerun by a newer coseg co-segments them again instead of stitching labels of
/// two versions together.
///
/// History: `portable-rank` (the loss's singular values computed the same way on every host,
/// `coseg_nn::top_singular_values`; before it, libtorch's SVD, unnamed).
pub const LABELS_REVISION: &str = "portable-rank";

#[derive(Debug, thiserror::Error)]
pub enum CosegError {
    #[error("{file}: {message}")]
    Config { file: String, message: String },
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("K must be at least 2, got {k}")]
    BadK { k: usize },
    #[error("co-segmentation needs at least 2 shapes; category '{category}' gives {shapes}")]
    TooFewShapes { category: String, shapes: usize },
    #[error("{data}: category '{category}' has no shapes {shapes:?}")]
    UnknownShapes { data: String, category: String, shapes: Vec<String> },
    #[error("shape '{shape}': {message}")]
    BadLabels { shape: String, message: String },
    #[error(
        "shape '{shape}': {uri}: cannot make its labels whole over the mesh's regions: {message} (set `regions = 0` in the co-segmentation preset to label the points alone)"
    )]
    Regions { shape: String, uri: String, message: String },
    #[error("{file}: cannot start from it: {message}")]
    Init { file: String, message: String },
    #[error("cannot write the result: {message}")]
    Output { message: String },
    #[error(transparent)]
    Prior(#[from] coseg_prior::PriorError),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    #[error("libtorch: {0}")]
    Torch(#[from] coseg_nn::tch::TchError),
    /// A state the code should never reach: a bug in coseg, not in the input.
    #[error("internal error (a bug in coseg, please report it): {0}")]
    Internal(String),
}
