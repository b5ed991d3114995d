//! Labels that are each other's mirror image made one ([`crate::CosegConfig::merge_mirrored`]).
//!
//! K is an upper bound, and a co-segmentation given more labels than a category has parts
//! spends them where the loss finds a consistent cut: the Labeled PSB airplanes at K = 5 came
//! out with the left wing under one label and the right wing under another on 17 of 20
//! airplanes (bench/README.md, session 40). The cut is consistent, so the group loss likes
//! it, and a prior trained on people's segmentations, some of whom do cut a wing from the
//! other, gives either wing back whole. But no benchmark, and no consistent labelling we know
//! of, names the left and the right copy of a part apart: a chair's arms, an airplane's wings
//! and a table's legs are one part each. So two labels whose points are each other's mirror
//! image, across the shape's plane of symmetry, in the shapes that hold both, are made one.
use coseg_geometry::{Point3, SpatialGrid};
use coseg_store::ShapeRecord;
use serde::{Deserialize, Serialize};

use crate::USED_LABEL_SHARE;

/// Two labels are mirror images when, on average over the shapes that use both, at least this
/// share of each one's points has its mirror image nearest a point of the other. Measured on
/// the final labels of twelve co-segmented sets (session 40): 0.895 for the Labeled PSB
/// airplanes' two wing labels, at most 0.125 for every other pair (the demo's chairs and
/// tables at three generator seeds, the COSEG chairs and tele-aliens, the Labeled PSB
/// airplanes, chairs and tables, the ShapeNet caps); per batch, the airplanes' runs' wing
/// labels scored 0.71–0.90 (two runs then merged a second pair at 0.60, over 4 and 5 shapes).
pub const MIRRORED_SHARE: f64 = 0.5;

/// Two labels of a set made one because they are mirror images: `from`'s points are `into`'s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MirroredMerge {
    pub into: i32,
    pub from: i32,
    /// The mean over the shapes that use both of the smaller of the two shares of a label's
    /// points whose mirror image lands on the other label.
    pub share: f64,
    /// The shapes that use both labels.
    pub shapes: usize,
}

/// A shape's plane of symmetry among the three through its centroid at right angles to an
/// axis (the collections are axis-aligned, though not all alike: the Labeled PSB airplanes'
/// wings span one axis on 16 of 20 and another on 4): the one whose mirror image of the
/// points lies nearest the points. Returns the axis and the plane's coordinate on it.
pub fn symmetry_plane(points: &[Point3], grid: &SpatialGrid<'_>) -> (usize, f32) {
    let n = points.len().max(1) as f64;
    let centroid: [f32; 3] = [0, 1, 2].map(|axis| (points.iter().map(|p| f64::from(p[axis])).sum::<f64>() / n) as f32);
    // Every 8th point: the plane is a coarse choice, and 256 of 2,048 points make it.
    let probes: Vec<Point3> = points.iter().step_by(8).copied().collect();
    let distance = |axis: usize| -> f64 {
        probes
            .iter()
            .map(|&p| {
                let mirrored = reflect(p, axis, centroid[axis]);
                grid.nearest(mirrored, 1).first().map_or(f64::INFINITY, |&(_, d2)| f64::from(d2).sqrt())
            })
            .sum()
    };
    let axis = (0..3).map(|axis| (axis, distance(axis))).min_by(|a, b| a.1.total_cmp(&b.1)).map_or(0, |(axis, _)| axis);
    (axis, centroid[axis])
}

fn reflect(mut p: Point3, axis: usize, plane: f32) -> Point3 {
    p[axis] = 2.0 * plane - p[axis];
    p
}

/// Per point of `shape`, the point nearest its mirror image across the shape's plane of
/// symmetry: what the labels are compared through (it does not depend on them, so it is
/// found once per shape however many merges follow).
fn mirror_points(shape: &ShapeRecord) -> Vec<usize> {
    let grid = SpatialGrid::new(&shape.points, 0.05);
    let (axis, plane) = symmetry_plane(&shape.points, &grid);
    shape
        .points
        .iter()
        .enumerate()
        .map(|(i, &point)| grid.nearest(reflect(point, axis, plane), 1).first().map_or(i, |&(n, _)| n as usize))
        .collect()
}

/// Per label of one shape (`0..k`), whether it is used, and the share of its points whose
/// mirror image (`mirrors`, from [`mirror_points`]) carries each other label: `shares[a][b]`.
fn mirror_shares(mirrors: &[usize], labels: &[i32], k: usize) -> (Vec<bool>, Vec<Vec<f64>>) {
    let mut counts = vec![0usize; k];
    let mut landed = vec![vec![0usize; k]; k];
    for (&mirror, &label) in mirrors.iter().zip(labels) {
        let (from, to) = (label as usize, labels[mirror] as usize);
        counts[from] += 1;
        landed[from][to] += 1;
    }
    let total = labels.len().max(1) as f64;
    let used = counts.iter().map(|&c| c as f64 / total >= USED_LABEL_SHARE).collect();
    let shares = landed
        .iter()
        .zip(&counts)
        .map(|(row, &count)| row.iter().map(|&l| l as f64 / count.max(1) as f64).collect())
        .collect();
    (used, shares)
}

