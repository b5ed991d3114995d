//! File formats: each module reads (and where coseg writes it, writes) one format.
pub mod complementme;
pub mod labels_txt;
pub mod obj;
pub mod off;
pub mod ply;
pub mod points;
pub mod seg;

use std::path::Path;

use coseg_geometry::Shape;

use crate::IngestError;

/// Reads a mesh or point cloud by its extension (`.off`, `.obj`, `.ply`).
pub fn read_shape(file: &Path) -> Result<Shape, IngestError> {
    match extension(file).as_str() {
        "off" => off::read_off(file).map(Shape::Mesh),
        "obj" => obj::read_obj(file),
        "ply" => ply::read_ply(file),
        other => {
            Err(IngestError::parse(file, None, format!("unknown shape format '.{other}' (use .off, .obj or .ply)")))
        }
    }
}

/// Whether a file name looks like a shape coseg can read.
pub fn is_shape_file(file: &Path) -> bool {
    matches!(extension(file).as_str(), "off" | "obj" | "ply")
}

pub(crate) fn extension(file: &Path) -> String {
    file.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}
