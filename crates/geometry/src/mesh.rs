use crate::{GeometryError, Point3};

/// A triangle mesh that remembers which original polygon each triangle came from, so that
/// per-face labels of the source file stay addressable after triangulation.
#[derive(Debug, Clone, PartialEq)]
pub struct TriangleMesh {
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    triangle_face: Vec<u32>,
    face_count: usize,
}

impl TriangleMesh {
    /// Builds a mesh from polygons, fan-triangulating each one. Checks every index and
    /// coordinate, so that a mesh that exists is a mesh that can be sampled safely.
    pub fn from_polygons(vertices: Vec<Point3>, faces: &[Vec<u32>]) -> Result<Self, GeometryError> {
        for (vertex, p) in vertices.iter().enumerate() {
            if let Some(&value) = p.iter().find(|c| !c.is_finite()) {
                return Err(GeometryError::NonFinite { vertex, value });
            }
        }
        let mut triangles = Vec::with_capacity(faces.len());
        let mut triangle_face = Vec::with_capacity(faces.len());
        for (face, corners) in faces.iter().enumerate() {
            if corners.len() < 3 {
                return Err(GeometryError::TooFewCorners { face, corners: corners.len() });
            }
            if let Some(&index) = corners.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(GeometryError::IndexOutOfRange { face, index: u64::from(index), vertices: vertices.len() });
            }
            let face_id = u32::try_from(face).unwrap_or(u32::MAX);
            for k in 1..corners.len() - 1 {
                triangles.push([corners[0], corners[k], corners[k + 1]]);
                triangle_face.push(face_id);
            }
        }
        Ok(Self { vertices, triangles, triangle_face, face_count: faces.len() })
    }

    /// Concatenates meshes (e.g. the components of one shape). Returns the merged mesh and,
    /// per original face of the result, which input mesh it came from.
    pub fn merge(parts: &[TriangleMesh]) -> (TriangleMesh, Vec<u32>) {
        let mut merged =
            TriangleMesh { vertices: Vec::new(), triangles: Vec::new(), triangle_face: Vec::new(), face_count: 0 };
        let mut face_part = Vec::new();
        for (part_id, part) in parts.iter().enumerate() {
            let vertex_offset = merged.vertices.len() as u32;
            let face_offset = merged.face_count as u32;
            merged.vertices.extend_from_slice(&part.vertices);
            merged.triangles.extend(part.triangles.iter().map(|t| t.map(|i| i + vertex_offset)));
            merged.triangle_face.extend(part.triangle_face.iter().map(|f| f + face_offset));
            merged.face_count += part.face_count;
            face_part.extend(std::iter::repeat_n(part_id as u32, part.face_count));
        }
        (merged, face_part)
    }

    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// For each triangle, the index of the original polygon face it belongs to.
    pub fn triangle_face(&self) -> &[u32] {
        &self.triangle_face
    }

    /// Number of original (polygon) faces: the length a per-face label file must have.
    pub fn face_count(&self) -> usize {
        self.face_count
    }

    /// Area of each triangle, in the mesh's own units.
    pub fn triangle_areas(&self) -> Vec<f64> {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.vertices[i as usize].map(f64::from));
                let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
                let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
                let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
                0.5 * (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt()
            })
            .collect()
    }

    /// Each original face's centroid: its triangles' centroids weighted by their areas.
    /// Degenerate triangles still place their face: a tiny weight, not none.
    pub fn face_centroids(&self) -> Vec<Point3> {
        let mut sum = vec![[0.0f64; 3]; self.face_count];
        let mut weight = vec![0.0f64; self.face_count];
        for ((t, &face), area) in self.triangles.iter().zip(&self.triangle_face).zip(self.triangle_areas()) {
            let v = t.map(|i| self.vertices[i as usize]);
            let w = area.max(1e-12);
            for k in 0..3 {
                sum[face as usize][k] += w * f64::from(v[0][k] + v[1][k] + v[2][k]) / 3.0;
            }
            weight[face as usize] += w;
        }
        sum.iter().zip(&weight).map(|(s, &w)| s.map(|c| (c / w.max(1e-300)) as f32)).collect()
    }

    /// Area of each original polygon face (sum of its triangles).
    pub fn face_areas(&self) -> Vec<f64> {
        let mut areas = vec![0.0; self.face_count];
        for (area, &face) in self.triangle_areas().iter().zip(&self.triangle_face) {
            areas[face as usize] += area;
        }
        areas
    }
}

