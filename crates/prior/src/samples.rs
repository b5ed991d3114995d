//! Training samples of the prior: every part of every inconsistent segmentation (PSB human
//! segmentations, components) of a category, as (shape, clean indicator).
//!
//! Ground-truth segmentations are never used: the prior must learn from weak, inconsistent
//! labels only, so that evaluating co-segmentation against the ground truth stays honest.
use coseg_geometry::DisjointSets;
use coseg_store::{Dataset, SegmentationKind, ShapeRecord};

use crate::{PartRules, PriorError};

/// One part of one segmentation of one shape.
#[derive(Debug, Clone, PartialEq)]
pub struct PartSample {
    /// Index into `TrainingSet::shapes`.
    pub shape: usize,
    pub segmentation_id: String,
    /// The part's label in its segmentation; a union of copies has `-1 - g` for its group `g`.
    pub label: i32,
    /// The clean indicator, one bool per point.
    pub indicator: Vec<bool>,
}

#[derive(Debug, Clone)]
pub struct TrainingSet {
    pub shapes: Vec<ShapeRecord>,
    pub samples: Vec<PartSample>,
}

impl TrainingSet {
    /// All parts that `rules` accept (at least `min_points` points: tiny parts carry no shape
    /// information; and the unions of copies when asked), from the category's human, component
    /// and geometric segmentations of the shapes `keep` accepts (training leaves the held-out
    /// shapes out, evaluation keeps only them).
    pub fn from_dataset(
        dataset: &Dataset,
        category: &str,
        rules: PartRules,
        keep: &dyn Fn(&str) -> bool,
    ) -> Result<Self, PriorError> {
        let mut shapes: Vec<ShapeRecord> = dataset.read_shapes(category)?;
        shapes.retain(|s| keep(&s.shape_id));
        let index: std::collections::HashMap<String, usize> =
            shapes.iter().enumerate().map(|(i, s)| (s.shape_id.clone(), i)).collect();
        let mut samples = Vec::new();
        for seg in dataset.read_segmentations(category)? {
            if !matches!(seg.kind, SegmentationKind::Human | SegmentationKind::Component | SegmentationKind::Geometric)
            {
                continue;
            }
            let Some(&shape) = index.get(&seg.shape_id) else { continue };
            let mut labels: Vec<i32> = seg.point_labels.clone();
            labels.sort_unstable();
            labels.dedup();
            let parts: Vec<(i32, Vec<bool>)> =
                labels.iter().map(|&label| (label, seg.point_labels.iter().map(|&l| l == label).collect())).collect();
            // People and component collections cut repeated parts one by one; a label-free cut
            // into 4–8 regions does not, and the regions it finds alike are slices of one
            // part (the MeshCNN vases' cuts with their unions: 0.309 → 0.344 on edges over two
            // seeds, bench/README.md).
            let unions: Vec<(i32, Vec<bool>)> = if rules.unions_of_copies && seg.kind != SegmentationKind::Geometric {
                let indicators: Vec<&[bool]> = parts.iter().map(|(_, p)| p.as_slice()).collect();
                copy_groups(&shapes[shape].points, &indicators)
                    .iter()
                    .enumerate()
                    .map(|(g, members)| {
                        let union =
                            (0..seg.point_labels.len()).map(|i| members.iter().any(|&m| parts[m].1[i])).collect();
                        (-1 - g as i32, union)
                    })
                    .collect()
            } else {
                Vec::new()
            };
            for (label, indicator) in parts.into_iter().chain(unions) {
                let size = indicator.iter().filter(|&&b| b).count();
                // A part covering the whole shape teaches nothing about parts.
                if size >= rules.min_points && size < indicator.len() {
                    samples.push(PartSample { shape, segmentation_id: seg.segmentation_id.clone(), label, indicator });
                }
            }
        }
        if samples.is_empty() {
            return Err(PriorError::NoSegmentations { category: category.to_string() });
        }
        Ok(Self { shapes, samples })
    }
}

