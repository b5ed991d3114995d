//! Property tests: sampling never panics and always honours its contract.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)] // test code: a failed step is a failed test
use coseg_geometry::{Shape, TriangleMesh, sample_shape};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn any_valid_mesh_samples_to_exact_count(
        vertices in prop::collection::vec(prop::array::uniform3(-10.0f32..10.0), 3..20),
        faces in prop::collection::vec(prop::collection::vec(0u32..20, 3..6), 1..10),
        count in 1usize..64,
        seed in any::<u64>(),
    ) {
        match TriangleMesh::from_polygons(vertices, &faces) {
            Err(_) => {}
            Ok(mesh) => {
                let face_count = mesh.face_count() as u32;
                if let Ok(s) = sample_shape(&Shape::Mesh(mesh), count, seed) {
                    prop_assert_eq!(s.points.len(), count);
                    prop_assert!(s.source_index.iter().all(|&f| f < face_count));
                    prop_assert!(s.points.iter().all(|p| p.iter().all(|c| c.is_finite())));
                }
            }
        }
    }
}
