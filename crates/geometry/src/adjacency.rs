//! Which original faces of a mesh share an edge, and how they meet there: the edges in
//! MeshCNN's order (its labels are per edge) and the face adjacency that label smoothing on
//! meshes walks, with each shared edge's length and dihedral angle.
use std::collections::HashMap;

use crate::{Point3, TriangleMesh};

/// The edges of a mesh's original faces, numbered as MeshCNN numbers them: faces in file
/// order, each face's edges `(v0,v1), (v1,v2), (v2,v0)`, every edge the first time it
/// appears. The diagonals that triangulating a polygon adds are not edges.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshEdges {
    /// Vertex pairs, smaller index first.
    pub vertices: Vec<[u32; 2]>,
    /// The original faces on each edge (2 on a closed manifold, 1 on a border, more where
    /// the mesh is not manifold), in face order.
    pub faces: Vec<Vec<u32>>,
}

impl MeshEdges {
    pub fn of(mesh: &TriangleMesh) -> Self {
        Self::from_triangles(mesh.triangles(), mesh.triangle_face(), |v| v)
    }

    /// Edges whose vertices are identified by `key` (e.g. welded by position).
    fn from_triangles(triangles: &[[u32; 3]], triangle_face: &[u32], key: impl Fn(u32) -> u32) -> Self {
        let mut index: HashMap<[u32; 2], usize> = HashMap::with_capacity(triangles.len() * 2);
        let mut vertices: Vec<[u32; 2]> = Vec::with_capacity(triangles.len() * 3 / 2);
        let mut faces: Vec<Vec<u32>> = Vec::with_capacity(triangles.len() * 3 / 2);
        // Triangles on each edge: a polygon's diagonal is on two triangles of one face.
        let mut triangle_count: Vec<u32> = Vec::with_capacity(triangles.len() * 3 / 2);
        for (t, &face) in triangles.iter().zip(triangle_face) {
            let t = t.map(&key);
            for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
                if a == b {
                    continue;
                }
                let pair = [a.min(b), a.max(b)];
                let e = *index.entry(pair).or_insert_with(|| {
                    vertices.push(pair);
                    faces.push(Vec::new());
                    triangle_count.push(0);
                    vertices.len() - 1
                });
                triangle_count[e] += 1;
                if !faces[e].contains(&face) {
                    faces[e].push(face);
                }
            }
        }
        let (vertices, faces) = vertices
            .into_iter()
            .zip(faces)
            .zip(triangle_count)
            .filter(|((_, on), n)| !(on.len() == 1 && *n >= 2))
            .map(|(edge, _)| edge)
            .unzip();
        Self { vertices, faces }
    }

    pub fn len(&self) -> usize {
        self.vertices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.vertices.is_empty()
    }

    /// The first edge with more than two faces, and how many it has.
    pub fn non_manifold(&self) -> Option<(usize, usize)> {
        self.faces.iter().position(|f| f.len() > 2).map(|e| (e, self.faces[e].len()))
    }
}

/// One neighbour of a face across a shared edge.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceNeighbor {
    pub face: u32,
    /// Length of the shared edge, in the mesh's units.
    pub edge_length: f32,
    /// Angle between the two faces' normals, in radians (0: coplanar).
    pub dihedral: f32,
    /// Whether the faces fold towards each other (a valley, where parts usually meet).
    pub concave: bool,
}

/// Every original face's neighbours across shared edges. Vertices are welded by position
/// first, so meshes stored as separate components or with duplicated vertices still connect
/// where their surfaces touch along an edge.
#[derive(Debug, Clone, PartialEq)]
pub struct FaceAdjacency {
    pub neighbors: Vec<Vec<FaceNeighbor>>,
    /// Area-weighted centroid of each face.
    pub centroids: Vec<Point3>,
}

