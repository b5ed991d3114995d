//! MeshCNN's `.eseg` label files: one integer label per line, one line per **edge** of a
//! triangle mesh, edges numbered as MeshCNN numbers them (`coseg_geometry::MeshEdges`).
//! The layout is `<set>/{train,test}/<stem>.obj` beside `<set>/seg/<stem>.eseg`.
use std::path::{Path, PathBuf};

use coseg_geometry::{MeshEdges, TriangleMesh};

use crate::IngestError;
use crate::formats::seg::read_seg;

/// Where MeshCNN keeps the edge labels of `<set>/<split>/<stem>.obj`: `<set>/seg/<stem>.eseg`.
pub fn eseg_path(mesh_file: &Path) -> Option<PathBuf> {
    let stem = mesh_file.file_stem()?.to_str()?;
    let set = mesh_file.parent()?.parent()?;
    Some(set.join("seg").join(format!("{stem}.eseg")))
}

/// The edges of a MeshCNN mesh, checked: every face a triangle, no edge on more than two
/// faces (MeshCNN's edge neighbourhoods are undefined there).
pub fn meshcnn_edges(mesh_file: &Path, mesh: &TriangleMesh) -> Result<MeshEdges, IngestError> {
    if mesh.triangles().len() != mesh.face_count() {
        return Err(IngestError::parse(
            mesh_file,
            None,
            format!(
                "MeshCNN labels edges of triangle meshes, but {} faces make {} triangles",
                mesh.face_count(),
                mesh.triangles().len()
            ),
        ));
    }
    let edges = MeshEdges::of(mesh);
    if let Some((edge, faces)) = edges.non_manifold() {
        let [a, b] = edges.vertices[edge];
        return Err(IngestError::parse(
            mesh_file,
            None,
            format!(
                "edge {edge} (vertices {} and {}) is on {faces} faces: MeshCNN edge labels need a manifold mesh",
                a + 1,
                b + 1
            ),
        ));
    }
    Ok(edges)
}

/// Reads one label per edge, checking the count against the mesh's edges.
pub fn read_eseg(file: &Path, edges: &MeshEdges) -> Result<Vec<i32>, IngestError> {
    read_seg(file, edges.len(), "edges")
}

/// Each face's label from its three edges' labels: the label at least two of them carry.
/// A face whose three edges all differ (where three parts meet) takes the smallest of the
/// three, so the result does not depend on the order the file lists the face's corners in.
pub fn face_labels_from_edges(edges: &MeshEdges, edge_labels: &[i32], face_count: usize) -> Vec<i32> {
    let mut on_face: Vec<Vec<i32>> = vec![Vec::with_capacity(3); face_count];
    for (faces, &label) in edges.faces.iter().zip(edge_labels) {
        for &f in faces {
            on_face[f as usize].push(label);
        }
    }
    on_face
        .into_iter()
        .map(|mut labels| {
            labels.sort_unstable();
            let mut best = (0usize, i32::MAX);
            let mut i = 0;
            while i < labels.len() {
                let run = labels[i..].iter().take_while(|&&l| l == labels[i]).count();
                if run > best.0 {
                    best = (run, labels[i]);
                }
                i += run;
            }
            if best.0 == 0 { 0 } else { best.1 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tetrahedron: 4 faces, 6 edges.
    fn tetra() -> TriangleMesh {
        TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            &[vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]],
        )
        .unwrap()
    }

    #[test]
    fn faces_take_the_majority_of_their_edges_and_ties_the_smallest() {
        let mesh = tetra();
        let edges = meshcnn_edges(Path::new("t.obj"), &mesh).unwrap();
        // MeshCNN's order: face 0 gives (0,2), (1,2), (0,1); face 1 adds (1,3), (0,3); face 3 adds (2,3).
        assert_eq!(edges.vertices, vec![[0, 2], [1, 2], [0, 1], [1, 3], [0, 3], [2, 3]]);
        // Face 0 has edges 0,1,2 → labels 5,5,7 → 5. Face 1 has edges 2,3,4 → 7,7,9 → 7.
        // Face 2 has edges 4,5,0 → 9,8,5: all differ → 5. Face 3 has edges 1,5,3 → 5,8,7 → 5.
        let labels = [5, 5, 7, 7, 9, 8];
        assert_eq!(face_labels_from_edges(&edges, &labels, 4), vec![5, 7, 5, 5]);
    }

    #[test]
    fn counts_and_layout_are_checked_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let set = dir.path().join("coseg_x");
        let obj = set.join("train/0001.obj");
        assert_eq!(eseg_path(&obj).unwrap(), set.join("seg/0001.eseg"));
        let eseg = set.join("seg/0001.eseg");
        std::fs::create_dir_all(eseg.parent().unwrap()).unwrap();
        std::fs::write(&eseg, "1\n1\n2\n2\n3\n").unwrap();
        let edges = meshcnn_edges(&obj, &tetra()).unwrap();
        let err = read_eseg(&eseg, &edges).unwrap_err().to_string();
        assert!(err.contains("0001.eseg") && err.contains("has 5 labels but the shape has 6 edges"), "{err}");
        let quad = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            &[vec![0, 1, 2, 3]],
        )
        .unwrap();
        let err = meshcnn_edges(&obj, &quad).unwrap_err().to_string();
        assert!(err.contains("0001.obj") && err.contains("triangle"), "{err}");
        let fan = TriangleMesh::from_polygons(
            vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            &[vec![0, 1, 2], vec![0, 1, 3], vec![0, 1, 4]],
        )
        .unwrap();
        let err = meshcnn_edges(&obj, &fan).unwrap_err().to_string();
        assert!(err.contains("vertices 1 and 2") && err.contains("3 faces"), "{err}");
    }
}
