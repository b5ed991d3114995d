//! Point labels carried back to the elements a shape was sampled from (mesh faces, or the
//! points of the original cloud): the COSEG and PSB benchmarks score faces, and users want
//! their own meshes labelled. A face takes the majority label of the points sampled on it.
//! Most faces of a dense mesh have no point: how they are labelled is a [`FaceTransfer`].
use std::cmp::Reverse;
use std::collections::BinaryHeap;

use coseg_geometry::{FaceAdjacency, MeshEdges, Normalization, Shape, TriangleMesh, knn};
use coseg_store::ShapeRecord;
use serde::{Deserialize, Serialize};

use crate::EvalError;

/// How the faces no sampled point landed on get their label.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum FaceTransfer {
    /// The label of the sampled point nearest the face's centroid. Along a part boundary
    /// that point is often across it: carrying the COSEG chairs' own ground truth back this
    /// way gets 1 − RI 0.067 on faces.
    Nearest,
    /// The label of the labelled face nearest along the surface, where crossing an edge
    /// costs its length between face centroids plus a toll for folding: a valley
    /// (where parts meet) of angle θ costs θ/90° point spacings, a ridge a quarter of that.
    /// Labels spread over each part's own surface and stop at the creases between parts.
    #[default]
    Surface,
}

/// A valley's toll, in point spacings per right angle of fold; a ridge pays a quarter (box
/// edges and rims are folds inside a part more often than boundaries between parts).
const VALLEY_TOLL: f64 = 1.0;
const RIDGE_SHARE: f64 = 0.25;

