//! A category model: one K-way classifier per category, distilled from the stitched
//! co-segmentation of its batches (the stitched labels as targets, the category's label space
//! as its output), that labels any other shape of the category by one forward pass, with a
//! confidence per shape. Co-segmenting costs seconds of optimisation per shape; the model
//! labels a shape in milliseconds and needs no batch for a shape added later.
//!
//! ```no_run
//! use std::collections::HashMap;
//!
//! use coseg_model::{CategoryModel, DistilOptions, ModelPresets, distil};
//! use coseg_store::{Dataset, Location, SegmentationKind};
//!
//! let presets = ModelPresets::read("configs/prior-fast.toml".as_ref(), "configs/coseg-fast.toml".as_ref(), Some(4))?;
//! // A job's stitched labels of its chairs: the targets.
//! let data = Dataset::open(&Location::parse("out/demo/final/chair")?)?;
//! let shapes = data.read_shapes("chair")?;
//! let mut stitched: HashMap<String, Vec<i32>> = data
//!     .read_segmentations("chair")?
//!     .into_iter()
//!     .filter(|s| s.kind == SegmentationKind::Predicted)
//!     .map(|s| (s.shape_id, s.point_labels))
//!     .collect();
//! let labels: Vec<Vec<i32>> = shapes.iter().map(|s| stitched.remove(&s.shape_id).unwrap_or_default()).collect();
//! let model = distil(&presets, "chair", &shapes, &labels, &DistilOptions::default())?;
//! model.save(&Location::parse("out/chair-model")?)?;
//!
//! let model = CategoryModel::load(&Location::parse("out/chair-model")?)?;
//! for shape in model.label(&shapes)? {
//!     println!("{}: confidence {:.2}", shape.shape_id, shape.confidence);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
mod distil;
mod file;
mod label;

pub use distil::{DistilOptions, ModelPresets, distil};
pub use file::{MODEL_FILE, ModelFile, ModelTraining};
pub use label::{
    CategoryModel, LEAST_CONFIDENT_LISTED, MODEL_SEGMENTATION, ShapeLabels, describe_confidences, least_confident,
};

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The model was made for something else than what it is asked to label or join.
    #[error("{model}: {message}")]
    Mismatch { model: String, message: String },
    #[error("{model}: not a category model: {message}")]
    NotAModel { model: String, message: String },
    #[error("{file}: cannot read: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot distil a model for '{category}': {message}")]
    Training { category: String, message: String },
    /// A bug in coseg rather than in its input.
    #[error("internal error (a bug in coseg): {0}")]
    Internal(String),
    #[error(transparent)]
    Cosegment(#[from] coseg_cosegment::CosegError),
    #[error(transparent)]
    Prior(#[from] coseg_prior::PriorError),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    #[error("libtorch: {0}")]
    Torch(#[from] coseg_nn::tch::TchError),
}
