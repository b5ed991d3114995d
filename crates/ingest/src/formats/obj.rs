//! Wavefront OBJ meshes, through `tobj`. All objects/groups of a file form one mesh; the
//! original polygons are kept as faces (coseg triangulates them itself).
use std::path::Path;

use coseg_geometry::TriangleMesh;

use crate::IngestError;
use crate::text::read_text;

pub fn read_obj(file: &Path) -> Result<TriangleMesh, IngestError> {
    let text = read_text(file)?;
    let options = tobj::LoadOptions { triangulate: false, single_index: true, ..Default::default() };
    let (models, _materials) = tobj::load_obj_buf(&mut text.as_bytes(), &options, |_| {
        // Materials are irrelevant to geometry; never open other files.
        Ok(Default::default())
    })
    .map_err(|e| IngestError::parse(file, None, format!("invalid OBJ: {e}")))?;
    let mut parts = Vec::with_capacity(models.len());
    for model in models {
        let m = model.mesh;
        if m.positions.len() % 3 != 0 {
            return Err(IngestError::parse(file, None, "vertex positions are not triples"));
        }
        let vertices: Vec<[f32; 3]> = m.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let arities: Vec<usize> = if m.face_arities.is_empty() {
            vec![3; m.indices.len() / 3]
        } else {
            m.face_arities.iter().map(|&a| a as usize).collect()
        };
        let mut faces = Vec::with_capacity(arities.len());
        let mut at = 0usize;
        for arity in arities {
            let end = at + arity;
            let corners =
                m.indices.get(at..end).ok_or_else(|| IngestError::parse(file, None, "face indices end early"))?;
            faces.push(corners.to_vec());
            at = end;
        }
        parts.push(TriangleMesh::from_polygons(vertices, &faces).map_err(|e| IngestError::geometry(file, e))?);
    }
    if parts.is_empty() {
        return Err(IngestError::parse(file, None, "no geometry in OBJ file"));
    }
    Ok(TriangleMesh::merge(&parts).0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_quads_and_rejects_bad_indices() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("q.obj");
        std::fs::write(&f, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let mesh = read_obj(&f).unwrap();
        assert_eq!((mesh.face_count(), mesh.triangles().len()), (1, 2));
        std::fs::write(&f, "v 0 0 0\nf 1 2 7\n").unwrap();
        assert!(read_obj(&f).unwrap_err().to_string().contains("q.obj"));
    }
}
