use crate::{
    GeometryError, Normalization, Point3, SeededRng, Shape, SourceElement, TriangleMesh, farthest_point_sampling,
};

/// A shape as the networks see it: `points.len()` normalised points, each with the index of
/// the face (mesh) or input point (cloud) it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledShape {
    pub points: Vec<Point3>,
    pub normals: Option<Vec<Point3>>,
    pub source_index: Vec<u32>,
    pub source_element: SourceElement,
    pub normalization: Normalization,
}

/// How many random surface points farthest-point sampling chooses `target` from. Eight
/// times over-sampling makes FPS cover thin parts (chair legs) that uniform sampling alone
/// leaves sparse, at a cost linear in the factor.
pub fn oversampling_count(target: usize) -> usize {
    target.saturating_mul(8)
}

/// Points, their unit normals, and the original face index of each.
pub type SurfacePoints = (Vec<Point3>, Vec<Point3>, Vec<u32>);

/// Area-weighted uniform samples on the surface: triangle chosen in proportion to its
/// area, then a uniform barycentric point in it. Returns points, the triangle's unit
/// normal, and the original face index of each sample.
pub fn sample_surface(mesh: &TriangleMesh, count: usize, rng: &mut SeededRng) -> Result<SurfacePoints, GeometryError> {
    if mesh.triangles().is_empty() {
        return Err(GeometryError::Empty);
    }
    let areas = mesh.triangle_areas();
    let mut cumulative = Vec::with_capacity(areas.len());
    let mut total = 0.0f64;
    for a in &areas {
        total += a;
        cumulative.push(total);
    }
    if total <= 0.0 || !total.is_finite() {
        return Err(GeometryError::ZeroArea);
    }
    let vertices = mesh.vertices();
    let mut points = Vec::with_capacity(count);
    let mut normals = Vec::with_capacity(count);
    let mut faces = Vec::with_capacity(count);
    for _ in 0..count {
        let r = rng.unit_f64() * total;
        // First triangle whose cumulative area exceeds r; zero-area triangles are never hit.
        let t = cumulative.partition_point(|&c| c <= r).min(cumulative.len() - 1);
        let [a, b, c] = mesh.triangles()[t].map(|i| vertices[i as usize].map(f64::from));
        let (mut u, mut v) = (rng.unit_f64(), rng.unit_f64());
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        let p = [0, 1, 2].map(|k| (a[k] + u * (b[k] - a[k]) + v * (c[k] - a[k])) as f32);
        let e1 = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let e2 = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(f64::MIN_POSITIVE);
        points.push(p);
        normals.push(n.map(|x| (x / len) as f32));
        faces.push(mesh.triangle_face()[t]);
    }
    Ok((points, normals, faces))
}

/// Turns any shape into exactly `count` normalised points, deterministically for a seed:
/// meshes by area-weighted sampling then farthest-point sampling, clouds by farthest-point
/// sampling alone (a cloud with fewer than `count` points is an error, not padded).
pub fn sample_shape(shape: &Shape, count: usize, seed: u64) -> Result<SampledShape, GeometryError> {
    if count == 0 {
        return Err(GeometryError::ZeroPointsRequested);
    }
    let mut rng = SeededRng::new(seed);
    let (candidates, normals, source) = match shape {
        Shape::Mesh(mesh) => {
            let (p, n, f) = sample_surface(mesh, oversampling_count(count), &mut rng)?;
            (p, Some(n), f)
        }
        Shape::Cloud(cloud) => {
            if cloud.points.len() < count {
                return Err(GeometryError::TooFewPoints { have: cloud.points.len(), need: count });
            }
            let source = (0..cloud.points.len() as u32).collect();
            (cloud.points.clone(), cloud.normals.clone(), source)
        }
    };
    let start = rng.below(candidates.len());
    let picked = farthest_point_sampling(&candidates, count, start);
    let raw: Vec<Point3> = picked.iter().map(|&i| candidates[i as usize]).collect();
    let normalization = Normalization::fit(&raw);
    Ok(SampledShape {
        points: raw.iter().map(|&p| normalization.apply(p)).collect(),
        normals: normals.map(|n| picked.iter().map(|&i| n[i as usize]).collect()),
        source_index: picked.iter().map(|&i| source[i as usize]).collect(),
        source_element: shape.source_element(),
        normalization,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PointCloud;

    fn two_squares() -> TriangleMesh {
        // Face 0: a 1×1 square; face 1: a 2×2 square, far away. Face 1 has 4× the area.
        TriangleMesh::from_polygons(
            vec![
                [0.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [1.0, 1.0, 0.0],
                [0.0, 1.0, 0.0],
                [5.0, 0.0, 0.0],
                [7.0, 0.0, 0.0],
                [7.0, 2.0, 0.0],
                [5.0, 2.0, 0.0],
            ],
            &[vec![0, 1, 2, 3], vec![4, 5, 6, 7]],
        )
        .unwrap()
    }

    #[test]
    fn sampling_is_area_weighted_and_on_the_right_face() {
        let mesh = two_squares();
        let (points, normals, faces) = sample_surface(&mesh, 20_000, &mut SeededRng::new(9)).unwrap();
        let on_big = faces.iter().filter(|&&f| f == 1).count() as f64 / faces.len() as f64;
        assert!((on_big - 0.8).abs() < 0.02, "{on_big}");
        for (p, f) in points.iter().zip(&faces) {
            let inside = if *f == 0 { p[0] <= 1.0 } else { p[0] >= 5.0 };
            assert!(inside && p[2] == 0.0);
        }
        assert!(normals.iter().all(|n| (n[2].abs() - 1.0).abs() < 1e-6));
    }

    #[test]
    fn sample_shape_is_deterministic_per_seed() {
        let shape = Shape::Mesh(two_squares());
        let a = sample_shape(&shape, 256, 1).unwrap();
        assert_eq!(a, sample_shape(&shape, 256, 1).unwrap());
        assert_ne!(a.points, sample_shape(&shape, 256, 2).unwrap().points);
        assert_eq!(a.points.len(), 256);
        assert_eq!(a.source_element, SourceElement::Face);
    }

    #[test]
    fn zero_area_and_small_clouds_are_errors() {
        let flat = TriangleMesh::from_polygons(vec![[0.0; 3]; 3], &[vec![0, 1, 2]]).unwrap();
        assert_eq!(sample_shape(&Shape::Mesh(flat), 8, 0).unwrap_err(), GeometryError::ZeroArea);
        let cloud = Shape::Cloud(PointCloud::new(vec![[0.0; 3]; 5], None).unwrap());
        assert_eq!(sample_shape(&cloud, 8, 0).unwrap_err(), GeometryError::TooFewPoints { have: 5, need: 8 });
    }

    #[test]
    fn cloud_sampling_keeps_point_indices() {
        let pts: Vec<Point3> = (0..50).map(|i| [i as f32, (i * i) as f32 * 0.01, 0.0]).collect();
        let s = sample_shape(&Shape::Cloud(PointCloud::new(pts.clone(), None).unwrap()), 10, 4).unwrap();
        for (q, &src) in s.points.iter().zip(&s.source_index) {
            let back = s.normalization.invert(*q);
            assert!((back[0] - pts[src as usize][0]).abs() < 1e-3);
        }
    }
}
