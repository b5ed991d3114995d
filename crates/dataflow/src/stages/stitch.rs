//! A category's batches stitched into one label space, written as its final labels, scored.
use super::*;

impl Stages {
    /// Stitches the category's finished batches (keeping the label space of an earlier
    /// stitch for the batches it had), writes the final labels and evaluates them.
    pub fn stitch(&mut self, category: &str) -> Result<CategorySummary, JobError> {
        let plan = self.plan(category)?;
        let mut batch_labels = Vec::with_capacity(plan.batches.len());
        let mut keys = Vec::with_capacity(plan.batches.len());
        let mut mirrored_batches = 0;
        for index in 0..plan.batches.len() {
            let (ids, batch_key, at) = self.batch_location(category, index)?;
            batch_labels.push(read_batch(&at, category, &ids)?);
            keys.push(batch_key);
            let result = coseg_cosegment::BatchResultFile::read(&at)?;
            mirrored_batches += usize::from(result.is_some_and(|file| !file.result.mirrored.is_empty()));
        }
        let final_at = self.layout.final_labels(&CategoryKey::of(category));
        let fixed: Vec<Option<Vec<usize>>> = match StitchFile::read(&final_at)? {
            Some(record) => keys
                .iter()
                .map(|k| record.batch_keys.iter().position(|old| old == k).map(|i| record.maps[i].clone()))
                .collect(),
            None => Vec::new(),
        };
        let k = self.presets.k(category)?;
        let stitched = stitch_with_fixed(&plan, &batch_labels, k, &fixed)?;
        let record = StitchFile {
            layout_version: RunLayout::VERSION,
            plan: (*plan).clone(),
            batch_keys: keys,
            maps: stitched.maps.clone(),
            overlaps: stitched.overlaps.clone(),
            consistency: stitched.consistency,
        };
        record.write(&final_at)?;
        let labels: HashMap<String, Vec<i32>> = plan.shape_ids.iter().cloned().zip(stitched.labels).collect();
        Ok(CategorySummary { mirrored_batches, ..self.write_final(category, &record, &labels, &[])? })
    }

    /// Joins the stitched labels and those the category's model gave the shapes outside the
    /// batches into the category's final labels, and scores them.
    pub fn finish(&mut self, category: &str) -> Result<CategorySummary, JobError> {
        let final_at = self.layout.final_labels(&CategoryKey::of(category));
        let record = StitchFile::read(&final_at)?
            .ok_or_else(|| stage_error("finish", format!("{}: no stitch record", final_at.url())))?;
        let mut stitched = model::read_labels(&Dataset::open(&final_at)?, category, Some(model::STITCHED))?;
        // Shapes the refinement co-segmented take their stitched labels over the model's.
        let refined = self.refined_labels(category, &record)?;
        let (refined_shapes, refined_batches) = (refined.len(), self.refined_plan_batches(category)?);
        stitched.extend(refined);
        let by_model: Vec<ShapeLabels> =
            self.model_labels(category)?.into_iter().filter(|s| !stitched.contains_key(&s.shape_id)).collect();
        let mut summary = self.write_final(category, &record, &stitched, &by_model)?;
        summary.batches = summary.batches.max(refined_batches);
        summary.model = Some(ModelSummary { refined: refined_shapes, ..self.model_summary(category, &by_model)? });
        Ok(summary)
    }