/// `labels` (per shape of `shapes`, in `0..k`) with every two labels that are mirror images
/// ([`MIRRORED_SHARE`]) made one, the pair of the highest share first, again from there
/// (`from` keeps its number, unused); and the merges made, in order.
pub fn merge_mirrored_labels(
    shapes: &[ShapeRecord],
    mut labels: Vec<Vec<i32>>,
    k: usize,
) -> (Vec<Vec<i32>>, Vec<MirroredMerge>) {
    let mirrors: Vec<Vec<usize>> = shapes.iter().map(mirror_points).collect();
    let mut merges = Vec::new();
    loop {
        let per_shape: Vec<(Vec<bool>, Vec<Vec<f64>>)> =
            mirrors.iter().zip(&labels).map(|(mirrors, labels)| mirror_shares(mirrors, labels, k)).collect();
        let mut best: Option<MirroredMerge> = None;
        for into in 0..k {
            for from in into + 1..k {
                let both: Vec<f64> = per_shape
                    .iter()
                    .filter(|(used, _)| used[into] && used[from])
                    .map(|(_, shares)| shares[into][from].min(shares[from][into]))
                    .collect();
                if both.is_empty() {
                    continue;
                }
                let share = both.iter().sum::<f64>() / both.len() as f64;
                if share >= MIRRORED_SHARE && best.is_none_or(|b| share > b.share) {
                    best = Some(MirroredMerge { into: into as i32, from: from as i32, share, shapes: both.len() });
                }
            }
        }
        let Some(merge) = best else { break };
        for row in &mut labels {
            for label in row.iter_mut().filter(|l| **l == merge.from) {
                *label = merge.into;
            }
        }
        merges.push(merge);
    }
    (labels, merges)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plank along x at y = 0 with two wings along ±z, a fin on top at the tail (x > 0.6),
    /// mirror-symmetric across z = 0; `stretch` scales x (so the shapes of a set differ).
    fn airplane(shape_id: &str, stretch: f32) -> ShapeRecord {
        let mut points = Vec::new();
        for i in 0..40 {
            for j in 0..6 {
                let x = (i as f32 / 39.0 * 2.0 - 1.0) * stretch;
                let z = (j as f32 / 5.0 - 0.5) * 0.2;
                points.push([x, 0.0, z]); // body
            }
        }
        for i in 0..12 {
            for j in 0..20 {
                let x = (i as f32 / 11.0 - 0.5) * 0.4 * stretch;
                let z = 0.15 + j as f32 / 19.0 * 0.8;
                points.push([x, 0.0, z]); // left wing
                points.push([x, 0.0, -z]); // right wing
            }
        }
        for i in 0..10 {
            for j in 0..6 {
                points.push([(0.6 + i as f32 * 0.04) * stretch, 0.05 + j as f32 * 0.05, 0.0]); // fin
            }
        }
        let mut shape = ShapeRecord::example("airplane", shape_id);
        shape.source_index = vec![0; points.len()];
        shape.points = points;
        shape
    }

    /// Labels of [`airplane`]'s points: body 0, left wing `left`, right wing `right`, fin 3.
    fn labelled(shape: &ShapeRecord, left: i32, right: i32) -> Vec<i32> {
        shape
            .points
            .iter()
            .map(|p| match p {
                [_, y, _] if *y > 0.0 => 3,
                [_, _, z] if *z >= 0.15 => left,
                [_, _, z] if *z <= -0.15 => right,
                _ => 0,
            })
            .collect()
    }

    #[test]
    fn a_part_cut_into_its_mirror_halves_is_made_one_and_nothing_else() {
        let shapes: Vec<ShapeRecord> = (0..3).map(|i| airplane(&format!("a{i}"), 1.0 + 0.2 * i as f32)).collect();
        for shape in &shapes {
            let grid = SpatialGrid::new(&shape.points, 0.05);
            assert_eq!(symmetry_plane(&shape.points, &grid).0, 2, "the wings span z");
        }
        let split: Vec<Vec<i32>> = shapes.iter().map(|s| labelled(s, 1, 2)).collect();
        let (merged, merges) = merge_mirrored_labels(&shapes, split, 4);
        assert_eq!(merges.len(), 1, "{merges:?}");
        assert_eq!((merges[0].into, merges[0].from, merges[0].shapes), (1, 2, 3));
        assert!(merges[0].share > 0.9, "{merges:?}");
        assert_eq!(merged, shapes.iter().map(|s| labelled(s, 1, 1)).collect::<Vec<_>>());
        // The truth (both wings one label) has no two labels to merge: the body, the wings
        // and the fin are each their own mirror image.
        let whole: Vec<Vec<i32>> = shapes.iter().map(|s| labelled(s, 1, 1)).collect();
        let (same, none) = merge_mirrored_labels(&shapes, whole.clone(), 4);
        assert!(none.is_empty(), "{none:?}");
        assert_eq!(same, whole);
    }

    #[test]
    fn halves_that_are_not_mirror_images_stay_apart() {
        // The body cut into a front (x < 0) and a rear half: a consistent cut, but across
        // x = 0 the airplane is not symmetric, and across z = 0 each half is its own image.
        let shapes: Vec<ShapeRecord> = (0..3).map(|i| airplane(&format!("a{i}"), 1.0 + 0.2 * i as f32)).collect();
        let cut: Vec<Vec<i32>> = shapes
            .iter()
            .map(|s| {
                labelled(s, 1, 1)
                    .into_iter()
                    .zip(&s.points)
                    .map(|(l, p)| if l == 0 && p[0] > 0.0 { 2 } else { l })
                    .collect()
            })
            .collect();
        let (labels, merges) = merge_mirrored_labels(&shapes, cut.clone(), 4);
        assert!(merges.is_empty(), "{merges:?}");
        assert_eq!(labels, cut);
    }
}
