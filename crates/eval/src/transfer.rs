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
    /// The COSEG chairs' own truth carried back: 0.0485 (the default before `harmonic`).
    Surface,
    /// Each label's share harmonic over the surface, the random walker's (Grady 2006): on a
    /// face without a point, every label's share is the mean of its neighbours' weighted by
    /// the shared edge's length over the path across it (the step between centroids plus
    /// `surface`'s toll for folding: the surface's discrete Laplacian with creases as
    /// resistances, so the result does not depend on how finely the mesh is cut), on a face
    /// with points their labels' shares; a face takes its largest share. A boundary between
    /// labelled faces then runs where the labels' pulls balance, not halfway along the
    /// nearest paths. The COSEG chairs' own truth carried back: 0.0420 against `surface`'s
    /// 0.0485; every run of the shipped COSEG chairs and Labeled PSB jobs, and the MeshCNN
    /// chairs', scored better than with `surface` (bench/README.md, session 33).
    #[default]
    Harmonic,
}

/// A valley's toll, in point spacings per right angle of fold; a ridge pays a quarter (box
/// edges and rims are folds inside a part more often than boundaries between parts).
const VALLEY_TOLL: f64 = 1.0;
const RIDGE_SHARE: f64 = 0.25;

/// A mesh's faces as a graph along its surface: their adjacency and their centroids in the
/// shape's normalised units, what both [`FaceTransfer::Surface`] and
/// [`FaceTransfer::Harmonic`] walk.
fn surface_graph(mesh: &TriangleMesh, normalization: &Normalization) -> (FaceAdjacency, Vec<[f64; 3]>) {
    let adjacency = FaceAdjacency::of(mesh);
    let centroids = adjacency.centroids.iter().map(|&c| normalization.apply(c).map(f64::from)).collect();
    (adjacency, centroids)
}

/// The step from face `f`'s centroid to its neighbour `n`'s.
fn centroid_step(centroids: &[[f64; 3]], f: usize, n: &coseg_geometry::FaceNeighbor) -> f64 {
    let [a, b] = [centroids[f], centroids[n.face as usize]];
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// What crossing into neighbour `n` costs beyond the step between centroids, in the units of
/// `spacing` (the point spacing): a valley of angle θ θ/90° spacings, a ridge a quarter.
fn fold_toll(n: &coseg_geometry::FaceNeighbor, spacing: f64) -> f64 {
    let share = if n.concave { 1.0 } else { RIDGE_SHARE };
    VALLEY_TOLL * share * spacing * f64::from(n.dihedral) / std::f64::consts::FRAC_PI_2
}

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
    if let Shape::Mesh(mesh) = geometry {
        match transfer {
            FaceTransfer::Surface => {
                spread_over_surface(mesh, &normalization, point_spacing(&shape.points), &mut labels);
            }
            FaceTransfer::Harmonic => {
                spread_harmonically(mesh, &normalization, point_spacing(&shape.points), &votes, &mut labels);
            }
            FaceTransfer::Nearest => {}
        }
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
    let (adjacency, centroids) = surface_graph(mesh, normalization);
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
            let through = d + centroid_step(&centroids, f, n) + fold_toll(n, spacing);
            if through < distance[g] {
                distance[g] = through;
                labels[g] = labels[f];
                queue.push(Reverse((through.to_bits(), g as u32)));
            }
        }
    }
}

/// Relative residual at which the conjugate gradients stop: far below what changes a
/// face's largest share.
const HARMONIC_TOLERANCE: f64 = 1e-8;

