//! The per-shape grouping plan: every index the PointNet++ encoders gather with, computed
//! once from the shape's points (FPS centroids, ball-query neighbourhoods, interpolation
//! weights). Training steps and co-segmentation steps reuse it.
use coseg_geometry::{Point3, ball_query, farthest_point_sampling, interpolation_weights};

use crate::{PriorConfig, PriorError};

/// One set-abstraction level's gather indices.
#[derive(Debug, Clone, PartialEq)]
pub struct LevelGrouping {
    /// Indices of this level's centroids among the previous level's points (empty for
    /// group-all).
    pub centroids: Vec<u32>,
    /// Centroid positions.
    pub positions: Vec<Point3>,
    /// Per scale (one for SSG/MRG, several for MSG): `centroids × samples` indices into the
    /// previous level's points.
    pub neighbors: Vec<Vec<u32>>,
    /// MRG only: `centroids × samples` indices into the shape's own points.
    pub raw_neighbors: Option<Vec<u32>>,
}

/// Inverse-distance interpolation from a coarse level onto a finer one: for every fine
/// point, `k` coarse indices and weights (row-major, `fine × k`).
#[derive(Debug, Clone, PartialEq)]
pub struct Propagation {
    pub k: usize,
    pub indices: Vec<u32>,
    pub weights: Vec<f32>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct GroupingPlan {
    /// The MSG encoder's one level.
    pub msg: LevelGrouping,
    /// MSG centroids → every point.
    pub msg_propagation: Propagation,
    /// The whole-shape encoder's levels, finest first.
    pub shape_levels: Vec<LevelGrouping>,
    /// `shape_propagation[i]` interpolates level i+1 onto level i (level 0 = the points);
    /// `None` where level i+1 groups all (its one feature is broadcast).
    pub shape_propagation: Vec<Option<Propagation>>,
}

/// Neighbours interpolated from, as PointNet++ does.
const INTERPOLATION_K: usize = 3;

fn propagation(coarse: &[Point3], fine: &[Point3]) -> Propagation {
    let k = INTERPOLATION_K.min(coarse.len());
    let (indices, weights) = interpolation_weights(coarse, fine, k);
    Propagation { k, indices, weights }
}

/// The plans of many shapes, computed once, in parallel; a shape with the wrong point count is
/// an error naming it and its dataset (`data`).
pub fn grouping_plans(
    shapes: &[coseg_store::ShapeRecord],
    config: &PriorConfig,
    data: &str,
) -> Result<Vec<GroupingPlan>, PriorError> {
    use rayon::prelude::*;
    shapes
        .par_iter()
        .map(|s| {
            GroupingPlan::compute(&s.points, config).map_err(|e| PriorError::Shape {
                data: data.to_string(),
                shape: s.shape_id.clone(),
                source: Box::new(e),
            })
        })
        .collect()
}

impl GroupingPlan {
    /// Computes the plan for one shape (its points must number `config.points`). FPS starts
    /// at point 0, so the plan depends on the points alone.
    pub fn compute(points: &[Point3], config: &PriorConfig) -> Result<Self, PriorError> {
        if points.len() != config.points {
            return Err(PriorError::PointCount {
                preset: config.name.clone(),
                have: points.len(),
                need: config.points,
            });
        }
        let msg_centroids = farthest_point_sampling(points, config.msg.centroids, 0);
        let msg_positions: Vec<Point3> = msg_centroids.iter().map(|&i| points[i as usize]).collect();
        let msg = LevelGrouping {
            neighbors: config
                .msg
                .scales
                .iter()
                .map(|s| ball_query(points, &msg_positions, s.radius, s.samples))
                .collect(),
            centroids: msg_centroids,
            positions: msg_positions,
            raw_neighbors: None,
        };
        let msg_propagation = propagation(&msg.positions, points);

        let mut shape_levels: Vec<LevelGrouping> = Vec::new();
        let mut previous: Vec<Point3> = points.to_vec();
        let mrg = config.shape_encoder.is_mrg();
        for level in config.shape_encoder.levels() {
            let grouping = match level.centroids {
                Some(m) => {
                    // The same FPS as MSG's when sizes agree (the authors' 512 and 512).
                    let centroids = if shape_levels.is_empty() && m == msg.centroids.len() {
                        msg.centroids.clone()
                    } else {
                        farthest_point_sampling(&previous, m, 0)
                    };
                    let positions: Vec<Point3> = centroids.iter().map(|&i| previous[i as usize]).collect();
                    LevelGrouping {
                        neighbors: vec![ball_query(&previous, &positions, level.radius, level.samples)],
                        raw_neighbors: mrg.then(|| ball_query(points, &positions, level.radius, level.samples)),
                        centroids,
                        positions,
                    }
                }
                None => LevelGrouping {
                    centroids: Vec::new(),
                    positions: Vec::new(),
                    neighbors: Vec::new(),
                    raw_neighbors: None,
                },
            };
            if !grouping.positions.is_empty() {
                previous = grouping.positions.clone();
            }
            shape_levels.push(grouping);
        }
        let shape_propagation = (0..shape_levels.len())
            .map(|i| {
                let coarse = &shape_levels[i].positions;
                if coarse.is_empty() {
                    return None;
                }
                let fine: &[Point3] = if i == 0 { points } else { &shape_levels[i - 1].positions };
                Some(propagation(coarse, fine))
            })
            .collect();
        Ok(Self { msg, msg_propagation, shape_levels, shape_propagation })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_geometry::{SeededRng, Shape, TriangleMesh, sample_shape};

    fn preset(name: &str) -> PriorConfig {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../configs/{name}.toml"));
        PriorConfig::from_file(&path).unwrap()
    }

    fn shape_points(n: usize) -> Vec<Point3> {
        let mut rng = SeededRng::new(1);
        let mesh = TriangleMesh::from_polygons(
            (0..40).map(|_| [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32)).collect(),
            &(0..30u32).map(|i| vec![i, i + 5, i + 9]).collect::<Vec<_>>(),
        )
        .unwrap();
        sample_shape(&Shape::Mesh(mesh), n, 3).unwrap().points
    }

    #[test]
    fn authors_plan_has_the_preset_sizes() {
        let config = preset("prior-authors");
        let points = shape_points(2048);
        let plan = GroupingPlan::compute(&points, &config).unwrap();
        assert_eq!(plan.msg.neighbors.len(), 3);
        for (scale, idx) in config.msg.scales.iter().zip(&plan.msg.neighbors) {
            assert_eq!(idx.len(), 512 * scale.samples);
            // Every centroid is its own neighbour (distance 0 < r²): the first index found.
            for (j, &c) in plan.msg.centroids.iter().enumerate() {
                assert!(idx[j * scale.samples..(j + 1) * scale.samples].contains(&c));
            }
        }
        assert_eq!(plan.msg_propagation.indices.len(), 2048 * 3);
        let sizes: Vec<usize> = plan.shape_levels.iter().map(|l| l.positions.len()).collect();
        assert_eq!(sizes, vec![512, 128, 0]);
        assert_eq!(plan.shape_levels[1].neighbors[0].len(), 128 * 64);
        assert!(plan.shape_levels[1].neighbors[0].iter().all(|&i| i < 512), "level 2 gathers from level 1");
        assert_eq!(plan.shape_levels[0].centroids, plan.msg.centroids);
        assert!(plan.shape_propagation[2].is_none());
        assert_eq!(plan.shape_propagation[1].as_ref().unwrap().indices.len(), 512 * 3);
        assert_eq!(plan, GroupingPlan::compute(&points, &config).unwrap(), "deterministic");
    }

    #[test]
    fn mrg_plan_gathers_raw_points_and_wrong_point_count_is_an_error() {
        let config = preset("prior-paper");
        let plan = GroupingPlan::compute(&shape_points(2048), &config).unwrap();
        let raw = plan.shape_levels[1].raw_neighbors.as_ref().unwrap();
        assert_eq!(raw.len(), 128 * 64);
        assert!(raw.iter().any(|&i| i >= 512), "raw neighbourhoods index the shape's own points");
        let err = GroupingPlan::compute(&shape_points(1000), &config).unwrap_err().to_string();
        assert_eq!(err, "the shape has 1000 points; preset 'prior-paper' needs exactly 2048");
    }
}