/// Each element's centroid in the shape's own units: faces by their triangles' area-weighted
/// centroids, cloud points as they are.
pub fn element_centroids(geometry: &Shape) -> Vec<[f32; 3]> {
    match geometry {
        Shape::Cloud(cloud) => cloud.points.clone(),
        Shape::Mesh(mesh) => mesh.face_centroids(),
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
pub fn element_labels(
    shape: &ShapeRecord,
    geometry: &Shape,
    point_labels: &[i32],
    transfer: FaceTransfer,
) -> Result<Vec<i32>, EvalError> {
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
    let mut labels: Vec<Option<i32>> = votes
        .iter()
        .map(|v| {
            // The most votes; a tie goes to the smaller label, so the result is deterministic.
            v.iter().max_by_key(|(l, n)| (*n, Reverse(*l))).map(|(l, _)| *l)
        })
        .collect();
    let normalization = Normalization { center: shape.center, scale: shape.scale };
    if let (FaceTransfer::Surface, Shape::Mesh(mesh)) = (transfer, geometry) {
        spread_over_surface(mesh, &normalization, point_spacing(&shape.points), &mut labels);
    }
    let unlabelled: Vec<usize> = (0..elements).filter(|&e| labels[e].is_none()).collect();
    if !unlabelled.is_empty() {
        let centroids = element_centroids(geometry);
        let queries: Vec<[f32; 3]> = unlabelled.iter().map(|&e| normalization.apply(centroids[e])).collect();
        let (nearest, _) = knn(&shape.points, &queries, 1);
        for (&e, &p) in unlabelled.iter().zip(&nearest) {
            labels[e] = Some(point_labels[p as usize]);
        }
    }
    Ok(labels.into_iter().map(|l| l.unwrap_or(0)).collect())
}

/// The median distance from a sampled point to its nearest other point: the length scale
/// of what the points can tell apart.
fn point_spacing(points: &[[f32; 3]]) -> f64 {
    if points.len() < 2 {
        return 0.0;
    }
    let (_, d2) = knn(points, points, 2);
    let mut nearest: Vec<f64> = d2.chunks_exact(2).map(|d| f64::from(d[1]).sqrt()).collect();
    nearest.sort_by(f64::total_cmp);
    nearest[nearest.len() / 2]
}

/// Labels the faces without one from the labelled faces nearest along the surface
/// (Dijkstra from every labelled face at once, over the face adjacency; see
/// [`FaceTransfer::Surface`]). Faces of a component with no labelled face stay unlabelled.
fn spread_over_surface(mesh: &TriangleMesh, normalization: &Normalization, spacing: f64, labels: &mut [Option<i32>]) {
    let adjacency = FaceAdjacency::of(mesh);
    let centroids: Vec<[f64; 3]> = adjacency.centroids.iter().map(|&c| normalization.apply(c).map(f64::from)).collect();
    let mut distance = vec![f64::INFINITY; labels.len()];
    // (distance, face) with distances as ordered bits: every distance is finite and ≥ 0.
    let mut queue: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    for (f, label) in labels.iter().enumerate() {
        if label.is_some() {
            distance[f] = 0.0;
            queue.push(Reverse((0f64.to_bits(), f as u32)));
        }
    }
    while let Some(Reverse((bits, f))) = queue.pop() {
        let (d, f) = (f64::from_bits(bits), f as usize);
        if d > distance[f] {
            continue;
        }
        for n in &adjacency.neighbors[f] {
            let g = n.face as usize;
            let [a, b] = [centroids[f], centroids[g]];
            let step = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            let share = if n.concave { 1.0 } else { RIDGE_SHARE };
            let toll = VALLEY_TOLL * share * spacing * f64::from(n.dihedral) / std::f64::consts::FRAC_PI_2;
            let through = d + step + toll;
            if through < distance[g] {
                distance[g] = through;
                labels[g] = labels[f];
                queue.push(Reverse((through.to_bits(), g as u32)));
            }
        }
    }
}

/// Each edge's label (MeshCNN's edges, in its order) from its faces' labels: the faces'
/// label where they agree; on a boundary, the label of the larger of its faces (the side
/// that more of the surface around the edge belongs to), the first face on a tie.
pub fn edge_labels(mesh: &TriangleMesh, edges: &MeshEdges, face_labels: &[i32]) -> Vec<i32> {
    let areas = mesh.face_areas();
    edges
        .faces
        .iter()
        .map(|faces| {
            let mut best: Option<(f64, i32)> = None;
            for &f in faces {
                let (area, label) = (areas[f as usize], face_labels[f as usize]);
                if best.is_none_or(|(a, _)| area > a) {
                    best = Some((area, label));
                }
            }
            best.map_or(0, |(_, l)| l)
        })
        .collect()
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
        let labels = element_labels(&shape, &geometry, &[4, 4, 7, 9], FaceTransfer::Nearest).unwrap();
        // Face 1 has no point: its centroid (1.5, 0.5) is nearest the point at (0.8, 0.5).
        assert_eq!(labels, vec![4, 7, 9]);
        assert_eq!(element_weights(&geometry), vec![1.0, 1.0, 0.5]);
        // A mesh that changed since ingest is refused by name.
        shape.element_count = 4;
        let err = element_labels(&shape, &geometry, &[4, 4, 7, 9], FaceTransfer::Nearest).unwrap_err().to_string();
        assert!(err.contains("'1'") && err.contains("4 were ingested") && err.contains("has 3 elements"), "{err}");
    }

    /// An L-shaped strip: a floor (x from 0 to 1, part 0) and a wall standing on its right
    /// edge (z from 0 to 1, part 1), ten quads each, a point at the centre of every quad but
    /// the three floor quads and two wall quads next to the fold. The last floor quad is
    /// nearer a wall point (0.255) than a floor point (0.3).
    fn folded_strip() -> (Shape, ShapeRecord, Vec<i32>) {
        let mut v: Vec<[f32; 3]> = Vec::new();
        let mut faces = Vec::new();
        for i in 0..=10 {
            let x = i as f32 / 10.0;
            v.push([x, 0.0, 0.0]);
            v.push([x, 0.1, 0.0]);
        }
        for i in 1..=10 {
            let z = i as f32 / 10.0;
            v.push([1.0, 0.0, z]);
            v.push([1.0, 0.1, z]);
        }
        // Floor quad i: vertices 2i, 2i+2, 2i+3, 2i+1 (normal +z, towards the wall).
        for i in 0..10u32 {
            faces.push(vec![2 * i, 2 * i + 2, 2 * i + 3, 2 * i + 1]);
        }
        // Wall quad j from height j/10 to (j+1)/10 (normal −x, towards the floor).
        let row = |j: u32| if j == 0 { [20, 21] } else { [20 + 2 * j, 21 + 2 * j] };
        for j in 0..10u32 {
            let ([a, b], [c, d]) = (row(j), row(j + 1));
            faces.push(vec![a, c, d, b]);
        }
        let geometry = Shape::Mesh(TriangleMesh::from_polygons(v, &faces).unwrap());
        let mut shape = ShapeRecord::example("strip", "L");
        shape.center = [0.0; 3];
        shape.scale = 1.0;
        shape.element_count = 20;
        let floor = (0..7u32).map(|i| ([0.05 + 0.1 * i as f32, 0.05, 0.0], i));
        let wall = (2..10u32).map(|j| ([1.0, 0.05, 0.05 + 0.1 * j as f32], 10 + j));
        (shape.points, shape.source_index) = floor.chain(wall).unzip();
        shape.normals = None;
        let truth = (0..20).map(|f| i32::from(f >= 10)).collect();
        (geometry, shape, truth)
    }

    #[test]
    fn surface_transfer_stops_at_the_fold_where_nearest_crosses_it() {
        let (geometry, shape, truth) = folded_strip();
        let labels: Vec<i32> = shape.source_index.iter().map(|&f| truth[f as usize]).collect();
        let surface = element_labels(&shape, &geometry, &labels, FaceTransfer::Surface).unwrap();
        assert_eq!(surface, truth);
        let mut nearest = element_labels(&shape, &geometry, &labels, FaceTransfer::Nearest).unwrap();
        // The last floor quad is nearer the wall's lowest point in space.
        assert_eq!(nearest[9], 1);
        nearest[9] = 0;
        assert_eq!(nearest, truth);
    }

    #[test]
    fn edges_take_their_faces_label_and_the_larger_face_on_a_boundary() {
        // Two triangles on the edge (1, 2); the second is twice as large.
        let mesh = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 2.0, 0.0]],
            &[vec![0, 1, 2], vec![2, 1, 3]],
        )
        .unwrap();
        let edges = MeshEdges::of(&mesh);
        assert_eq!(edge_labels(&mesh, &edges, &[3, 3]), vec![3; 5]);
        // Edges (0,1), (1,2), (0,2), (1,3), (2,3): the shared one goes to the larger face.
        assert_eq!(edge_labels(&mesh, &edges, &[3, 8]), vec![3, 8, 3, 8, 8]);
    }
}