/// Labels the faces without one by [`FaceTransfer::Harmonic`]: per label, the Laplace
/// equation over the faces without a point that a labelled face reaches, solved by
/// Jacobi-preconditioned conjugate gradients (the system is symmetric and positive definite
/// once every component it holds touches a labelled face). Faces of a component with no
/// labelled face stay unlabelled.
fn spread_harmonically(
    mesh: &TriangleMesh,
    normalization: &Normalization,
    spacing: f64,
    votes: &[Vec<(i32, u32)>],
    labels: &mut [Option<i32>],
) {
    let (adjacency, centroids) = surface_graph(mesh, normalization);
    let faces = labels.len();
    // The unlabelled faces a labelled face reaches, numbered in the order found.
    let mut unknown = vec![u32::MAX; faces];
    let mut order: Vec<usize> = Vec::new();
    let mut frontier: Vec<usize> = (0..faces).filter(|&f| labels[f].is_some()).collect();
    while let Some(f) = frontier.pop() {
        for n in &adjacency.neighbors[f] {
            let g = n.face as usize;
            if labels[g].is_none() && unknown[g] == u32::MAX {
                unknown[g] = order.len() as u32;
                order.push(g);
                frontier.push(g);
            }
        }
    }
    if order.is_empty() {
        return;
    }
    // The shared edge's length over the path across it, the surface transfer's: the step
    // between centroids plus the fold's toll (without the toll, 0.0405 against 0.0420 on
    // the COSEG chairs' own truth, but 0.0088 against 0.0060 on the MeshCNN chairs').
    let weight = |f: usize, n: &coseg_geometry::FaceNeighbor| {
        let length = f64::from(n.edge_length) / normalization.scale;
        // Two faces whose centroids (nearly) coincide across a flat edge are a degenerate
        // pair: capped, so that one of them does not make the system unsolvable.
        length / (centroid_step(&centroids, f, n) + fold_toll(n, spacing)).max(1e-3 * length).max(f64::MIN_POSITIVE)
    };
    let mut present: Vec<i32> = votes.iter().flatten().map(|&(l, _)| l).collect();
    present.sort_unstable();
    present.dedup();
    // The system's rows: the diagonal, the unknown neighbours' weights, and per label the
    // labelled neighbours' pull.
    let mut diagonal = vec![0.0; order.len()];
    let mut off: Vec<Vec<(u32, f64)>> = vec![Vec::new(); order.len()];
    let mut pull = vec![vec![0.0; order.len()]; present.len()];
    for (row, &f) in order.iter().enumerate() {
        for n in adjacency.neighbors[f].iter().filter(|n| n.face as usize != f) {
            let w = weight(f, n);
            diagonal[row] += w;
            let g = n.face as usize;
            if labels[g].is_none() {
                off[row].push((unknown[g], w));
            } else {
                let total: u32 = votes[g].iter().map(|&(_, c)| c).sum();
                for &(l, c) in &votes[g] {
                    if let Ok(i) = present.binary_search(&l) {
                        pull[i][row] += w * f64::from(c) / f64::from(total.max(1));
                    }
                }
            }
        }
    }
    let apply = |x: &[f64], out: &mut [f64]| {
        for (row, o) in out.iter_mut().enumerate() {
            *o = diagonal[row] * x[row] - off[row].iter().map(|&(c, w)| w * x[c as usize]).sum::<f64>();
        }
    };
    let shares: Vec<Vec<f64>> = pull.iter().map(|b| conjugate_gradients(&apply, &diagonal, b)).collect();
    for (row, &f) in order.iter().enumerate() {
        // The largest share; a tie goes to the smaller label. A face joined to the labelled
        // ones by zero-length edges alone gets no share and is left to the nearest point.
        let best = (0..present.len()).fold(0, |best, i| if shares[i][row] > shares[best][row] { i } else { best });
        if shares[best][row] > 0.0 {
            labels[f] = Some(present[best]);
        }
    }
}

/// Most steps the conjugate gradients take: on the COSEG chairs (up to 29,408 faces without
/// a point) they reach [`HARMONIC_TOLERANCE`] in 74–209 steps, so this only bounds the time a
/// pathological mesh can take, with the shares reached by then.
const HARMONIC_MAX_STEPS: usize = 10_000;

