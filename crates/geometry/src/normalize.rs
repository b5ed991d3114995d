use crate::Point3;

/// Centre and scale that map a shape into the unit ball: `normalised = (p - center) / scale`.
/// Stored with every shape so that predictions can be drawn back in the source's units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalization {
    pub center: [f64; 3],
    pub scale: f64,
}

impl Normalization {
    /// Centroid of the points, and their largest distance from it (1 when all coincide).
    pub fn fit(points: &[Point3]) -> Self {
        let n = points.len().max(1) as f64;
        let mut center = [0.0f64; 3];
        for p in points {
            for k in 0..3 {
                center[k] += f64::from(p[k]) / n;
            }
        }
        let radius = points
            .iter()
            .map(|p| (0..3).map(|k| (f64::from(p[k]) - center[k]).powi(2)).sum::<f64>().sqrt())
            .fold(0.0f64, f64::max);
        let scale = if radius > 0.0 && radius.is_finite() { radius } else { 1.0 };
        Self { center, scale }
    }

    pub fn apply(&self, p: Point3) -> Point3 {
        [0, 1, 2].map(|k| ((f64::from(p[k]) - self.center[k]) / self.scale) as f32)
    }

    pub fn invert(&self, p: Point3) -> Point3 {
        [0, 1, 2].map(|k| (f64::from(p[k]) * self.scale + self.center[k]) as f32)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apply_then_invert_round_trips() {
        let pts = vec![[1.0, 2.0, 3.0], [3.0, 2.0, 3.0], [2.0, 5.0, -1.0]];
        let n = Normalization::fit(&pts);
        for p in &pts {
            let q = n.apply(*p);
            assert!(q.iter().map(|c| c * c).sum::<f32>() <= 1.0 + 1e-6);
            let back = n.invert(q);
            for k in 0..3 {
                assert!((back[k] - p[k]).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn coincident_points_get_unit_scale() {
        let n = Normalization::fit(&[[1.0, 1.0, 1.0]; 4]);
        assert_eq!(n.scale, 1.0);
    }
}
