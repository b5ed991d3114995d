/// What can be wrong with a shape's geometry. Readers add the file name around it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    #[error("face {face} uses vertex {index}, but the mesh has {vertices} vertices")]
    IndexOutOfRange { face: usize, index: u64, vertices: usize },
    #[error("face {face} has {corners} corners; a face needs at least 3")]
    TooFewCorners { face: usize, corners: usize },
    #[error("vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite { vertex: usize, value: f32 },
    #[error("the shape has no faces and no points")]
    Empty,
    #[error("the mesh has zero surface area, so its surface cannot be sampled")]
    ZeroArea,
    #[error("the shape has {have} points, fewer than the {need} requested")]
    TooFewPoints { have: usize, need: usize },
    #[error("cannot sample 0 points")]
    ZeroPointsRequested,
}
