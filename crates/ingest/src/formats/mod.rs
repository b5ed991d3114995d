//! File formats: each module reads (and where coseg writes it, writes) one format.
pub mod complementme;
pub mod eseg;
pub mod labels_txt;
pub mod obj;
pub mod off;
pub mod ply;
pub mod points;
pub mod seg;

use std::io::Write;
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

/// Writes through a temporary sibling and a rename, so a reader never sees half a file.
pub fn write_atomically(file: &Path, bytes: &[u8]) -> Result<(), IngestError> {
    let dir = file.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| IngestError::io(dir, e))?;
    let tmp =
        dir.join(format!(".{}.tmp-{}", file.file_name().and_then(|n| n.to_str()).unwrap_or("out"), std::process::id()));
    let mut f = std::fs::File::create(&tmp).map_err(|e| IngestError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| IngestError::io(&tmp, e))?;
    f.sync_all().map_err(|e| IngestError::io(&tmp, e))?;
    std::fs::rename(&tmp, file).map_err(|e| IngestError::io(file, e))
}
