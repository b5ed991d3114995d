//! A category model (`[model]`): distilled from the stitched labels of the category's batches,
//! it labels every shape no batch holds (outside `[batches] sample`, or brought by `--add`),
//! one shape part of the dataset per task, and the category's final labels join both.
use coseg_model::{CategoryModel, DistilOptions, ModelFile, ShapeLabels, distil};

use super::*;
use crate::ModelStage;
use crate::files::ModelLabelsFile;

/// What the category model did for a category, in its summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    /// Shapes whose labels the model learnt (the stitched labels of its batches).
    pub trained_on: usize,
    /// Share of those shapes' points the model labels as the stitch did.
    pub agreement: f64,
    /// Shapes labelled by the model (in no batch).
    pub labelled: usize,
    /// Their mean confidence (the model's mean probability of the labels it gave).
    pub mean_confidence: Option<f64>,
    /// The least confident of them, lowest first.
    pub least_confident: Vec<(String, f64)>,
    /// Shapes the model was unsure of (`[model] refine_below`) that new batches co-segmented.
    #[serde(default)]
    pub refined: usize,
}

/// The segmentation id of the labels the stitch gave.
pub(crate) const STITCHED: &str = "stitched";

impl Stages {
    /// The key of the category's model: its stage settings and presets, and the keys and
    /// label maps of the batches that feed it (the stitched labels it learns).
    fn model_key(&mut self, category: &str) -> Result<(String, Vec<String>), JobError> {
        let Some(stage) = self.job.model.clone() else {
            return Err(stage_error("model", "the job has no [model]"));
        };
        let presets = self.model_presets(category)?;
        let plan = self.plan(category)?;
        let feeding = stage.batches.unwrap_or(plan.batches.len()).min(plan.batches.len());
        let stitch = StitchFile::read(&self.layout.final_labels(&CategoryKey::of(category)))?
            .ok_or_else(|| stage_error("model", format!("{category} is not stitched")))?;
        // What the model learns from and how; not what is done with its labels afterwards.
        let learning = ModelStage { refine_below: None, ..stage };
        let mut parts = vec![
            serde_json::to_string(&learning).map_err(|e| stage_error("model", e.to_string()))?,
            presets.prior_text.clone(),
            presets.coseg_text.clone(),
            presets.k().to_string(),
            format!("threads per task:{}", self.job.compute.threads_per_task),
        ];
        for index in 0..feeding {
            let map =
                stitch.maps.get(index).ok_or_else(|| stage_error("model", format!("no map for batch {index}")))?;
            parts.push(format!("{}:{map:?}", stitch.batch_keys.get(index).cloned().unwrap_or_default()));
        }
        let refs: Vec<&str> = parts.iter().map(String::as_str).collect();
        let ids: Vec<String> = {
            let mut seen = std::collections::BTreeSet::new();
            plan.batches[..feeding]
                .iter()
                .flatten()
                .filter(|&&s| seen.insert(s))
                .map(|&s| plan.shape_ids[s].clone())
                .collect()
        };
        Ok((key(&refs), ids))
    }

    pub(super) fn model_presets(&self, category: &str) -> Result<coseg_model::ModelPresets, JobError> {
        self.presets.model(category)?.ok_or_else(|| stage_error("model", "the job has no [model]"))
    }

