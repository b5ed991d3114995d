//! PLY meshes and point clouds (ASCII and binary), through `ply-rs-bw`.
use std::path::Path;

use coseg_geometry::{PointCloud, Shape, TriangleMesh};
use ply_rs_bw::parser::Parser;
use ply_rs_bw::ply::{DefaultElement, Property};

use crate::IngestError;

fn scalar(element: &DefaultElement, key: &str) -> Option<f32> {
    element.get(key).and_then(Property::to_f32_lossy)
}

/// Reads a PLY file: a mesh when it has faces, a point cloud otherwise.
pub fn read_ply(file: &Path) -> Result<Shape, IngestError> {
    let bytes = std::fs::read(file).map_err(|e| IngestError::io(file, e))?;
    let ply = Parser::<DefaultElement>::new()
        .read_ply(&mut bytes.as_slice())
        .map_err(|e| IngestError::parse(file, None, format!("invalid PLY: {e}")))?;
    let vertices =
        ply.payload.get("vertex").ok_or_else(|| IngestError::parse(file, None, "PLY has no 'vertex' element"))?;
    let mut points = Vec::with_capacity(vertices.len());
    let mut normals = Vec::with_capacity(vertices.len());
    for (i, v) in vertices.iter().enumerate() {
        let mut p = [0.0f32; 3];
        for (k, key) in ["x", "y", "z"].iter().enumerate() {
            p[k] = scalar(v, key)
                .ok_or_else(|| IngestError::parse(file, None, format!("vertex {i} has no numeric '{key}'")))?;
        }
        points.push(p);
        if let (Some(x), Some(y), Some(z)) = (scalar(v, "nx"), scalar(v, "ny"), scalar(v, "nz")) {
            normals.push([x, y, z]);
        }
    }
    let faces = ply.payload.get("face").map(Vec::as_slice).unwrap_or(&[]);
    if faces.is_empty() {
        let normals = (normals.len() == points.len()).then_some(normals);
        return PointCloud::new(points, normals).map(Shape::Cloud).map_err(|e| IngestError::geometry(file, e));
    }
    let mut polygons = Vec::with_capacity(faces.len());
    for (i, f) in faces.iter().enumerate() {
        let list = f
            .get("vertex_indices")
            .or_else(|| f.get("vertex_index"))
            .and_then(Property::to_u32_list)
            .ok_or_else(|| IngestError::parse(file, None, format!("face {i} has no 'vertex_indices' list")))?;
        polygons.push(list);
    }
    TriangleMesh::from_polygons(points, &polygons).map(Shape::Mesh).map_err(|e| IngestError::geometry(file, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ascii_mesh_and_cloud() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("m.ply");
        std::fs::write(
            &f,
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
             element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n",
        )
        .unwrap();
        assert!(matches!(read_ply(&f).unwrap(), Shape::Mesh(m) if m.face_count() == 1));
        std::fs::write(
            &f,
            "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n",
        )
        .unwrap();
        assert!(matches!(read_ply(&f).unwrap(), Shape::Cloud(c) if c.points.len() == 2));
        std::fs::write(&f, "ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nend_header\n0\n").unwrap();
        assert!(read_ply(&f).unwrap_err().to_string().contains("m.ply"));
    }

    #[test]
    fn binary_little_endian_cloud() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("b.ply");
        let mut bytes = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
        for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        std::fs::write(&f, bytes).unwrap();
        match read_ply(&f).unwrap() {
            Shape::Cloud(c) => assert_eq!(c.points, vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]),
            other => panic!("expected a cloud, got {other:?}"),
        }
    }
}
