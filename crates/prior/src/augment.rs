//! Geometric augmentation of the prior's training shapes (`[training] augment`). A prior
//! trains on a few shapes of one collection, in that collection's orientation and
//! proportions (the 20 PSB chairs face four ways, three of them lie on their backs), and then
//! judges parts of another collection (the COSEG chairs all face −z, the MeshCNN chairs −x).
//! Every epoch turns each training shape about the up axis and stretches its axes anew, so
//! the prior learns parts, not one collection's frame.
//!
//! A transformed shape keeps its points in the same order, so its part indicators are the
//! original's; its grouping plan is recomputed (a stretch changes the neighbourhoods).
use coseg_geometry::{Normalization, Point3, SeededRng, derive_seed};
use coseg_store::ShapeRecord;

use crate::Augmentation;

/// The up axis of every dataset the project reads (COSEG, MeshCNN, ShapeNet, most of PSB).
const UP: usize = 1;

/// `shape` turned about the up axis by an angle uniform in [−rotate, rotate] and each axis
/// scaled by (1 + stretch)^u, u uniform in [−1, 1] (the stretch applied first, in the shape's
/// own frame), then put back into the unit ball. Normals, when present, follow the surface
/// (the inverse stretch, the same turn). Drawn from `rng` alone.
pub fn augmented(shape: &ShapeRecord, augmentation: &Augmentation, rng: &mut SeededRng) -> ShapeRecord {
    let angle = rng.range_f64(-augmentation.rotate, augmentation.rotate).to_radians();
    let stretch: [f64; 3] = [0, 1, 2].map(|_| (1.0 + augmentation.stretch).powf(rng.range_f64(-1.0, 1.0)));
    let (sin, cos) = angle.sin_cos();
    // About y: x' = x cos + z sin, z' = −x sin + z cos.
    let turn = |v: [f64; 3]| -> [f64; 3] {
        let mut out = v;
        let (a, b) = ((UP + 1) % 3, (UP + 2) % 3);
        out[b] = v[b] * cos + v[a] * sin;
        out[a] = -v[b] * sin + v[a] * cos;
        out
    };
    let moved: Vec<Point3> = shape
        .points
        .iter()
        .map(|p| {
            let v = turn([0, 1, 2].map(|k| f64::from(p[k]) * stretch[k]));
            v.map(|x| x as f32)
        })
        .collect();
    let unit = Normalization::fit(&moved);
    let mut out = shape.clone();
    out.points = moved.into_iter().map(|p| unit.apply(p)).collect();
    out.normals = shape.normals.as_ref().map(|normals| {
        normals
            .iter()
            .map(|n| {
                let v = turn([0, 1, 2].map(|k| f64::from(n[k]) / stretch[k]));
                let length = v.iter().map(|x| x * x).sum::<f64>().sqrt();
                if length > 0.0 { v.map(|x| (x / length) as f32) } else { [0.0; 3] }
            })
            .collect()
    });
    out
}

/// The training shapes of one epoch: each shape augmented with a draw of its own, derived
/// from (seed, epoch, shape index) alone, so that a resumed run sees what an uninterrupted one
/// does.
pub fn epoch_shapes(shapes: &[ShapeRecord], augmentation: &Augmentation, seed: u64, epoch: usize) -> Vec<ShapeRecord> {
    use rayon::prelude::*;
    shapes
        .par_iter()
        .enumerate()
        .map(|(i, shape)| {
            let mut rng = SeededRng::new(derive_seed(seed, &format!("augment-{epoch}-{i}")));
            augmented(shape, augmentation, &mut rng)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn box_shape() -> ShapeRecord {
        let mut rng = SeededRng::new(5);
        let mut shape = ShapeRecord::example("chair", "c0");
        shape.points = (0..300)
            .map(|_| {
                [rng.range_f64(-0.2, 0.2) as f32, rng.range_f64(-0.8, 0.8) as f32, rng.range_f64(-0.4, 0.4) as f32]
            })
            .collect();
        shape.normals = Some(vec![[1.0, 0.0, 0.0]; 300]);
        shape
    }

    fn extents(points: &[Point3]) -> [f32; 3] {
        [0, 1, 2].map(|k| {
            let (lo, hi) = points.iter().fold((f32::MAX, f32::MIN), |(lo, hi), p| (lo.min(p[k]), hi.max(p[k])));
            hi - lo
        })
    }

    #[test]
    fn a_turn_keeps_the_height_and_distances_and_a_stretch_changes_proportions() {
        let shape = box_shape();
        let turn_only = Augmentation { rotate: 180.0, stretch: 0.0 };
        let turned = augmented(&shape, &turn_only, &mut SeededRng::new(1));
        assert_eq!(turned.points.len(), shape.points.len());
        // Distances between points scale together (a turn, then the unit ball's one scale).
        let d = |p: &[Point3], i: usize, j: usize| (0..3).map(|k| (p[i][k] - p[j][k]).powi(2)).sum::<f32>().sqrt();
        let ratio = d(&turned.points, 0, 1) / d(&shape.points, 0, 1);
        for (i, j) in [(2, 3), (10, 200), (7, 299)] {
            assert!((d(&turned.points, i, j) / d(&shape.points, i, j) - ratio).abs() < 1e-3);
        }
        // Still the tallest axis, but no longer the same footprint.
        let (before, after) = (extents(&shape.points), extents(&turned.points));
        assert!(after[1] > after[0] && after[1] > after[2], "{after:?}");
        assert!((after[0] / after[2] - before[0] / before[2]).abs() > 0.05, "{before:?} {after:?}");
        // Normals stay unit vectors, turned in the horizontal plane.
        let n = turned.normals.as_ref().unwrap()[0];
        assert!(n[1].abs() < 1e-6 && ((n[0] * n[0] + n[2] * n[2]) - 1.0).abs() < 1e-5, "{n:?}");

        let stretched = augmented(&shape, &Augmentation { rotate: 0.0, stretch: 0.5 }, &mut SeededRng::new(2));
        let after = extents(&stretched.points);
        let proportions = |e: [f32; 3]| [e[0] / e[1], e[2] / e[1]];
        let (p, q) = (proportions(before), proportions(after));
        assert!((p[0] - q[0]).abs() > 0.01 || (p[1] - q[1]).abs() > 0.01, "{p:?} {q:?}");
        // Every augmented shape is back in the unit ball.
        for s in [&turned, &stretched] {
            let r = s.points.iter().map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()).fold(0.0f32, f32::max);
            assert!((r - 1.0).abs() < 1e-4, "{r}");
        }
    }

    #[test]
    fn epochs_draw_anew_and_the_same_epoch_draws_the_same() {
        let shapes = vec![box_shape(), box_shape()];
        let a = Augmentation { rotate: 30.0, stretch: 0.2 };
        let first = epoch_shapes(&shapes, &a, 7, 0);
        assert_eq!(first, epoch_shapes(&shapes, &a, 7, 0));
        assert_ne!(first[0].points, first[1].points, "each shape its own draw");
        assert_ne!(first, epoch_shapes(&shapes, &a, 7, 1));
        assert_ne!(first, epoch_shapes(&shapes, &a, 8, 0));
        // Nothing asked, nothing moved (beyond the unit ball the points were already in).
        let still = epoch_shapes(&shapes, &Augmentation { rotate: 0.0, stretch: 0.0 }, 7, 0);
        let fitted = Normalization::fit(&shapes[0].points);
        for (p, q) in still[0].points.iter().zip(&shapes[0].points) {
            let q = fitted.apply(*q);
            assert!((0..3).all(|k| (p[k] - q[k]).abs() < 1e-5));
        }
    }
}
