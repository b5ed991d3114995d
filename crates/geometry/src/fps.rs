use crate::Point3;

/// Farthest-point sampling: picks `count` indices of `points`, starting at `start`, each
/// next pick being the point farthest from all picks so far. Deterministic: ties go to the
/// lowest index. O(points × count), with one running minimum distance per point.
///
/// Returns all indices in order when `count >= points.len()`.
pub fn farthest_point_sampling(points: &[Point3], count: usize, start: usize) -> Vec<u32> {
    let n = points.len();
    if n == 0 || count == 0 {
        return Vec::new();
    }
    if count >= n {
        return (0..n as u32).collect();
    }
    let mut picked = Vec::with_capacity(count);
    let mut nearest = vec![f32::INFINITY; n];
    let mut current = start.min(n - 1);
    for _ in 0..count {
        picked.push(current as u32);
        let c = points[current];
        let mut best = 0usize;
        let mut best_distance = -1.0f32;
        for (i, (p, d)) in points.iter().zip(nearest.iter_mut()).enumerate() {
            let dx = p[0] - c[0];
            let dy = p[1] - c[1];
            let dz = p[2] - c[2];
            let dist = dx * dx + dy * dy + dz * dz;
            if dist < *d {
                *d = dist;
            }
            if *d > best_distance {
                best_distance = *d;
                best = i;
            }
        }
        current = best;
    }
    picked
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: recompute every point's distance to the whole picked set each round.
    fn brute_force(points: &[Point3], count: usize, start: usize) -> Vec<u32> {
        let mut picked = vec![start];
        while picked.len() < count {
            let mut best = (0usize, -1.0f32);
            for (i, p) in points.iter().enumerate() {
                let d = picked
                    .iter()
                    .map(|&j| {
                        let q = points[j];
                        (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
                    })
                    .fold(f32::INFINITY, f32::min);
                if d > best.1 {
                    best = (i, d);
                }
            }
            picked.push(best.0);
        }
        picked.into_iter().map(|i| i as u32).collect()
    }

    #[test]
    fn matches_brute_force() {
        let mut rng = crate::SeededRng::new(3);
        let points: Vec<Point3> = (0..300).map(|_| [0, 1, 2].map(|_| rng.unit_f64() as f32)).collect();
        assert_eq!(farthest_point_sampling(&points, 40, 5), brute_force(&points, 40, 5));
    }

    #[test]
    fn picks_are_distinct_and_spread() {
        let line: Vec<Point3> = (0..11).map(|i| [i as f32, 0.0, 0.0]).collect();
        assert_eq!(farthest_point_sampling(&line, 3, 0), vec![0, 10, 5]);
    }
}