/// `x` with `A x = b` for a symmetric positive definite `A` (`apply`), preconditioned by its
/// diagonal; from `x = 0`, until the residual is [`HARMONIC_TOLERANCE`] of `b`'s or after
/// ten steps per unknown, at most [`HARMONIC_MAX_STEPS`].
fn conjugate_gradients(apply: &dyn Fn(&[f64], &mut [f64]), diagonal: &[f64], b: &[f64]) -> Vec<f64> {
    let n = b.len();
    let dot = |u: &[f64], v: &[f64]| u.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();
    let mut x = vec![0.0; n];
    let mut r = b.to_vec();
    let goal = HARMONIC_TOLERANCE * dot(b, b).sqrt();
    let mut z: Vec<f64> = r.iter().zip(diagonal).map(|(r, d)| r / d.max(f64::MIN_POSITIVE)).collect();
    let mut p = z.clone();
    let mut rz = dot(&r, &z);
    let mut ap = vec![0.0; n];
    for _ in 0..n.saturating_mul(10).clamp(10, HARMONIC_MAX_STEPS) {
        if dot(&r, &r).sqrt() <= goal {
            break;
        }
        apply(&p, &mut ap);
        let pap = dot(&p, &ap);
        if pap <= 0.0 {
            break;
        }
        let alpha = rz / pap;
        for i in 0..n {
            x[i] += alpha * p[i];
            r[i] -= alpha * ap[i];
        }
        for i in 0..n {
            z[i] = r[i] / diagonal[i].max(f64::MIN_POSITIVE);
        }
        let next = dot(&r, &z);
        let beta = next / rz.max(f64::MIN_POSITIVE);
        rz = next;
        for i in 0..n {
            p[i] = z[i] + beta * p[i];
        }
    }
    x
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
    fn harmonic_transfer_stops_at_the_fold_too() {
        let (geometry, shape, truth) = folded_strip();
        let labels: Vec<i32> = shape.source_index.iter().map(|&f| truth[f as usize]).collect();
        // Along the strip the fold's toll doubles the resistance of one step in seven: the
        // floor's last quad gets 3/7 of the wall's pull, the wall's lowest 5/7.
        assert_eq!(element_labels(&shape, &geometry, &labels, FaceTransfer::Harmonic).unwrap(), truth);
    }

    /// A flat grid of 5 × 9 unit quads, a point on each quad of the first column (label 0)
    /// and one on the middle quad of the last (label 1).
    fn grid() -> (Shape, ShapeRecord) {
        let (rows, columns) = (5u32, 9u32);
        let v: Vec<[f32; 3]> = (0..=rows).flat_map(|r| (0..=columns).map(move |c| [c as f32, r as f32, 0.0])).collect();
        let at = |r: u32, c: u32| r * (columns + 1) + c;
        let faces: Vec<Vec<u32>> = (0..rows)
            .flat_map(|r| (0..columns).map(move |c| vec![at(r, c), at(r, c + 1), at(r + 1, c + 1), at(r + 1, c)]))
            .collect();
        let geometry = Shape::Mesh(TriangleMesh::from_polygons(v, &faces).unwrap());
        let mut shape = ShapeRecord::example("grid", "g");
        shape.center = [0.0; 3];
        shape.scale = 1.0;
        shape.element_count = rows * columns;
        let first = (0..rows).map(|r| ([0.5, r as f32 + 0.5, 0.0], r * columns));
        let last = std::iter::once(([columns as f32 - 0.5, 2.5, 0.0], 2 * columns + columns - 1));
        (shape.points, shape.source_index) = first.chain(last).unzip();
        shape.normals = None;
        (geometry, shape)
    }

    #[test]
    fn harmonic_transfer_splits_where_the_labels_pulls_balance() {
        let (geometry, shape) = grid();
        let labels = [0, 0, 0, 0, 0, 1];
        let got = element_labels(&shape, &geometry, &labels, FaceTransfer::Harmonic).unwrap();
        // Label 1's share (the Laplace equation solved by hand, numpy): 0.423–0.426 in the
        // fifth column, 0.528–0.534 in the sixth, so five columns go to label 0 and four to
        // label 1, the same in every row: the split is as symmetric as the grid.
        let want: Vec<i32> = (0..45).map(|f| i32::from(f % 9 >= 5)).collect();
        assert_eq!(got, want);
        // Along the nearest paths, the sixth column's corner quads are as near label 0's
        // column as label 1's quad: the answer there depends on which is reached first.
        let surface = element_labels(&shape, &geometry, &labels, FaceTransfer::Surface).unwrap();
        assert_ne!(surface, want);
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
