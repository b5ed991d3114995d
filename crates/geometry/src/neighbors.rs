//! Neighbourhood queries for PointNet++ grouping: ball query, k nearest neighbours and
//! inverse-distance interpolation weights. A shape's points never change during training or
//! co-segmentation, so these run once per shape, here in Rust, and the networks only gather
//! with the resulting index tensors.
//!
//! Queries go through a uniform grid (`SpatialGrid`): linear to build, and each query visits
//! only the cells near it, never all N points.
use rayon::prelude::*;

use crate::Point3;

fn dist2(a: Point3, b: Point3) -> f32 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// Points bucketed into cubic cells, the indices of each cell kept in ascending order.
#[derive(Debug, Clone)]
pub struct SpatialGrid<'a> {
    points: &'a [Point3],
    origin: Point3,
    cell: f32,
    dims: [usize; 3],
    /// `cell_start[c]..cell_start[c + 1]` indexes `order` for cell `c`.
    cell_start: Vec<u32>,
    order: Vec<u32>,
}

impl<'a> SpatialGrid<'a> {
    /// Builds a grid with cells of side `cell` (clamped so the grid has at most ~4 cells per
    /// point, which bounds memory for tiny radii).
    pub fn new(points: &'a [Point3], cell: f32) -> Self {
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in points {
            for k in 0..3 {
                lo[k] = lo[k].min(p[k]);
                hi[k] = hi[k].max(p[k]);
            }
        }
        if points.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        let extent = [0, 1, 2].map(|k| (hi[k] - lo[k]).max(0.0));
        let volume_cell =
            ((extent[0] + 1e-6) * (extent[1] + 1e-6) * (extent[2] + 1e-6) / (4.0 * points.len().max(1) as f32)).cbrt();
        let mut cell = cell.max(volume_cell).max(1e-6);
        let mut dims = extent.map(|e| (e / cell) as usize + 1);
        // Flat or stretched clouds would otherwise get far more (empty) cells than points.
        while dims.iter().product::<usize>() > 8 * points.len() + 64 {
            cell *= 1.5;
            dims = extent.map(|e| (e / cell) as usize + 1);
        }
        let count = dims[0] * dims[1] * dims[2];
        let mut grid =
            Self { points, origin: lo, cell, dims, cell_start: vec![0; count + 1], order: vec![0; points.len()] };
        let cells: Vec<usize> = points.iter().map(|&p| grid.cell_of(p)).collect();
        for &c in &cells {
            grid.cell_start[c + 1] += 1;
        }
        for c in 0..count {
            grid.cell_start[c + 1] += grid.cell_start[c];
        }
        let mut fill = grid.cell_start.clone();
        for (i, &c) in cells.iter().enumerate() {
            grid.order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        grid
    }

    fn coords(&self, p: Point3) -> [usize; 3] {
        [0, 1, 2].map(|k| (((p[k] - self.origin[k]) / self.cell).max(0.0) as usize).min(self.dims[k] - 1))
    }

    fn cell_of(&self, p: Point3) -> usize {
        let c = self.coords(p);
        (c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]
    }

    fn cell_points(&self, x: usize, y: usize, z: usize) -> &[u32] {
        let c = (z * self.dims[1] + y) * self.dims[0] + x;
        &self.order[self.cell_start[c] as usize..self.cell_start[c + 1] as usize]
    }

    /// Calls `visit` for every point in the cells that a ball of `radius` around `center`
    /// touches.
    fn for_each_near(&self, center: Point3, radius: f32, mut visit: impl FnMut(u32)) {
        let lo = self.coords([center[0] - radius, center[1] - radius, center[2] - radius]);
        let hi = self.coords([center[0] + radius, center[1] + radius, center[2] + radius]);
        for z in lo[2]..=hi[2] {
            for y in lo[1]..=hi[1] {
                for x in lo[0]..=hi[0] {
                    self.cell_points(x, y, z).iter().for_each(|&i| visit(i));
                }
            }
        }
    }

    /// The `k` nearest points to `q`, nearest first (ties to the lower index), with squared
    /// distances. Searches rings of cells outwards and stops once no unvisited cell can
    /// hold anything nearer.
    pub fn nearest(&self, q: Point3, k: usize) -> Vec<(u32, f32)> {
        let k = k.min(self.points.len());
        let mut best: Vec<(u32, f32)> = Vec::with_capacity(k + 1);
        if k == 0 {
            return best;
        }
        let c = self.coords(q);
        let max_ring = self.dims.iter().max().copied().unwrap_or(1);
        for ring in 0..=max_ring {
            let lo = c.map(|x| x.saturating_sub(ring));
            let hi = [0, 1, 2].map(|a| (c[a] + ring).min(self.dims[a] - 1));
            for z in lo[2]..=hi[2] {
                for y in lo[1]..=hi[1] {
                    for x in lo[0]..=hi[0] {
                        let on_ring = [x, y, z].iter().zip(&c).any(|(&v, &cv)| v.abs_diff(cv) == ring);
                        if !on_ring {
                            continue;
                        }
                        for &i in self.cell_points(x, y, z) {
                            let d = dist2(q, self.points[i as usize]);
                            let worse = best.len() == k && {
                                let last = best[k - 1];
                                (d, i) >= (last.1, last.0)
                            };
                            if worse {
                                continue;
                            }
                            let at = best.partition_point(|&(j, dj)| (dj, j) < (d, i));
                            best.insert(at, (i, d));
                            best.truncate(k);
                        }
                    }
                }
            }
            // Any cell beyond this ring is at least `ring * cell` away from q.
            let reach = ring as f32 * self.cell;
            if best.len() == k && best[k - 1].1 <= reach * reach {
                break;
            }
        }
        best
    }
}

/// PointNet++ ball query: for each centre, the first `max_samples` point indices (in index
/// order) strictly within `radius`, padded by repeating the first one found, as PointNet++
/// does. A centre with no point in range (only possible for centres off the cloud) gets its
/// nearest point instead of PointNet++'s index 0. Returns `centers.len() × max_samples`.
pub fn ball_query(points: &[Point3], centers: &[Point3], radius: f32, max_samples: usize) -> Vec<u32> {
    let grid = SpatialGrid::new(points, radius);
    let r2 = radius * radius;
    centers
        .par_iter()
        .flat_map_iter(|&c| {
            let mut found = Vec::new();
            grid.for_each_near(c, radius, |i| {
                if dist2(c, points[i as usize]) < r2 {
                    found.push(i);
                }
            });
            found.sort_unstable();
            found.truncate(max_samples);
            let pad = found.first().copied().or_else(|| grid.nearest(c, 1).first().map(|&(i, _)| i)).unwrap_or(0);
            found.resize(max_samples, pad);
            found
        })
        .collect()
}

/// The `k` nearest points of `points` to each query: indices and squared distances, both
/// `queries.len() × k`, nearest first.
pub fn knn(points: &[Point3], queries: &[Point3], k: usize) -> (Vec<u32>, Vec<f32>) {
    let grid = SpatialGrid::new(points, 0.0);
    let rows: Vec<Vec<(u32, f32)>> = queries.par_iter().map(|&q| grid.nearest(q, k)).collect();
    let mut idx = Vec::with_capacity(queries.len() * k);
    let mut d2 = Vec::with_capacity(queries.len() * k);
    for row in rows {
        for (i, d) in row {
            idx.push(i);
            d2.push(d);
        }
    }
    (idx, d2)
}

/// Feature-propagation weights of PointNet++: for every dense point, its `k` (usually 3)
/// nearest sparse points and weights proportional to 1 / (squared distance + 1e-8),
/// normalised to sum to 1. Returns (`dense.len() × k` indices, weights).
pub fn interpolation_weights(sparse: &[Point3], dense: &[Point3], k: usize) -> (Vec<u32>, Vec<f32>) {
    let (idx, d2) = knn(sparse, dense, k);
    let k = k.min(sparse.len()).max(1);
    let mut weights: Vec<f32> = d2.iter().map(|&d| 1.0 / (d + 1e-8)).collect();
    for row in weights.chunks_mut(k) {
        let sum: f32 = row.iter().sum();
        row.iter_mut().for_each(|w| *w /= sum);
    }
    (idx, weights)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SeededRng;

    fn cloud(n: usize, seed: u64) -> Vec<Point3> {
        let mut rng = SeededRng::new(seed);
        (0..n).map(|_| [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32)).collect()
    }

    fn brute_ball(points: &[Point3], c: Point3, r: f32, m: usize) -> Vec<u32> {
        let mut found: Vec<u32> = (0..points.len() as u32).filter(|&i| dist2(c, points[i as usize]) < r * r).collect();
        found.truncate(m);
        let pad = found.first().copied().unwrap_or(0);
        found.resize(m, pad);
        found
    }

    fn brute_knn(points: &[Point3], q: Point3, k: usize) -> Vec<u32> {
        let mut all: Vec<(f32, u32)> = (0..points.len() as u32).map(|i| (dist2(q, points[i as usize]), i)).collect();
        all.sort_by(|a, b| a.partial_cmp(b).unwrap());
        all.into_iter().take(k).map(|(_, i)| i).collect()
    }

    #[test]
    fn ball_query_matches_brute_force_at_every_radius() {
        let points = cloud(2048, 1);
        let centers: Vec<Point3> =
            crate::farthest_point_sampling(&points, 128, 0).iter().map(|&i| points[i as usize]).collect();
        for (radius, samples) in [(0.05, 8), (0.1, 16), (0.2, 32), (0.4, 64)] {
            let got = ball_query(&points, &centers, radius, samples);
            for (j, &c) in centers.iter().enumerate() {
                assert_eq!(
                    &got[j * samples..(j + 1) * samples],
                    &brute_ball(&points, c, radius, samples)[..],
                    "r={radius}"
                );
            }
        }
    }

    #[test]
    fn ball_query_far_centre_gets_its_nearest_point() {
        let points = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
        assert_eq!(ball_query(&points, &[[5.0, 0.0, 0.0]], 0.1, 3), vec![1, 1, 1]);
    }

    #[test]
    fn knn_matches_brute_force() {
        let points = cloud(600, 2);
        let queries = cloud(300, 3);
        for k in [1, 3, 16] {
            let (idx, d2) = knn(&points, &queries, k);
            for (j, &q) in queries.iter().enumerate() {
                assert_eq!(&idx[j * k..(j + 1) * k], &brute_knn(&points, q, k)[..]);
                assert!(d2[j * k..(j + 1) * k].windows(2).all(|w| w[0] <= w[1]));
            }
        }
        // Clustered data (most cells empty) and a query far outside the grid.
        let mut clustered: Vec<Point3> = cloud(200, 4).iter().map(|p| p.map(|x| x * 0.01)).collect();
        clustered.push([10.0, 10.0, 10.0]);
        let (idx, _) = knn(&clustered, &[[9.0, 9.0, 9.0], [-3.0, 0.0, 0.0]], 3);
        assert_eq!(idx[0], 200);
        assert_eq!(&idx[3..], &brute_knn(&clustered, [-3.0, 0.0, 0.0], 3)[..]);
    }

    #[test]
    fn flat_clouds_get_a_bounded_grid_and_right_answers() {
        let flat: Vec<Point3> = cloud(1000, 7).iter().map(|p| [p[0] * 50.0, p[1], 0.0]).collect();
        let grid = SpatialGrid::new(&flat, 0.0);
        assert!(grid.dims.iter().product::<usize>() <= 8 * 1000 + 64, "{:?}", grid.dims);
        let (idx, _) = knn(&flat, &flat[..20], 4);
        for (j, q) in flat[..20].iter().enumerate() {
            assert_eq!(&idx[j * 4..(j + 1) * 4], &brute_knn(&flat, *q, 4)[..]);
        }
    }

    #[test]
    fn interpolation_weights_sum_to_one_and_favour_the_nearest() {
        let sparse = cloud(128, 5);
        let dense = cloud(512, 6);
        let (idx, w) = interpolation_weights(&sparse, &dense, 3);
        for (row_i, row_w) in idx.chunks(3).zip(w.chunks(3)) {
            assert!((row_w.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(row_w[0] >= row_w[1] && row_w[1] >= row_w[2]);
            assert!(row_i.iter().all(|&i| (i as usize) < sparse.len()));
        }
        // A dense point on a sparse point takes (almost) all of its weight.
        let (_, w) = interpolation_weights(&sparse, &sparse[..1], 3);
        assert!(w[0] > 0.999);
    }
}