    /// Distils (or reuses) the category's model; returns how, and the number of shape parts
    /// of the category the labelling stage goes through.
    pub fn distil(&mut self, category: &str) -> Result<(StageOutcome, usize), JobError> {
        let (model_key, ids) = self.model_key(category)?;
        let at = self.layout.model(&CategoryKey::of(category));
        let parts = self.dataset()?.category(category)?.shape_parts.len();
        let found = ModelFile::read(&at)?;
        let why = match &found {
            Some(file) if file.key == model_key => return Ok((StageOutcome::Reused, parts)),
            Some(_) => "its inputs changed (other batches, labels or settings)".to_string(),
            None => "not made yet".to_string(),
        };
        let stage = self.job.model.clone().ok_or_else(|| stage_error("model", "the job has no [model]"))?;
        let dataset = self.dataset()?;
        let shapes = dataset.read_shapes_of(category, &ids)?;
        let stitched = read_labels(
            &Dataset::open(&self.layout.final_labels(&CategoryKey::of(category)))?,
            category,
            Some(STITCHED),
        )?;
        let labels = shapes
            .iter()
            .map(|s| {
                stitched
                    .get(&s.shape_id)
                    .cloned()
                    .ok_or_else(|| stage_error("model", format!("shape '{}' has no stitched labels", s.shape_id)))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let options = DistilOptions {
            epochs: stage.epochs,
            learning_rate: stage.learning_rate,
            seed: self.presets.coseg.schedule.seed,
            key: model_key,
            label_names: None,
        };
        let model = distil(&self.model_presets(category)?, category, &shapes, &labels, &options)?;
        model.save(&at)?;
        self.models.remove(category);
        Ok((StageOutcome::Computed(why), parts))
    }

    /// The category's finished model, loaded once per worker and checked against the job.
    fn category_model(&mut self, category: &str) -> Result<Rc<CategoryModel>, JobError> {
        let (model_key, _) = self.model_key(category)?;
        if let Some(model) = self.models.get(category).filter(|m| m.file.key == model_key) {
            return Ok(model.clone());
        }
        let at = self.layout.model(&CategoryKey::of(category));
        let model = CategoryModel::load(&at)?;
        if model.file.key != model_key {
            return Err(stage_error("label", format!("{}: the model is not the one of this job's batches", at.url())));
        }
        let presets = self.model_presets(category)?;
        model.check_fits(at.url(), category, presets.k(), &presets.prior.name)?;
        let model = Rc::new(model);
        self.models.insert(category.to_string(), model.clone());
        Ok(model)
    }

    /// Where the model's labels of the category's shape parts go (keyed by the model and the
    /// dataset), and the file of each part there.
    fn model_labels_at(&mut self, category: &str) -> Result<(Location, Vec<String>), JobError> {
        let (model_key, _) = self.model_key(category)?;
        let labels_key = key(&[&model_key, &self.dataset_key()?]);
        let files = self.dataset()?.category(category)?.shape_parts.iter().map(|part| part_labels_file(part)).collect();
        Ok((self.layout.model_labels(&CategoryKey::of(category), &labels_key), files))
    }

    /// Labels, with the category's model, the shapes of one shape part that no batch holds;
    /// returns whether they were already labelled, and how many it labelled.
    pub fn label_part(&mut self, category: &str, part: usize) -> Result<(bool, usize), JobError> {
        let (at, files) = self.model_labels_at(category)?;
        let file =
            files.get(part).ok_or_else(|| stage_error("label", format!("{category} has no shape part {part}")))?;
        if let Some(done) = RunLayout::read_json::<ModelLabelsFile>(&at, file)? {
            return Ok((true, done.shapes.len()));
        }
        let plan = self.plan(category)?;
        let in_batches: std::collections::HashSet<&String> = plan.shape_ids.iter().collect();
        let shapes: Vec<ShapeRecord> = self
            .dataset()?
            .read_shape_part(category, part)?
            .into_iter()
            .filter(|s| !in_batches.contains(&s.shape_id))
            .collect();
        let labelled = if shapes.is_empty() { Vec::new() } else { self.category_model(category)?.label(&shapes)? };
        let count = labelled.len();
        let record = ModelLabelsFile { layout_version: RunLayout::VERSION, shapes: labelled };
        at.put(file, to_json("label", &record)?.into())?;
        Ok((false, count))
    }

    /// Every label the model gave the category's shapes (after the labelling stage).
    pub(super) fn model_labels(&mut self, category: &str) -> Result<Vec<ShapeLabels>, JobError> {
        let (at, files) = self.model_labels_at(category)?;
        let mut all = Vec::new();
        for file in &files {
            let record: ModelLabelsFile = RunLayout::read_json(&at, file)?
                .ok_or_else(|| stage_error("finish", format!("{}: not labelled", at.child(file).url())))?;
            all.extend(record.shapes);
        }
        Ok(all)
    }

    /// The category's summary over the stitched and the model's labels.
    pub(super) fn model_summary(&mut self, category: &str, labelled: &[ShapeLabels]) -> Result<ModelSummary, JobError> {
        let model = self.category_model(category)?;
        let least = coseg_model::least_confident(labelled.iter().map(|s| (s.shape_id.clone(), s.confidence)).collect());
        let mean =
            (!labelled.is_empty()).then(|| labelled.iter().map(|s| s.confidence).sum::<f64>() / labelled.len() as f64);
        Ok(ModelSummary {
            trained_on: model.file.training.shapes,
            agreement: model.file.training.agreement,
            labelled: labelled.len(),
            mean_confidence: mean,
            least_confident: least,
            refined: 0,
        })
    }
}

impl Stages {
    /// Where the plan extended by the refinement's batches is stored (keyed by the base plan,
    /// the model and the threshold, so the base plan and the model's key never change).
    fn refined_plan_file(&mut self, category: &str, threshold: f64) -> Result<String, JobError> {
        let base = self.plan_file(category)?;
        let (model_key, _) = self.model_key(category)?;
        let refined_key = key(&[&base, &model_key, &format!("refine below {threshold}")]);
        Ok(self.layout.plan_file(&CategoryKey::of(category), &refined_key))
    }

    /// Sends the shapes the model labelled with a confidence below `[model] refine_below` to
    /// new batches overlapping the old ones (the stored refinement, extended by shapes it
    /// does not hold yet); returns the plan's batch count before and after.
    pub fn refine(&mut self, category: &str) -> Result<(usize, usize), JobError> {
        let base = self.plan(category)?;
        let Some(threshold) = self.job.model.as_ref().and_then(|m| m.refine_below) else {
            return Ok((base.batches.len(), base.batches.len()));
        };
        let low: Vec<String> =
            self.model_labels(category)?.into_iter().filter(|s| s.confidence < threshold).map(|s| s.shape_id).collect();
        let file = self.refined_plan_file(category, threshold)?;
        let stored = self.read_plan(&file)?.unwrap_or_else(|| (*base).clone());
        let new: Vec<String> = low.into_iter().filter(|id| !stored.shape_ids.contains(id)).collect();
        let b = &self.job.batches;
        let plan = if new.is_empty() { stored } else { stored.extended(&new, b.size, b.overlap)? };
        if plan.batches.len() > base.batches.len() {
            self.layout.root().put(&file, to_json("refine", &plan)?.into())?;
        }
        let counts = (base.batches.len(), plan.batches.len());
        self.refined.insert(category.to_string(), Rc::new(plan));
        Ok(counts)
    }

    /// The plan that holds batch `index`: the category's, or for a refinement's batch the
    /// refined one (which starts with the category's batches).
    pub(super) fn plan_holding(&mut self, category: &str, index: usize) -> Result<Rc<OverlapPlan>, JobError> {
        let base = self.plan(category)?;
        if index < base.batches.len() {
            return Ok(base);
        }
        self.refined_plan(category)?.ok_or_else(|| stage_error("cosegment", format!("{category} has no batch {index}")))
    }

    /// The batches of the refined plan (0 without a refinement).
    pub(super) fn refined_plan_batches(&mut self, category: &str) -> Result<usize, JobError> {
        Ok(self.refined_plan(category)?.map_or(0, |p| p.batches.len()))
    }

    /// The refined plan, when the refinement added batches.
    fn refined_plan(&mut self, category: &str) -> Result<Option<Rc<OverlapPlan>>, JobError> {
        if let Some(plan) = self.refined.get(category) {
            return Ok(Some(plan.clone()));
        }
        let Some(threshold) = self.job.model.as_ref().and_then(|m| m.refine_below) else { return Ok(None) };
        let file = self.refined_plan_file(category, threshold)?;
        let Some(plan) = self.read_plan(&file)? else { return Ok(None) };
        let plan = Rc::new(plan);
        self.refined.insert(category.to_string(), plan.clone());
        Ok(Some(plan))
    }

    /// The stitched labels of the shapes the refinement's batches hold that the category's
    /// batches do not: the refined plan stitched with the category's batches' maps kept.
    pub(super) fn refined_labels(
        &mut self,
        category: &str,
        stitch: &StitchFile,
    ) -> Result<HashMap<String, Vec<i32>>, JobError> {
        let base = self.plan(category)?;
        let Some(plan) = self.refined_plan(category)?.filter(|p| p.batches.len() > base.batches.len()) else {
            return Ok(HashMap::new());
        };
        let mut batches = Vec::with_capacity(plan.batches.len());
        for index in 0..plan.batches.len() {
            let (ids, _, at) = self.batch_location(category, index)?;
            batches.push(super::stitch::read_batch(&at, category, &ids)?);
        }
        let fixed: Vec<Option<Vec<usize>>> =
            (0..plan.batches.len()).map(|i| stitch.maps.get(i).filter(|_| i < base.batches.len()).cloned()).collect();
        let stitched = stitch_with_fixed(&plan, &batches, self.presets.k(category)?, &fixed)?;
        let in_base: std::collections::HashSet<&String> = base.shape_ids.iter().collect();
        Ok(plan
            .shape_ids
            .iter()
            .zip(stitched.labels)
            .filter(|(id, _)| !in_base.contains(id))
            .map(|(id, labels)| (id.clone(), labels))
            .collect())
    }
}

/// The file, in the model's labels folder, of the labels of a dataset's shape part.
fn part_labels_file(part: &str) -> String {
    let stem = Path::new(part).file_stem().and_then(|s| s.to_str()).unwrap_or("part");
    format!("{stem}.json")
}

/// A category's predicted labels in `labels` (of segmentation `id` only, when given), by shape.
pub(super) fn read_labels(
    labels: &Dataset,
    category: &str,
    id: Option<&str>,
) -> Result<HashMap<String, Vec<i32>>, JobError> {
    Ok(labels
        .read_segmentations(category)?
        .into_iter()
        .filter(|s| s.kind == SegmentationKind::Predicted && id.is_none_or(|id| s.segmentation_id == id))
        .map(|s| (s.shape_id, s.point_labels))
        .collect())
}