    /// Writes the category's final labels (each shape's stitched labels, or else the model's,
    /// with its confidence) and scores them against the ground truth where there is one.
    fn write_final(
        &mut self,
        category: &str,
        record: &StitchFile,
        stitched: &HashMap<String, Vec<i32>>,
        by_model: &[ShapeLabels],
    ) -> Result<CategorySummary, JobError> {
        let final_at = self.layout.final_labels(&CategoryKey::of(category));
        let modelled: HashMap<&str, &ShapeLabels> = by_model.iter().map(|s| (s.shape_id.as_str(), s)).collect();
        let dataset = self.dataset()?;
        let mut writer = DatasetWriter::create(&final_at)?;
        let mut written: Vec<(String, Vec<i32>)> = Vec::new();
        // One shape part at a time (the writer flushes its own parts as it goes): memory stays
        // flat in the category's size.
        for part in 0..dataset.category(category)?.shape_parts.len() {
            for shape in dataset.read_shape_part(category, part)? {
                let segmentation = match (stitched.get(&shape.shape_id), modelled.get(shape.shape_id.as_str())) {
                    (Some(labels), _) => SegmentationRecord {
                        category: shape.category.clone(),
                        shape_id: shape.shape_id.clone(),
                        segmentation_id: model::STITCHED.into(),
                        kind: SegmentationKind::Predicted,
                        point_labels: labels.clone(),
                        element_labels: None,
                        label_names: None,
                        provenance: None,
                    },
                    (None, Some(by_model)) => by_model.segmentation(&shape.category),
                    // The model labels it in the next stages.
                    (None, None) if self.job.model.is_some() => continue,
                    (None, None) => {
                        return Err(stage_error("stitch", format!("shape '{}' is in no batch", shape.shape_id)));
                    }
                };
                written.push((shape.shape_id.clone(), segmentation.point_labels.clone()));
                writer.add_segmentation(segmentation)?;
                writer.add_shape(shape)?;
            }
        }
        let provenance = serde_json::json!({"stage": "stitch", "category": category, "shapes": written.len()});
        writer.commit(Manifest { produced_by: provenance, ..Manifest::default() })?;

        let mut summary = summarised(category, &final_at, &dataset, &written)?;
        summary.batches = record.plan.batches.len();
        summary.consistency = record.consistency;
        summary.low_overlaps = record.overlaps.iter().filter(|o| o.low).count();
        Ok(summary)
    }
}

/// A category's summary from its final labels at `final_at` (`written`: each shape's labels,
/// as written there): the labels and parts per shape they use, the warnings of a collapse,
/// and their score against `dataset`'s ground truth where it has one. The stitch fills in
/// its batches and overlaps; the seeds' vote, its runs'.
pub(crate) fn summarised(
    category: &str,
    final_at: &Location,
    dataset: &Dataset,
    written: &[(String, Vec<i32>)],
) -> Result<CategorySummary, JobError> {
    let has_truth = dataset.read_segmentations(category)?.iter().any(|s| s.kind == SegmentationKind::GroundTruth);
    let score = if has_truth {
        let report = coseg_eval::evaluate(&Dataset::open(final_at)?, dataset, &coseg_eval::EvalOptions::default())?;
        report.categories.values().next().map(|c| (c.ri_error, c.accuracy, c.miou))
    } else {
        None
    };
    let mut used: Vec<i32> = written.iter().flat_map(|(_, l)| l.iter().copied()).collect();
    used.sort_unstable();
    used.dedup();
    let parts = coseg_eval::part_counts(written.iter().map(|(id, l)| (id.as_str(), l.as_slice())));
    Ok(CategorySummary {
        category: category.to_string(),
        shapes: written.len(),
        batches: 0,
        batches_reused: 0,
        consistency: 0.0,
        low_overlaps: 0,
        labels_used: used.len(),
        ri_error: score.map(|s| s.0),
        accuracy: score.and_then(|s| s.1),
        miou: score.and_then(|s| s.2),
        parts_per_shape: parts.parts_per_shape,
        warnings: parts.warnings,
        model: None,
        vote: None,
        merges: Vec::new(),
        mirrored_batches: 0,
    })
}

/// A finished batch's labels, in the batch's shape order.
pub(super) fn read_batch(at: &Location, category: &str, ids: &[String]) -> Result<BatchLabels, JobError> {
    let mut by_id = model::read_labels(&Dataset::open(at)?, category, None)?;
    let shapes = ids
        .iter()
        .map(|id| {
            by_id.remove(id).ok_or_else(|| stage_error("stitch", format!("{}: no labels for shape '{id}'", at.url())))
        })
        .collect::<Result<_, _>>()?;
    Ok(BatchLabels { shapes })
}
