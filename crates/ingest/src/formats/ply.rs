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

/// A distinct colour per label (a fixed palette, then golden-ratio hues), for viewing.
pub fn label_colour(label: i32) -> [u8; 3] {
    const PALETTE: [[u8; 3]; 8] = [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [188, 189, 34],
    ];
    if (0..PALETTE.len() as i32).contains(&label) {
        return PALETTE[label as usize];
    }
    let h = (label.unsigned_abs() as f64 * 0.618_033_988_75).fract() * 6.0;
    let x = (1.0 - ((h % 2.0) - 1.0).abs()) * 200.0;
    let (r, g, b) = match h as u32 {
        0 => (200.0, x, 0.0),
        1 => (x, 200.0, 0.0),
        2 => (0.0, 200.0, x),
        3 => (0.0, x, 200.0),
        4 => (x, 0.0, 200.0),
        _ => (200.0, 0.0, x),
    };
    [r as u8 + 30, g as u8 + 30, b as u8 + 30]
}

/// An ASCII PLY point cloud coloured by label, with the label as a vertex property.
pub fn coloured_points_ply(points: &[[f32; 3]], labels: &[i32]) -> String {
    use std::fmt::Write;
    let mut out = format!(
        "ply\nformat ascii 1.0\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nproperty int label\nend_header\n",
        points.len()
    );
    for (p, &l) in points.iter().zip(labels) {
        let [r, g, b] = label_colour(l);
        let _ = writeln!(out, "{} {} {} {r} {g} {b} {l}", p[0], p[1], p[2]);
    }
    out
}

#[cfg(test)]
mod coloured_tests {
    use super::*;

    #[test]
    fn coloured_point_clouds_read_back_as_point_clouds() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("c.ply");
        let points = [[0.0, 0.0, 0.0], [1.0, 0.5, -1.0], [0.25, 1.0, 2.0]];
        std::fs::write(&file, coloured_points_ply(&points, &[0, 1, 9])).unwrap();
        let Shape::Cloud(cloud) = read_ply(&file).unwrap() else { panic!("a point cloud") };
        assert_eq!(cloud.points, points.to_vec());
        assert_ne!(label_colour(0), label_colour(1));
        assert_ne!(label_colour(9), label_colour(10));
    }
}
