//! A category's batches stitched into one label space, written as its final labels, scored.
use super::*;

impl Stages {
    /// Stitches the category's finished batches (keeping the label space of an earlier
    /// stitch for the batches it had), writes the final labels and evaluates them.
    pub fn stitch(&mut self, category: &str) -> Result<CategorySummary, JobError> {
        let plan = self.plan(category)?;
        let mut batch_labels = Vec::with_capacity(plan.batches.len());
        let mut keys = Vec::with_capacity(plan.batches.len());
        for index in 0..plan.batches.len() {
            let (ids, batch_key, at) = self.batch_location(category, index)?;
            batch_labels.push(read_batch(&at, category, &ids)?);
            keys.push(batch_key);
        }
        let final_at = self.layout.final_labels(&CategoryKey::of(category));
        let fixed: Vec<Option<Vec<usize>>> = match StitchFile::read(&final_at)? {
            Some(record) => keys
                .iter()
                .map(|k| record.batch_keys.iter().position(|old| old == k).map(|i| record.maps[i].clone()))
                .collect(),
            None => Vec::new(),
        };
        let k = self.presets.k;
        let stitched = stitch_with_fixed(&plan, &batch_labels, k, &fixed)?;
        let dataset = self.dataset()?;
        let shapes = dataset.read_shapes(category)?;
        write_stitched(&final_at, shapes, category, &stitched, &plan, keys)?;

        let has_truth = dataset.read_segmentations(category)?.iter().any(|s| s.kind == SegmentationKind::GroundTruth);
        let score = if has_truth {
            let report =
                coseg_eval::evaluate(&Dataset::open(&final_at)?, &dataset, &coseg_eval::EvalOptions::default())?;
            report.categories.values().next().map(|c| (c.ri_error, c.accuracy, c.miou))
        } else {
            None
        };
        let mut used: Vec<i32> = stitched.labels.iter().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        let parts = coseg_eval::part_counts(
            plan.shape_ids.iter().map(String::as_str).zip(stitched.labels.iter().map(Vec::as_slice)),
        );
        Ok(CategorySummary {
            category: category.to_string(),
            shapes: plan.shape_ids.len(),
            batches: plan.batches.len(),
            batches_reused: 0,
            consistency: stitched.consistency,
            low_overlaps: stitched.overlaps.iter().filter(|o| o.low).count(),
            labels_used: used.len(),
            ri_error: score.map(|s| s.0),
            accuracy: score.and_then(|s| s.1),
            miou: score.and_then(|s| s.2),
            parts_per_shape: parts.parts_per_shape,
            warnings: parts.warnings,
        })
    }
}

/// A finished batch's labels, in the batch's shape order.
fn read_batch(at: &Location, category: &str, ids: &[String]) -> Result<BatchLabels, JobError> {
    let ds = Dataset::open(at)?;
    let mut by_id: HashMap<String, Vec<i32>> = ds
        .read_segmentations(category)?
        .into_iter()
        .filter(|s| s.kind == SegmentationKind::Predicted)
        .map(|s| (s.shape_id, s.point_labels))
        .collect();
    let shapes = ids
        .iter()
        .map(|id| {
            by_id.remove(id).ok_or_else(|| stage_error("stitch", format!("{}: no labels for shape '{id}'", at.url())))
        })
        .collect::<Result<_, _>>()?;
    Ok(BatchLabels { shapes })
}

fn write_stitched(
    at: &Location,
    shapes: Vec<ShapeRecord>,
    category: &str,
    stitched: &Stitched,
    plan: &OverlapPlan,
    batch_keys: Vec<String>,
) -> Result<(), JobError> {
    let by_id: HashMap<&str, &Vec<i32>> = plan.shape_ids.iter().map(String::as_str).zip(&stitched.labels).collect();
    let mut writer = DatasetWriter::create(at)?;
    let count = shapes.len();
    for shape in shapes {
        let labels = by_id
            .get(shape.shape_id.as_str())
            .ok_or_else(|| stage_error("stitch", format!("shape '{}' is in no batch", shape.shape_id)))?;
        writer.add_segmentation(SegmentationRecord {
            category: shape.category.clone(),
            shape_id: shape.shape_id.clone(),
            segmentation_id: "stitched".into(),
            kind: SegmentationKind::Predicted,
            point_labels: (*labels).clone(),
            element_labels: None,
            label_names: None,
            provenance: None,
        })?;
        writer.add_shape(shape)?;
    }
    let provenance = serde_json::json!({"stage": "stitch", "category": category, "shapes": count});
    writer.commit(Manifest { produced_by: provenance, ..Manifest::default() })?;
    StitchFile {
        layout_version: RunLayout::VERSION,
        plan: plan.clone(),
        batch_keys,
        maps: stitched.maps.clone(),
        overlaps: stitched.overlaps.clone(),
        consistency: stitched.consistency,
    }
    .write(at)?;
    Ok(())
}
