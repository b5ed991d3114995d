//! Training samples of the prior: every part of every inconsistent segmentation (PSB human
//! segmentations, components) of a category, as (shape, clean indicator).
//!
//! Ground-truth segmentations are never used: the prior must learn from weak, inconsistent
//! labels only, so that evaluating co-segmentation against the ground truth stays honest.
use coseg_store::{Dataset, SegmentationKind, ShapeRecord};

use crate::PriorError;

/// One part of one segmentation of one shape.
#[derive(Debug, Clone, PartialEq)]
pub struct PartSample {
    /// Index into `TrainingSet::shapes`.
    pub shape: usize,
    pub segmentation_id: String,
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
    /// All parts with at least `min_points` points (tiny parts carry no shape information),
    /// from the category's human and component segmentations of the shapes `keep` accepts
    /// (training leaves the held-out shapes out, evaluation keeps only them).
    pub fn from_dataset(
        dataset: &Dataset,
        category: &str,
        min_points: usize,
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
            for label in labels {
                let indicator: Vec<bool> = seg.point_labels.iter().map(|&l| l == label).collect();
                let size = indicator.iter().filter(|&&b| b).count();
                // A part covering the whole shape teaches nothing about parts.
                if size >= min_points && size < indicator.len() {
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

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_store::{DatasetWriter, Location, Manifest, SegmentationRecord};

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
        let set = TrainingSet::from_dataset(&ds, "Chair", 2, &|_| true).unwrap();
        // human-0 gives parts 0 and 1 (part 2 is below min_points); gt is never used; b's
        // single component covers the whole shape; its label-free cut gives two parts.
        let labels: Vec<(&str, i32)> = set.samples.iter().map(|s| (s.segmentation_id.as_str(), s.label)).collect();
        assert_eq!(labels, vec![("human-0", 0), ("human-0", 1), ("geometric-2", 0), ("geometric-2", 1)]);
        assert_eq!(set.samples[1].indicator, vec![false, false, true, true, true, false]);
        let held_out = TrainingSet::from_dataset(&ds, "chair", 2, &|id| id != "a").unwrap();
        assert!(held_out.samples.iter().all(|s| s.segmentation_id == "geometric-2"));
        let held_out = TrainingSet::from_dataset(&ds, "chair", 2, &|_| false).unwrap_err();
        assert!(held_out.to_string().contains("no human or component segmentations"), "{held_out}");
    }
}
