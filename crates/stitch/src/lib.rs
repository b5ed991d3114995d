//! Co-segmentation at scale: a category is partitioned into overlapping batches
//! (`OverlapPlan`), each batch is co-segmented on its own, and since consistency is
//! transitive, label agreement on the shapes two batches share maps every batch's labels into
//! one category-wide label space (`stitch`).
//!
//! ```
//! use coseg_stitch::{BatchLabels, OverlapPlan, stitch};
//!
//! let ids: Vec<String> = (0..5).map(|i| format!("s{i}")).collect();
//! let plan = OverlapPlan::chain(&ids, 3, 1)?; // {s0 s1 s2} {s2 s3 s4}
//! assert_eq!(plan.batches.len(), 2);
//! // Batch 1 names the same parts with swapped labels: stitching undoes the swap.
//! let a = BatchLabels { shapes: vec![vec![0, 0, 1]; 3] };
//! let b = BatchLabels { shapes: vec![vec![1, 1, 0]; 3] };
//! let stitched = stitch(&plan, &[a, b], 2)?;
//! assert_eq!(stitched.labels[4], vec![0, 0, 1]);
//! # Ok::<(), coseg_stitch::StitchError>(())
//! ```

pub mod ensemble;
mod plan;
mod propagation;
mod stitching;

pub use plan::{OverlapPlan, Strategy, similarity_order};
pub use propagation::MapPropagation;
pub use stitching::{BatchLabels, Overlap, PointVotes, Stitched, best_assignment, stitch, stitch_with_fixed};

#[derive(Debug, thiserror::Error)]
pub enum StitchError {
    #[error("batch size must be at least 2 and larger than the overlap (size {size}, overlap {overlap})")]
    BadSizes { size: usize, overlap: usize },
    #[error("{0} shapes: a batch plan needs at least 2")]
    TooFewShapes(usize),
    #[error("shapes {0:?} are in no batch")]
    Uncovered(Vec<String>),
    #[error("the batch overlap graph is not connected: batches {0:?} share no shape with batch 0's component")]
    Disconnected(Vec<usize>),
    #[error("labels for {got} batches, the plan has {expected}")]
    BatchCount { got: usize, expected: usize },
    #[error("batch {batch} has label {label}, outside 0..{k}")]
    Label { batch: usize, label: i32, k: usize },
    #[error("batch {batch} has labels for {got} shapes, the plan gives it {expected}")]
    LabelCount { batch: usize, got: usize, expected: usize },
    #[error("shape '{0}' is already in the plan")]
    DuplicateShape(String),
    #[error("batch {batch}: a fixed map must be a permutation of 0..{k}, got {map:?}")]
    FixedMap { batch: usize, map: Vec<usize>, k: usize },
    #[error("shape '{shape}' has {a} points in batch {batch_a} and {b} in batch {batch_b}")]
    PointCount { shape: String, batch_a: usize, a: usize, batch_b: usize, b: usize },
    /// Labellings voted as one that do not label one set alike.
    #[error("labelling {labelling}: {message}")]
    Labelling { labelling: usize, message: String },
    /// A state the code should never reach: a bug in coseg, not in the input. Reported
    /// instead of being papered over (an identity map would have given wrong labels quietly).
    #[error("internal error (a bug in coseg, please report it): {0}")]
    Internal(String),
}
