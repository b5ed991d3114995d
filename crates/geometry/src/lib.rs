//! Geometry of the shapes coseg works on: triangle meshes that remember their original
//! polygon faces, seeded area-weighted surface sampling, farthest-point sampling and a
//! reversible unit-sphere normalisation.
//!
//! Every point coseg produces keeps the index of the element it came from (a mesh face or
//! an input point), so labels travel from faces to points at ingest and back later.
//!
//! ```
//! use coseg_geometry::{sample_shape, Shape, TriangleMesh};
//!
//! // A unit square made of one quad: two triangles, one original face.
//! let square = TriangleMesh::from_polygons(
//!     vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
//!     &[vec![0, 1, 2, 3]],
//! )?;
//! assert_eq!(square.triangles().len(), 2);
//! let sampled = sample_shape(&Shape::Mesh(square), 64, 7)?;
//! assert_eq!(sampled.points.len(), 64);
//! assert!(sampled.source_index.iter().all(|&face| face == 0));
//! // Normalised points lie in the unit ball; the normalisation can be undone.
//! assert!(sampled.points.iter().all(|p| p.iter().map(|c| c * c).sum::<f32>() <= 1.0 + 1e-5));
//! # Ok::<(), coseg_geometry::GeometryError>(())
//! ```

mod adjacency;
mod descriptor;
mod error;
mod fps;
mod groups;
mod mesh;
mod neighbors;
mod normalize;
mod oversegment;
mod rng;
mod sample;

pub use adjacency::{FaceAdjacency, FaceNeighbor, MeshEdges};
pub use descriptor::global_descriptor;
pub use error::GeometryError;
pub use fps::farthest_point_sampling;
pub use groups::DisjointSets;
pub use mesh::{PointCloud, Shape, SourceElement, TriangleMesh};
pub use neighbors::{SpatialGrid, ball_query, interpolation_weights, knn};
pub use normalize::Normalization;
pub use oversegment::{
    majority_per_region, oversegment, oversegment_to_cost, settle_disputed, whole_valley_free_pieces,
};
pub use rng::{SeededRng, derive_seed};
pub use sample::{SampledShape, SurfacePoints, oversampling_count, sample_shape, sample_surface};

/// A point or vector in 3D, single precision as the networks consume it.
pub type Point3 = [f32; 3];