/// A point cloud read from a file; optionally with normals.
#[derive(Debug, Clone, PartialEq)]
pub struct PointCloud {
    pub points: Vec<Point3>,
    pub normals: Option<Vec<Point3>>,
}

impl PointCloud {
    pub fn new(points: Vec<Point3>, normals: Option<Vec<Point3>>) -> Result<Self, GeometryError> {
        for (vertex, p) in points.iter().enumerate() {
            if let Some(&value) = p.iter().find(|c| !c.is_finite()) {
                return Err(GeometryError::NonFinite { vertex, value });
            }
        }
        if points.is_empty() {
            return Err(GeometryError::Empty);
        }
        Ok(Self { points, normals })
    }
}

/// What a shape was given as. Labels of a mesh are per face, of a cloud per point.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Mesh(TriangleMesh),
    Cloud(PointCloud),
}

impl Shape {
    /// The element a sampled point's `source_index` refers to.
    pub fn source_element(&self) -> SourceElement {
        match self {
            Shape::Mesh(_) => SourceElement::Face,
            Shape::Cloud(_) => SourceElement::Point,
        }
    }

    /// How many labelled elements the shape has: faces of a mesh, points of a cloud.
    pub fn element_count(&self) -> usize {
        match self {
            Shape::Mesh(m) => m.face_count(),
            Shape::Cloud(c) => c.points.len(),
        }
    }
}

/// Whether labels (and `source_index`) address mesh faces or input points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SourceElement {
    Face,
    Point,
}

impl SourceElement {
    pub fn as_str(self) -> &'static str {
        match self {
            SourceElement::Face => "face",
            SourceElement::Point => "point",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "face" => Some(SourceElement::Face),
            "point" => Some(SourceElement::Point),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fan_triangulation_keeps_original_face_ids() {
        let mesh = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.5, 2.0, 0.0]],
            &[vec![0, 1, 2, 3], vec![3, 2, 4]],
        )
        .unwrap();
        assert_eq!(mesh.triangles().len(), 3);
        assert_eq!(mesh.triangle_face(), &[0, 0, 1]);
        assert_eq!(mesh.face_count(), 2);
        let areas = mesh.face_areas();
        assert!((areas[0] - 1.0).abs() < 1e-9 && (areas[1] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn bad_index_and_nan_are_rejected() {
        let e = TriangleMesh::from_polygons(vec![[0.0; 3]; 3], &[vec![0, 1, 3]]).unwrap_err();
        assert_eq!(e, GeometryError::IndexOutOfRange { face: 0, index: 3, vertices: 3 });
        let e = TriangleMesh::from_polygons(vec![[0.0, f32::NAN, 0.0]], &[]).unwrap_err();
        assert!(matches!(e, GeometryError::NonFinite { vertex: 0, .. }));
        let e = TriangleMesh::from_polygons(vec![[0.0; 3]; 3], &[vec![0, 1]]).unwrap_err();
        assert_eq!(e, GeometryError::TooFewCorners { face: 0, corners: 2 });
    }

    #[test]
    fn merge_offsets_vertices_and_faces() {
        let tri =
            TriangleMesh::from_polygons(vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], &[vec![0, 1, 2]]).unwrap();
        let (merged, face_part) = TriangleMesh::merge(&[tri.clone(), tri]);
        assert_eq!(merged.triangles()[1], [3, 4, 5]);
        assert_eq!(merged.triangle_face(), &[0, 1]);
        assert_eq!(face_part, vec![0, 1]);
    }
}
