//! Point labels carried back to the elements a shape was sampled from (mesh faces, or the
//! points of the original cloud): the COSEG and PSB benchmarks score faces, and users want
//! their own meshes labelled. An element takes the majority label of the points sampled on
//! it; an element no point landed on (most faces of a dense mesh) takes the label of the
//! sampled point nearest its centroid.
use coseg_geometry::{Normalization, Shape, knn};
use coseg_store::ShapeRecord;

use crate::EvalError;

/// Each element's centroid in the shape's own units: faces by their triangles' area-weighted
/// centroids, cloud points as they are.
pub fn element_centroids(geometry: &Shape) -> Vec<[f32; 3]> {
    match geometry {
        Shape::Cloud(cloud) => cloud.points.clone(),
        Shape::Mesh(mesh) => {
            let mut sum = vec![[0.0f64; 3]; mesh.face_count()];
            let mut weight = vec![0.0f64; mesh.face_count()];
            let areas = mesh.triangle_areas();
            for ((t, &face), &area) in mesh.triangles().iter().zip(mesh.triangle_face()).zip(&areas) {
                let v = t.map(|i| mesh.vertices()[i as usize]);
                // Degenerate triangles still place their face: a tiny weight, not none.
                let w = area.max(1e-12);
                for k in 0..3 {
                    sum[face as usize][k] += w * f64::from(v[0][k] + v[1][k] + v[2][k]) / 3.0;
                }
                weight[face as usize] += w;
            }
            sum.iter().zip(&weight).map(|(s, &w)| s.map(|c| (c / w.max(1e-300)) as f32)).collect()
        }
    }
}

/// Each element's weight for area-weighted scores: face areas, 1 per cloud point.
pub fn element_weights(geometry: &Shape) -> Vec<f64> {
    match geometry {
        Shape::Cloud(cloud) => vec![1.0; cloud.points.len()],
        Shape::Mesh(mesh) => mesh.face_areas(),
    }
}

/// The label of every element of `geometry`, from the labels of `shape`'s sampled points.
pub fn element_labels(shape: &ShapeRecord, geometry: &Shape, point_labels: &[i32]) -> Result<Vec<i32>, EvalError> {
    let elements = geometry.element_count();
    if elements != shape.element_count as usize {
        return Err(EvalError::ElementCount {
            shape: shape.shape_id.clone(),
            uri: shape.source_uri.clone(),
            stored: shape.element_count as usize,
            found: elements,
        });
    }
    if point_labels.len() != shape.points.len() || shape.source_index.len() != shape.points.len() {
        return Err(EvalError::Length { a: point_labels.len(), b: shape.points.len() });
    }
    // Votes of the points sampled on each element (elements with a point are few).
    let mut votes: Vec<Vec<(i32, u32)>> = vec![Vec::new(); elements];
    for (&element, &label) in shape.source_index.iter().zip(point_labels) {
        let slot = votes.get_mut(element as usize).ok_or_else(|| EvalError::ElementCount {
            shape: shape.shape_id.clone(),
            uri: shape.source_uri.clone(),
            stored: element as usize + 1,
            found: elements,
        })?;
        match slot.iter_mut().find(|(l, _)| *l == label) {
            Some((_, n)) => *n += 1,
            None => slot.push((label, 1)),
        }
    }
    let unvoted: Vec<usize> = (0..elements).filter(|&e| votes[e].is_empty()).collect();
    let normalization = Normalization { center: shape.center, scale: shape.scale };
    let centroids = element_centroids(geometry);
    let queries: Vec<[f32; 3]> = unvoted.iter().map(|&e| normalization.apply(centroids[e])).collect();
    let (nearest, _) = knn(&shape.points, &queries, 1);
    let mut labels: Vec<i32> = votes
        .iter()
        .map(|v| {
            // The most votes; a tie goes to the smaller label, so the result is deterministic.
            v.iter().max_by_key(|(l, n)| (*n, std::cmp::Reverse(*l))).map_or(0, |(l, _)| *l)
        })
        .collect();
    for (&e, &p) in unvoted.iter().zip(&nearest) {
        labels[e] = point_labels[p as usize];
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_geometry::TriangleMesh;

    /// Two unit quads side by side (faces 0 and 1) and a far triangle (face 2).
    fn mesh() -> Shape {
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
            [2.0, 0.0, 0.0],
            [2.0, 1.0, 0.0],
            [5.0, 0.0, 0.0],
            [6.0, 0.0, 0.0],
            [5.0, 1.0, 0.0],
        ];
        let faces = vec![vec![0, 1, 2, 3], vec![1, 4, 5, 2], vec![6, 7, 8]];
        Shape::Mesh(TriangleMesh::from_polygons(v, &faces).unwrap())
    }

    #[test]
    fn majority_on_sampled_faces_nearest_elsewhere() {
        let geometry = mesh();
        let mut shape = ShapeRecord::example("Chair", "1");
        // Identity normalisation; three points on face 0 (labels 4, 4, 7), one near face 2.
        shape.center = [0.0; 3];
        shape.scale = 1.0;
        shape.element_count = 3;
        shape.points = vec![[0.2, 0.5, 0.0], [0.5, 0.5, 0.0], [0.8, 0.5, 0.0], [5.3, 0.3, 0.0]];
        shape.source_index = vec![0, 0, 0, 2];
        shape.normals = None;
        let labels = element_labels(&shape, &geometry, &[4, 4, 7, 9]).unwrap();
        // Face 1 has no point: its centroid (1.5, 0.5) is nearest the point at (0.8, 0.5).
        assert_eq!(labels, vec![4, 7, 9]);
        assert_eq!(element_weights(&geometry), vec![1.0, 1.0, 0.5]);
        // A mesh that changed since ingest is refused by name.
        shape.element_count = 4;
        let err = element_labels(&shape, &geometry, &[4, 4, 7, 9]).unwrap_err().to_string();
        assert!(err.contains("'1'") && err.contains("4 were ingested") && err.contains("has 3 elements"), "{err}");
    }
}
