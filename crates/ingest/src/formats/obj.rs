//! Wavefront OBJ meshes and point clouds, through `tobj`. All objects/groups of a file form
//! one mesh; the original polygons are kept as faces (coseg triangulates them itself). A file
//! with vertices but no faces is a point cloud.
use std::path::Path;

use coseg_geometry::{PointCloud, Shape, TriangleMesh};

use crate::IngestError;
use crate::text::{content_lines, point3, read_text};

pub fn read_obj(file: &Path) -> Result<Shape, IngestError> {
    let text = read_text(file)?;
    let options = tobj::LoadOptions { triangulate: false, single_index: true, ..Default::default() };
    let (models, _materials) = tobj::load_obj_buf(&mut text.as_bytes(), &options, |_| {
        // Materials are irrelevant to geometry; never open other files.
        Ok(Default::default())
    })
    .map_err(|e| IngestError::parse(file, None, format!("invalid OBJ: {e}")))?;
    if models.iter().all(|m| m.mesh.indices.is_empty()) {
        // tobj keeps only vertices that faces use, so a cloud's `v` lines are read here.
        let mut points = Vec::new();
        for (line, content) in content_lines(&text) {
            if let Some(rest) = content.strip_prefix("v ") {
                points.push(point3(file, line, rest.split_whitespace())?);
            }
        }
        return PointCloud::new(points, None).map(Shape::Cloud).map_err(|e| IngestError::geometry(file, e));
    }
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
    Ok(Shape::Mesh(TriangleMesh::merge(&parts).0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_quads_and_rejects_bad_indices() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("q.obj");
        std::fs::write(&f, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n").unwrap();
        let Shape::Mesh(mesh) = read_obj(&f).unwrap() else { panic!("a quad is a mesh") };
        assert_eq!((mesh.face_count(), mesh.triangles().len()), (1, 2));
        std::fs::write(&f, "v 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
        assert!(matches!(read_obj(&f).unwrap(), Shape::Cloud(c) if c.points.len() == 3));
        std::fs::write(&f, "v 0 0 0\nf 1 2 7\n").unwrap();
        assert!(read_obj(&f).unwrap_err().to_string().contains("q.obj"));
    }
}
