//! A cheap global shape descriptor, for ordering shapes so that similar ones share a batch.

use crate::Point3;

const BINS: usize = 8;

/// Bounding-box extents (3), then histograms of the points along x, y, z and of their distance
/// from the centroid (8 bins each, as fractions of the points). Scale-free within the
/// box, so it says how a shape's material is spread, not how large the shape is.
pub fn global_descriptor(points: &[Point3]) -> Vec<f32> {
    let mut out = vec![0.0f32; 3 + 4 * BINS];
    if points.is_empty() {
        return out;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut centroid = [0.0f64; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
            centroid[a] += f64::from(p[a]);
        }
    }
    let centroid = centroid.map(|c| (c / points.len() as f64) as f32);
    let extent = |a: usize| (hi[a] - lo[a]).max(f32::EPSILON);
    let largest = (0..3).map(extent).fold(0.0f32, f32::max);
    for (a, slot) in out.iter_mut().take(3).enumerate() {
        *slot = extent(a) / largest;
    }
    let radius = points
        .iter()
        .map(|p| (0..3).map(|a| (p[a] - centroid[a]).powi(2)).sum::<f32>().sqrt())
        .fold(f32::EPSILON, f32::max);
    let bin = |x: f32| ((x * BINS as f32) as usize).min(BINS - 1);
    let share = 1.0 / points.len() as f32;
    for p in points {
        for a in 0..3 {
            out[3 + a * BINS + bin((p[a] - lo[a]) / extent(a))] += share;
        }
        let r = (0..3).map(|a| (p[a] - centroid[a]).powi(2)).sum::<f32>().sqrt();
        out[3 + 3 * BINS + bin(r / radius)] += share;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_tell_a_slab_from_a_pole_and_ignore_scale() {
        let slab: Vec<Point3> = (0..100).map(|i| [(i % 10) as f32, 0.0, (i / 10) as f32]).collect();
        let big_slab: Vec<Point3> = slab.iter().map(|p| [p[0] * 3.0, p[1], p[2] * 3.0]).collect();
        let pole: Vec<Point3> = (0..100).map(|i| [0.0, i as f32, 0.0]).collect();
        let (a, b, c) = (global_descriptor(&slab), global_descriptor(&big_slab), global_descriptor(&pole));
        let d = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| (p - q).powi(2)).sum::<f32>();
        assert!(d(&a, &b) < 1e-9, "scale changes nothing");
        assert!(d(&a, &c) > 0.5);
        let sum: f32 = a[3..3 + BINS].iter().sum();
        assert!((sum - 1.0).abs() < 1e-5);
        assert_eq!(global_descriptor(&[]).len(), 3 + 4 * BINS);
    }
}
