//! Where coseg's data lives: URLs (plain paths, `file://`, `s3://`, `memory://`) resolved to
//! object stores, the Parquet tables of shapes and segmentations, and atomic, resumable
//! writes.
//!
//! ```
//! use coseg_store::{Dataset, DatasetWriter, Location, SegmentationKind, SegmentationRecord, ShapeRecord};
//!
//! let out = Location::parse("memory://doc-example/run")?;
//! let mut writer = DatasetWriter::create(&out)?;
//! writer.add_shape(ShapeRecord::example("chair", "1"))?;
//! writer.add_segmentation(SegmentationRecord {
//!     category: "chair".into(),
//!     shape_id: "1".into(),
//!     segmentation_id: "gt".into(),
//!     kind: SegmentationKind::GroundTruth,
//!     point_labels: vec![0, 1],
//!     element_labels: None,
//!     label_names: None,
//!     provenance: None,
//! })?;
//! writer.commit(Default::default())?;
//!
//! let dataset = Dataset::open(&out)?;
//! assert_eq!(dataset.categories(), vec!["chair".to_string()]);
//! assert_eq!(dataset.read_shapes("CHAIR")?.len(), 1); // categories match case-insensitively
//! # Ok::<(), coseg_store::StoreError>(())
//! ```

mod category;
mod dataset;
mod error;
pub mod faults;
mod layout;
mod location;
mod tables;

pub use category::CategoryKey;
pub use dataset::{Dataset, DatasetWriter, Labelling, MANIFEST, Manifest, ManifestCategory, SkippedInput};
pub use error::StoreError;
pub use faults::Faults;
pub use layout::RunLayout;
pub use location::Location;
pub use tables::{
    SegmentationKind, SegmentationRecord, ShapeRecord, VotedShape, segmentations_to_batch, shapes_to_batch,
};