impl FaceAdjacency {
    pub fn of(mesh: &TriangleMesh) -> Self {
        let positions = mesh.vertices();
        let mut welded: HashMap<[u32; 3], u32> = HashMap::with_capacity(positions.len());
        let key: Vec<u32> =
            positions.iter().enumerate().map(|(i, p)| *welded.entry(p.map(f32::to_bits)).or_insert(i as u32)).collect();
        let edges = MeshEdges::from_triangles(mesh.triangles(), mesh.triangle_face(), |v| key[v as usize]);
        let faces = mesh.face_count();
        // Area-weighted normals: each triangle's cross product is twice its area long.
        let mut normal = vec![[0.0f64; 3]; faces];
        for (t, &f) in mesh.triangles().iter().zip(mesh.triangle_face()) {
            let [a, b, c] = t.map(|i| positions[i as usize].map(f64::from));
            let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
            let n = [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]];
            for k in 0..3 {
                normal[f as usize][k] += n[k];
            }
        }
        let unit = |n: [f64; 3]| {
            let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
            if len > 0.0 { n.map(|x| x / len) } else { n }
        };
        let normal: Vec<[f64; 3]> = normal.into_iter().map(unit).collect();
        let centroids = mesh.face_centroids();
        let centroid: Vec<[f64; 3]> = centroids.iter().map(|c| c.map(f64::from)).collect();
        let mut neighbors: Vec<Vec<FaceNeighbor>> = vec![Vec::new(); faces];
        for (pair, on) in edges.vertices.iter().zip(&edges.faces) {
            let [p, q] = pair.map(|v| positions[v as usize].map(f64::from));
            let edge_length = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt() as f32;
            for (i, &f) in on.iter().enumerate() {
                for &g in &on[i + 1..] {
                    let (nf, ng) = (normal[f as usize], normal[g as usize]);
                    let cos = (nf[0] * ng[0] + nf[1] * ng[1] + nf[2] * ng[2]).clamp(-1.0, 1.0);
                    let to_g: [f64; 3] = std::array::from_fn(|k| centroid[g as usize][k] - centroid[f as usize][k]);
                    // g lies on the side f's normal points to: the surface folds inwards.
                    let concave = nf[0] * to_g[0] + nf[1] * to_g[1] + nf[2] * to_g[2] > 1e-12;
                    let dihedral = cos.acos() as f32;
                    neighbors[f as usize].push(FaceNeighbor { face: g, edge_length, dihedral, concave });
                    neighbors[g as usize].push(FaceNeighbor { face: f, edge_length, dihedral, concave });
                }
            }
        }
        Self { neighbors, centroids }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube as six quads, outward normals.
    fn cube() -> TriangleMesh {
        let v: Vec<Point3> = (0..8).map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32]).collect();
        let faces = vec![
            vec![0, 2, 3, 1], // z = 0
            vec![4, 5, 7, 6], // z = 1
            vec![0, 1, 5, 4], // y = 0
            vec![2, 6, 7, 3], // y = 1
            vec![0, 4, 6, 2], // x = 0
            vec![1, 3, 7, 5], // x = 1
        ];
        TriangleMesh::from_polygons(v, &faces).unwrap()
    }

    #[test]
    fn edges_follow_meshcnn_order_and_skip_diagonals() {
        // Two triangles sharing the edge (1, 2).
        let mesh = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]],
            &[vec![0, 1, 2], vec![2, 1, 3]],
        )
        .unwrap();
        let edges = MeshEdges::of(&mesh);
        assert_eq!(edges.vertices, vec![[0, 1], [1, 2], [0, 2], [1, 3], [2, 3]]);
        assert_eq!(edges.faces[1], vec![0, 1]);
        assert_eq!(edges.non_manifold(), None);
        // A cube of quads has 12 edges, not the 18 of its triangles.
        let cube = MeshEdges::of(&cube());
        assert_eq!(cube.len(), 12);
        assert!(cube.faces.iter().all(|f| f.len() == 2));
        // Three triangles on one edge are not manifold.
        let fan = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            &[vec![0, 1, 2], vec![0, 1, 3], vec![0, 1, 4]],
        )
        .unwrap();
        assert_eq!(MeshEdges::of(&fan).non_manifold(), Some((0, 3)));
    }

    #[test]
    fn cube_faces_meet_at_right_angles_and_convex() {
        let adjacency = FaceAdjacency::of(&cube());
        assert!(adjacency.neighbors.iter().all(|n| n.len() == 4));
        for n in adjacency.neighbors.iter().flatten() {
            assert!((n.dihedral - std::f32::consts::FRAC_PI_2).abs() < 1e-5);
            assert!(!n.concave && (n.edge_length - 1.0).abs() < 1e-6);
        }
        // Duplicated vertices (one face stored apart) are welded.
        let mut v: Vec<Point3> = vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        v.extend([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let open = TriangleMesh::from_polygons(v, &[vec![0, 1, 2], vec![3, 5, 4]]).unwrap();
        let adjacency = FaceAdjacency::of(&open);
        assert_eq!(adjacency.neighbors[0].len(), 1);
        // The second face folds up out of the first's plane, towards its normal (+z): a valley.
        assert!(adjacency.neighbors[0][0].concave);
    }
}
