//! Evaluating segmentations without label correspondence: the Rand Index as the AdaCoSeg
//! paper reports it, `1 − RI` (lower is better), per shape and averaged per category.
//!
//! ```
//! use coseg_eval::rand_index;
//!
//! // The same partition under other label names agrees on every pair of points.
//! assert_eq!(rand_index(&[0, 0, 1, 1], &[7, 7, 3, 3])?, 1.0);
//! // Splitting one part in two disagrees on the pairs it separates: 2 of the 6 pairs.
//! let ri = rand_index(&[0, 0, 0, 0], &[0, 0, 1, 1])?;
//! assert!((ri - 2.0 / 6.0).abs() < 1e-12);
//! # Ok::<(), coseg_eval::EvalError>(())
//! ```

mod collapse;
mod contingency;
mod datasets;
mod humans;
mod mapping;
mod published;
mod transfer;

pub use collapse::{COLLAPSE_SHARE, PartCounts, SINGLE_PART_SHARE, part_counts};
pub use contingency::{Contingency, rand_index};
pub use datasets::{
    CategoryScore, Elements, EvalOptions, EvalReport, MajorityScore, ShapeScore, evaluate, matched_part_names,
};
pub use humans::{HumanAgreement, HumanCategory, MeshAgreement, human_agreement};
pub use mapping::{LabelMapping, MappedScore, PartIou, PooledCounts, label_map_accuracy};
pub use published::{PublishedRow, PublishedTable, published_key, published_tables};
pub use transfer::{FaceTransfer, edge_labels, element_centroids, element_labels, element_weights};

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error("label lists differ in length: {a} and {b} points")]
    Length { a: usize, b: usize },
    #[error("shape '{shape}' ({category}): the prediction has {predicted} points, the ground truth {truth}")]
    PointCount { category: String, shape: String, predicted: usize, truth: usize },
    #[error("shape '{shape}' ({category}): two human segmentations label {a} and {b} elements")]
    HumanLength { category: String, shape: String, a: usize, b: usize },
    #[error("{data}: no segmentation of kind '{kind}' for the shapes of category '{category}'")]
    NoSegmentations { data: String, category: String, kind: String },
    #[error("{data}: predicted shapes {shapes:?} of category '{category}' are not in the ground truth")]
    UnknownShapes { data: String, category: String, shapes: Vec<String> },
    #[error("{data}: shape '{shape}' has {count} segmentations of kind '{kind}'; choose one with --segmentation")]
    Ambiguous { data: String, shape: String, count: usize, kind: String },
    #[error("shape '{shape}' ({uri}): the source has {found} elements, but {stored} were ingested; was it changed?")]
    ElementCount { shape: String, uri: String, stored: usize, found: usize },
    #[error("shape '{shape}': cannot read its source {uri}: {message}")]
    Geometry { shape: String, uri: String, message: String },
    #[error("shape '{shape}' ({category}): the prediction holds no shape record to carry labels back to faces")]
    NoShape { category: String, shape: String },
    #[error("shape '{shape}' ({category}): the truth has no per-face labels; score on points instead")]
    NoElementLabels { category: String, shape: String },
    #[error("no category of {pred} is in {truth}")]
    NoCommonCategory { pred: String, truth: String },
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
    /// A bug in coseg (e.g. a label matching of the wrong size), not in the input.
    #[error(transparent)]
    Internal(coseg_stitch::StitchError),
}