/// Parts whose point counts differ by at most this factor can be copies.
const COPY_SIZE_RATIO: f64 = 1.3;
/// Parts whose extents along each axis differ by at most this share of the larger (plus
/// `COPY_EXTENT_SLACK` in the unit ball, for thin parts) can be copies.
const COPY_EXTENT_SHARE: f32 = 0.25;
const COPY_EXTENT_SLACK: f32 = 0.02;

/// The groups of two or more parts of one segmentation that are copies of one another, each
/// as the indices of its parts in `parts` (indicators over `points`), in the order of their
/// first part: two parts are copies when their point counts and their extents along each
/// axis agree (a chair's four legs, its two arms, a table's legs; symmetric copies under a
/// reflection or a translation have both), and a group is what copies link, directly or
/// through others. The tolerances were set once, before any prior was trained with them.
fn copy_groups(points: &[[f32; 3]], parts: &[&[bool]]) -> Vec<Vec<usize>> {
    let summaries: Vec<Option<(usize, [f32; 3])>> = parts
        .iter()
        .map(|part| {
            let mut lo = [f32::INFINITY; 3];
            let mut hi = [f32::NEG_INFINITY; 3];
            let mut count = 0;
            for (p, _) in points.iter().zip(part.iter()).filter(|&(_, &inside)| inside) {
                count += 1;
                for k in 0..3 {
                    lo[k] = lo[k].min(p[k]);
                    hi[k] = hi[k].max(p[k]);
                }
            }
            (count > 0).then(|| (count, [0, 1, 2].map(|k| hi[k] - lo[k])))
        })
        .collect();
    let copies = |a: (usize, [f32; 3]), b: (usize, [f32; 3])| {
        let (small, large) = (a.0.min(b.0) as f64, a.0.max(b.0) as f64);
        large <= small * COPY_SIZE_RATIO
            && (0..3).all(|k| (a.1[k] - b.1[k]).abs() <= COPY_EXTENT_SHARE * a.1[k].max(b.1[k]) + COPY_EXTENT_SLACK)
    };
    let mut sets = DisjointSets::new(parts.len());
    for a in 0..parts.len() {
        for b in a + 1..parts.len() {
            if let (Some(sa), Some(sb)) = (summaries[a], summaries[b])
                && copies(sa, sb)
            {
                sets.join(a, b);
            }
        }
    }
    let mut groups = sets.groups();
    groups.retain(|g| g.len() >= 2);
    groups
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_store::{DatasetWriter, Location, Manifest, SegmentationRecord};

    const RULES: PartRules = PartRules { min_points: 2, unions_of_copies: false };

    fn seg(id: &str, sid: &str, kind: SegmentationKind, labels: Vec<i32>) -> SegmentationRecord {
        SegmentationRecord {
            category: "chair".into(),
            shape_id: id.into(),
            segmentation_id: sid.into(),
            kind,
            point_labels: labels,
            element_labels: None,
            label_names: None,
            provenance: None,
        }
    }

    #[test]
    fn parts_of_inconsistent_segmentations_only() {
        let root = Location::parse("memory://prior-samples/ds").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        for id in ["a", "b"] {
            let mut shape = ShapeRecord::example("chair", id);
            shape.points = vec![[0.0; 3]; 6];
            shape.source_index = vec![0; 6];
            w.add_shape(shape).unwrap();
        }
        w.add_segmentation(seg("a", "human-0", SegmentationKind::Human, vec![0, 0, 1, 1, 1, 2])).unwrap();
        w.add_segmentation(seg("a", "gt", SegmentationKind::GroundTruth, vec![5, 5, 5, 6, 6, 6])).unwrap();
        w.add_segmentation(seg("b", "components", SegmentationKind::Component, vec![3, 3, 3, 3, 3, 3])).unwrap();
        w.add_segmentation(seg("b", "geometric-2", SegmentationKind::Geometric, vec![0, 0, 0, 0, 1, 1])).unwrap();
        w.commit(Manifest::default()).unwrap();
        let ds = Dataset::open(&root).unwrap();
        let set = TrainingSet::from_dataset(&ds, "Chair", RULES, &|_| true).unwrap();
        // human-0 gives parts 0 and 1 (part 2 is below min_points); gt is never used; b's
        // single component covers the whole shape; its label-free cut gives two parts.
        let labels: Vec<(&str, i32)> = set.samples.iter().map(|s| (s.segmentation_id.as_str(), s.label)).collect();
        assert_eq!(labels, vec![("human-0", 0), ("human-0", 1), ("geometric-2", 0), ("geometric-2", 1)]);
        assert_eq!(set.samples[1].indicator, vec![false, false, true, true, true, false]);
        let held_out = TrainingSet::from_dataset(&ds, "chair", RULES, &|id| id != "a").unwrap();
        assert!(held_out.samples.iter().all(|s| s.segmentation_id == "geometric-2"));
        let held_out = TrainingSet::from_dataset(&ds, "chair", RULES, &|_| false).unwrap_err();
        assert!(held_out.to_string().contains("no human or component segmentations"), "{held_out}");
    }

    #[test]
    fn copies_of_a_part_are_also_trained_on_as_one_part() {
        // Four legs of three points each (extents 0, 0.4, 0 at four corners), a seat and a
        // back of six points each (the seat flat in y, the back flat in z).
        let mut points: Vec<[f32; 3]> = Vec::new();
        let mut labels: Vec<i32> = Vec::new();
        for (leg, (x, z)) in [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)].into_iter().enumerate() {
            for y in [-1.0, -0.8, -0.6] {
                points.push([x, y, z]);
                labels.push(leg as i32);
            }
        }
        for (x, z) in [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5), (0.0, 0.0), (0.0, 0.5)] {
            points.push([x, -0.5, z]);
            labels.push(4);
        }
        for (x, y) in [(-0.5, -0.4), (0.5, -0.4), (-0.5, 0.5), (0.5, 0.5), (0.0, 0.0), (0.0, 0.5)] {
            points.push([x, y, -0.5]);
            labels.push(5);
        }
        let indicators: Vec<Vec<bool>> = (0..6).map(|part| labels.iter().map(|&l| l == part).collect()).collect();
        let parts: Vec<&[bool]> = indicators.iter().map(Vec::as_slice).collect();
        assert_eq!(copy_groups(&points, &parts), vec![vec![0, 1, 2, 3]]);
        // A leg twice as tall is no copy of the others.
        let mut longer = points.clone();
        longer[2][1] = -0.2;
        assert_eq!(copy_groups(&longer, &parts), vec![vec![1, 2, 3]]);

        let root = Location::parse("memory://prior-samples/copies").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        let mut shape = ShapeRecord::example("chair", "a");
        shape.source_index = vec![0; points.len()];
        shape.points = points;
        w.add_shape(shape).unwrap();
        w.add_segmentation(seg("a", "human-0", SegmentationKind::Human, labels.clone())).unwrap();
        w.commit(Manifest::default()).unwrap();
        let ds = Dataset::open(&root).unwrap();
        let rules = PartRules { min_points: 4, unions_of_copies: true };
        let set = TrainingSet::from_dataset(&ds, "chair", rules, &|_| true).unwrap();
        // Each leg is under min_points; their union is not.
        let got: Vec<(i32, usize)> =
            set.samples.iter().map(|s| (s.label, s.indicator.iter().filter(|&&b| b).count())).collect();
        assert_eq!(got, vec![(4, 6), (5, 6), (-1, 12)]);
        assert!(
            set.samples[2].indicator[..12].iter().all(|&b| b) && !set.samples[2].indicator[12..].iter().any(|&b| b)
        );
        let without =
            TrainingSet::from_dataset(&ds, "chair", PartRules { unions_of_copies: false, ..rules }, &|_| true);
        assert_eq!(without.unwrap().samples.len(), 2);
        // A label-free cut's alike regions are not joined.
        let root = Location::parse("memory://prior-samples/copies-cut").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        w.add_shape(set.shapes[0].clone()).unwrap();
        w.add_segmentation(seg("a", "geometric-6", SegmentationKind::Geometric, labels)).unwrap();
        w.commit(Manifest::default()).unwrap();
        let cuts = TrainingSet::from_dataset(&Dataset::open(&root).unwrap(), "chair", rules, &|_| true).unwrap();
        assert_eq!(cuts.samples.iter().map(|s| s.label).collect::<Vec<_>>(), vec![4, 5]);
    }
}
