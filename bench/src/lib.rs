//! Workloads shared by the criterion benches and the runner.
use coseg_geometry::TriangleMesh;

/// A UV sphere with about `faces` triangular faces (each its own polygon).
pub fn sphere_mesh(faces: usize) -> TriangleMesh {
    let rings = ((faces / 3) as f64).sqrt().max(3.0) as usize;
    let segments = (faces / (2 * rings)).max(3);
    let mut vertices = Vec::with_capacity((rings + 1) * segments);
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..segments {
            let phi = std::f32::consts::TAU * j as f32 / segments as f32;
            vertices.push([theta.sin() * phi.cos(), theta.cos(), theta.sin() * phi.sin()]);
        }
    }
    let mut polygons = Vec::with_capacity(2 * rings * segments);
    for i in 0..rings as u32 {
        for j in 0..segments as u32 {
            let s = segments as u32;
            let (a, b) = (i * s + j, i * s + (j + 1) % s);
            let (c, d) = (a + s, b + s);
            polygons.push(vec![a, c, b]);
            polygons.push(vec![b, c, d]);
        }
    }
    // Indices are in range by construction.
    match TriangleMesh::from_polygons(vertices, &polygons) {
        Ok(mesh) => mesh,
        Err(e) => unreachable!("sphere construction: {e}"),
    }
}
