//! The stages of a job, each keyed by its inputs and skipped when its output exists. A
//! worker holds one `Stages` and runs whichever tasks the dataflow routes to it; everything a
//! stage hands to the next goes through the job's output location, so any worker (in any
//! process sharing that location) can run any task.
use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
use coseg_geometry::global_descriptor;
use coseg_ingest::{IngestOptions, ingest};
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_stitch::{BatchLabels, OverlapPlan, Stitched, similarity_order, stitch_with_fixed};
use coseg_store::{
    CategoryKey, Dataset, DatasetWriter, Location, Manifest, RunLayout, SegmentationKind, SegmentationRecord,
    ShapeRecord,
};
use serde::{Deserialize, Serialize};

use crate::files::StitchFile;
use crate::inputs::{Inputs, StageOutcome, files_fingerprint, inputs_key, key, make_ready, record, recorded_key};
use crate::{Job, JobError, PriorSource, ShapeOrder};

/// One category's result, as `summary.json` and the CLI's table report it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CategorySummary {
    pub category: String,
    pub shapes: usize,
    pub batches: usize,
    /// Batches found finished and not recomputed.
    pub batches_reused: usize,
    pub consistency: f64,
    /// Overlaps whose agreement is low (flagged, never hidden).
    pub low_overlaps: usize,
    /// Category labels the stitched result uses (1 means the batches collapsed to one part,
    /// whatever the consistency says).
    pub labels_used: usize,
    /// `1 − RI` of the stitched labels against the ground truth, where there is one.
    pub ri_error: Option<f64>,
    /// Category-wide accuracy (one label map for the whole category, Hungarian against the
    /// ground truth), where there is one: it tells whether the stitch is consistent.
    pub accuracy: Option<f64>,
    /// Mean IoU of the true parts under that map.
    #[serde(default)]
    pub miou: Option<f64>,
    /// Mean number of parts per shape in the stitched labels.
    #[serde(default)]
    pub parts_per_shape: f64,
    /// A collapse into one part, or many single-part shapes (`coseg_eval::part_counts`),
    /// with the shapes concerned: printed by `run`, shown by `report`.
    #[serde(default)]
    pub warnings: Vec<String>,
}

pub(crate) fn stage_error(stage: &str, message: impl Into<String>) -> JobError {
    JobError::Stage { stage: stage.into(), message: message.into() }
}

pub(crate) fn read_text(path: &Path) -> Result<String, JobError> {
    std::fs::read_to_string(path).map_err(|source| JobError::Io { file: path.display().to_string(), source })
}

pub(crate) fn to_json<T: Serialize>(stage: &str, value: &T) -> Result<Vec<u8>, JobError> {
    serde_json::to_vec_pretty(value).map_err(|e| stage_error(stage, e.to_string()))
}

/// The presets a job runs with, read once before any worker starts.
#[derive(Debug, Clone)]
pub(crate) struct Presets {
    pub prior: PriorConfig,
    pub prior_text: String,
    pub coseg: CosegConfig,
    pub coseg_text: String,
    pub k: usize,
}

impl Presets {
    pub fn read(job: &Job) -> Result<Self, JobError> {
        let prior_text = read_text(&job.prior.config)?;
        let prior = PriorConfig::from_toml_str(&prior_text, &job.prior.config.display().to_string())?;
        let coseg_text = read_text(&job.cosegment.config)?;
        let coseg = CosegConfig::from_toml_str(&coseg_text, &job.cosegment.config.display().to_string())?;
        let k = job.cosegment.k.unwrap_or(coseg.k);
        Ok(Self { prior, prior_text, coseg, coseg_text, k })
    }
}

/// A category's frozen prior and its identity for batch keys.
struct CategoryPrior {
    prior: TrainedPrior,
    key: String,
}

pub(crate) struct Stages {
    job: Job,
    out_dir: String,
    root: Location,
    layout: RunLayout,
    presets: Presets,
    add: Option<String>,
    dataset: Option<Rc<Dataset>>,
    priors: HashMap<String, Rc<CategoryPrior>>,
    plans: HashMap<String, Rc<OverlapPlan>>,
    /// The key of the ingest's inputs (in plan and batch keys), read once.
    dataset_key: Option<String>,
}

impl Stages {
    pub fn new(job: &Job, out_dir: &str, presets: &Presets, add: Option<&str>) -> Result<Self, JobError> {
        let root = Location::parse(out_dir)?;
        Ok(Self {
            job: job.clone(),
            out_dir: out_dir.to_string(),
            layout: RunLayout::new(root.clone()),
            root,
            dataset_key: None,
            presets: presets.clone(),
            add: add.map(str::to_string),
            dataset: None,
            priors: HashMap::new(),
            plans: HashMap::new(),
        })
    }

    fn dataset_at(&self) -> Location {
        self.layout.dataset()
    }

    /// The key of what the dataset was ingested from, which plans and batches depend on
    /// (the same shape ids sampled at other points are other inputs).
    fn dataset_key(&mut self) -> Result<String, JobError> {
        if let Some(key) = &self.dataset_key {
            return Ok(key.clone());
        }
        let key = recorded_key(&self.dataset_at())?
            .ok_or_else(|| stage_error("ingest", format!("{}: no record of its inputs", self.dataset_at().url())))?;
        self.dataset_key = Some(key.clone());
        Ok(key)
    }

    /// The shapes to co-segment, opened once per worker (after the ingest stage).
    fn dataset(&mut self) -> Result<Rc<Dataset>, JobError> {
        if self.dataset.is_none() {
            self.dataset = Some(Rc::new(Dataset::open(&self.dataset_at())?));
        }
        self.dataset.clone().ok_or_else(|| stage_error("ingest", "no dataset"))
    }

    /// Generates the job's built-in data (into a local folder below the output).
    pub fn synth(&self) -> Result<StageOutcome, JobError> {
        let Some(synth) = &self.job.synth else { return Ok(StageOutcome::Reused) };
        let raw = Path::new(&self.out_dir).join(RunLayout::RAW);
        let at = Location::parse(&raw.display().to_string())?;
        let inputs = Inputs::from([
            ("categories".into(), synth.categories.join(",")),
            ("shapes".into(), synth.shapes.to_string()),
            ("seed".into(), synth.seed.to_string()),
        ]);
        let Some(why) = make_ready(&at, &inputs)? else { return Ok(StageOutcome::Reused) };
        let categories =
            synth.categories.iter().map(|c| coseg_synth::Category::parse(c)).collect::<Result<Vec<_>, _>>()?;
        let options = coseg_synth::SynthOptions { categories, shapes: synth.shapes, seed: synth.seed };
        coseg_synth::generate(&raw, &options)?;
        record(&at, "synth", &inputs)?;
        Ok(StageOutcome::Computed(why))
    }

    fn input_options(&self) -> IngestOptions {
        IngestOptions {
            points: self.job.input.points,
            categories: self.job.input.categories.clone(),
            ..IngestOptions::default()
        }
    }

    /// What the dataset is ingested from.
    fn ingest_inputs(&self, input: &str) -> Result<Inputs, JobError> {
        let i = &self.job.input;
        Ok(Inputs::from([
            ("format".into(), i.format.name().to_string()),
            ("path".into(), input.to_string()),
            ("files".into(), files_fingerprint(input)?),
            ("points".into(), i.points.to_string()),
            ("categories".into(), if i.categories.is_empty() { "all".into() } else { i.categories.join(",") }),
        ]))
    }

    /// Ingests the input (and merges `--add`'s shapes into it); returns how, and the
    /// categories.
    pub fn ingest(&mut self) -> Result<(StageOutcome, Vec<String>), JobError> {
        let at = self.dataset_at();
        let input = self.job.expand(&self.job.input.path, &self.out_dir, "");
        let inputs = self.ingest_inputs(&input)?;
        let mut outcome = StageOutcome::Reused;
        if let Some(why) = make_ready(&at, &inputs)? {
            let (input_format, options) = (self.job.input.format, self.input_options());
            let at = &at;
            let run = || ingest(input_format, Path::new(&input), at, &options, &mut |_| {});
            // The job's other workers wait while one ingests: the sampling gets every core of
            // the host, not this process's share (`run` sizes the global pool to that share).
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            match rayon::ThreadPoolBuilder::new().num_threads(cores).build() {
                Ok(pool) => pool.install(run)?,
                Err(_) => run()?,
            };
            record(at, "ingest", &inputs)?;
            outcome = StageOutcome::Computed(why);
        }
        if let Some(url) = self.add.clone()
            && self.merge_added(&url)?
            && outcome.reused()
        {
            outcome = StageOutcome::Computed(format!("shapes added from {url}"));
        }
        let dataset = Dataset::open(&at)?;
        let mut names = Vec::new();
        for category in dataset.categories() {
            names.push(dataset.category(&category)?.name.clone());
        }
        Ok((outcome, names))
    }

    /// Ingests `url` (the job's input format) beside the dataset and merges shapes not yet
    /// in it into their categories. Returns whether anything was merged: adding the same
    /// folder again is a no-op, a shape id that the category has from another source is an
    /// error.
    fn merge_added(&mut self, url: &str) -> Result<bool, JobError> {
        let added_at = self.layout.added(&key(&[url]));
        if !added_at.exists("_manifest.json")? {
            ingest(self.job.input.format, Path::new(url), &added_at, &self.input_options(), &mut |_| {})?;
        }
        let added = Dataset::open(&added_at)?;
        let at = self.dataset_at();
        let dataset = Dataset::open(&at)?;
        let mut writer: Option<DatasetWriter> = None;
        let mut rewritten = Vec::new();
        for category in added.categories() {
            let name = added.category(&category)?.name.clone();
            let old_shapes =
                if dataset.categories().contains(&category) { dataset.read_shapes(&category)? } else { Vec::new() };
            let mut new_shapes = Vec::new();
            for shape in added.read_shapes(&category)? {
                match old_shapes.iter().find(|s| s.shape_id == shape.shape_id) {
                    Some(old) if old.source_uri == shape.source_uri => {}
                    Some(old) => {
                        return Err(stage_error(
                            "add",
                            format!(
                                "{}: shape '{}' of {name} is already in the job, from {}",
                                shape.source_uri, shape.shape_id, old.source_uri
                            ),
                        ));
                    }
                    None => new_shapes.push(shape),
                }
            }
            if new_shapes.is_empty() {
                continue;
            }
            let new_ids: Vec<String> = new_shapes.iter().map(|s| s.shape_id.clone()).collect();
            let w = match &mut writer {
                Some(w) => w,
                None => writer.insert(DatasetWriter::create(&at)?),
            };
            let old_segs = if old_shapes.is_empty() { Vec::new() } else { dataset.read_segmentations(&category)? };
            let new_segs = added.read_segmentations(&category)?.into_iter().filter(|s| new_ids.contains(&s.shape_id));
            for shape in old_shapes.into_iter().chain(new_shapes) {
                w.add_shape(shape)?;
            }
            for seg in old_segs.into_iter().chain(new_segs) {
                w.add_segmentation(seg)?;
            }
            tracing::info!(category = name, added = new_ids.len(), "merged added shapes");
            rewritten.push(CategoryKey::of(&name));
        }
        match writer {
            Some(w) => {
                let produced_by = serde_json::json!({"stage": "add", "from": url});
                // The rewritten categories keep their skip records (the commit replaces them).
                let skipped = dataset
                    .manifest()
                    .skipped
                    .iter()
                    .filter(|s| rewritten.contains(&CategoryKey::of(&s.category)))
                    .cloned()
                    .collect();
                w.commit(Manifest { produced_by, skipped, ..Manifest::default() })?;
                self.dataset = None;
                Ok(true)
            }
            None => Ok(false),
        }
    }

    /// Trains (or resumes, or reuses) the category's prior and fixes its batch plan; returns
    /// how the prior came to be, and the number of batches.
    pub fn prior(&mut self, category: &str) -> Result<(StageOutcome, usize), JobError> {
        let key_name = CategoryKey::of(category);
        let outcome = match &self.job.prior.source {
            // A given prior is only checked: it loads, and it is one of this category's.
            PriorSource::Given { .. } => {
                let prior = self.category_prior(category)?;
                let expected = self.job.prior.category.as_deref().unwrap_or(category);
                if !coseg_prior::same_category(&prior.prior.metadata.category, expected) {
                    return Err(stage_error(
                        "prior",
                        format!(
                            "{}: a prior of '{}', not of '{expected}'",
                            self.prior_at(category)?.url(),
                            prior.prior.metadata.category
                        ),
                    ));
                }
                StageOutcome::Reused
            }
            PriorSource::Train { format, path } => {
                let format = *format;
                let prior_data_at = self.layout.prior_data(&key_name);
                let input = self.job.expand(path, &self.out_dir, key_name.as_str());
                let points = self.presets.prior.points;
                let data_inputs = Inputs::from([
                    ("format".into(), format.name().to_string()),
                    ("path".into(), input.clone()),
                    ("files".into(), files_fingerprint(&input)?),
                    ("points".into(), points.to_string()),
                ]);
                if make_ready(&prior_data_at, &data_inputs)?.is_some() {
                    let options = IngestOptions { points, ..IngestOptions::default() };
                    ingest(format, Path::new(&input), &prior_data_at, &options, &mut |_| {})?;
                    record(&prior_data_at, "prior data", &data_inputs)?;
                }
                let prior_data = Dataset::open(&prior_data_at)?;
                let wanted = self.job.prior.category.as_deref().unwrap_or(category);
                let prior_category =
                    prior_data.categories().into_iter().find(|c| coseg_prior::same_category(c, wanted)).ok_or_else(
                        || stage_error("prior", format!("{}: no category '{wanted}'", prior_data_at.url())),
                    )?;
                // Epochs are not an input: training resumes, or goes on to more epochs.
                let inputs = Inputs::from([
                    ("preset".into(), key(&[&self.presets.prior_text])),
                    ("data".into(), inputs_key(&data_inputs)),
                    ("category".into(), prior_category.clone()),
                    ("threads per task".into(), self.job.compute.threads_per_task.to_string()),
                ]);
                let at = self.prior_at(category)?;
                let stale = make_ready(&at, &inputs)?;
                if stale.is_some() {
                    // Recorded first: a prior killed mid-way resumes from its checkpoint.
                    record(&at, "prior", &inputs)?;
                }
                let options = TrainOptions { category: prior_category, holdout: 0.0, epochs: self.job.prior.epochs };
                let p = &self.presets;
                let epochs_run = train(&p.prior, &p.prior_text, &prior_data, &at, &options, &mut |_| {})?.epochs_run;
                match (stale, epochs_run) {
                    (Some(why), _) => StageOutcome::Computed(why),
                    (None, 0) => StageOutcome::Reused,
                    (None, n) => StageOutcome::Computed(format!("resumed, {n} epochs left")),
                }
            }
        };
        let plan = self.fix_plan(category)?;
        Ok((outcome, plan.batches.len()))
    }

    /// Where the category's prior is: the given one, or the one this job trains.
    fn prior_at(&self, category: &str) -> Result<Location, JobError> {
        let key_name = CategoryKey::of(category);
        Ok(match &self.job.prior.source {
            PriorSource::Given { path } => Location::parse(&self.job.expand(path, &self.out_dir, key_name.as_str()))?,
            PriorSource::Train { .. } => self.layout.prior(&key_name),
        })
    }

    fn plan_file(&mut self, category: &str) -> Result<String, JobError> {
        let b = &self.job.batches;
        let order = serde_json::to_string(&b.order).unwrap_or_default();
        let strategy = serde_json::to_string(&b.strategy).unwrap_or_default();
        let (size, overlap, seed) = (b.size.to_string(), b.overlap.to_string(), b.seed.to_string());
        let dataset = self.dataset_key()?;
        let plan_key = key(&[&strategy, &size, &overlap, &seed, &order, &dataset]);
        Ok(self.layout.plan_file(&CategoryKey::of(category), &plan_key))
    }

    /// The category's batch plan: the stored one, extended by batches for shapes it does not
    /// cover yet (so finished batches stay valid), or a new one. Stored before any batch runs.
    fn fix_plan(&mut self, category: &str) -> Result<Rc<OverlapPlan>, JobError> {
        let file = self.plan_file(category)?;
        let dataset = self.dataset()?;
        let shapes = dataset.read_shapes(category)?;
        let ids: Vec<String> = shapes.iter().map(|s| s.shape_id.clone()).collect();
        let b = self.job.batches.clone();
        let stored = self.read_plan(&file)?;
        let plan = match stored {
            Some(plan) => {
                if let Some(gone) = plan.shape_ids.iter().find(|id| !ids.contains(id)) {
                    return Err(stage_error(
                        "plan",
                        format!(
                            "{}: shape '{gone}' of the stored plan is no longer in {category}",
                            self.root.child(&file).url()
                        ),
                    ));
                }
                let new: Vec<String> = ids.iter().filter(|id| !plan.shape_ids.contains(id)).cloned().collect();
                if new.is_empty() { plan } else { plan.extended(&new, b.size, b.overlap)? }
            }
            None => {
                let ordered: Vec<String> = match b.order {
                    ShapeOrder::Dataset => ids,
                    ShapeOrder::Descriptor => {
                        let descriptors: Vec<Vec<f32>> = shapes.iter().map(|s| global_descriptor(&s.points)).collect();
                        similarity_order(&descriptors).into_iter().map(|i| ids[i].clone()).collect()
                    }
                };
                OverlapPlan::new(b.strategy, &ordered, b.size, b.overlap, b.seed)?
            }
        };
        self.root.put(&file, to_json("plan", &plan)?.into())?;
        let plan = Rc::new(plan);
        self.plans.insert(category.to_string(), plan.clone());
        Ok(plan)
    }

    fn read_plan(&self, file: &str) -> Result<Option<OverlapPlan>, JobError> {
        let Some(bytes) = self.root.get(file)? else { return Ok(None) };
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| stage_error("plan", format!("{}: {e}", self.root.child(file).url())))
    }

    fn plan(&mut self, category: &str) -> Result<Rc<OverlapPlan>, JobError> {
        if let Some(plan) = self.plans.get(category) {
            return Ok(plan.clone());
        }
        let file = self.plan_file(category)?;
        let plan = self
            .read_plan(&file)?
            .ok_or_else(|| stage_error("plan", format!("{}: no plan", self.root.child(&file).url())))?;
        let plan = Rc::new(plan);
        self.plans.insert(category.to_string(), plan.clone());
        Ok(plan)
    }

    fn category_prior(&mut self, category: &str) -> Result<Rc<CategoryPrior>, JobError> {
        if let Some(prior) = self.priors.get(category) {
            return Ok(prior.clone());
        }
        let prior = TrainedPrior::load(&self.prior_at(category)?, coseg_nn::tch::Device::Cpu)?;
        // The prior's identity for batch keys: its preset and everything training recorded.
        let metadata = serde_json::to_string(&prior.metadata).map_err(|e| stage_error("prior", e.to_string()))?;
        let key = format!("{}:{metadata}", prior.config.name);
        let prior = Rc::new(CategoryPrior { prior, key });
        self.priors.insert(category.to_string(), prior.clone());
        Ok(prior)
    }

    /// Whether a batch starts from the classifier of its category's batch 0.
    fn warm_started(&self, index: usize) -> bool {
        index > 0 && self.job.cosegment.warm_start.is_some()
    }

    /// A batch's shape ids and where its result lives (keyed by everything it depends on:
    /// for a warm-started batch, batch 0's key too).
    fn batch_location(&mut self, category: &str, index: usize) -> Result<(Vec<String>, String, Location), JobError> {
        let plan = self.plan(category)?;
        let prior = self.category_prior(category)?;
        let batch = plan
            .batches
            .get(index)
            .ok_or_else(|| stage_error("cosegment", format!("{category} has no batch {index}")))?;
        let ids: Vec<String> = batch.iter().map(|&s| plan.shape_ids[s].clone()).collect();
        let epochs = self.job.cosegment.epochs.map(|e| e.to_string()).unwrap_or_default();
        let mut parts =
            vec![self.presets.coseg_text.clone(), self.presets.k.to_string(), epochs, prior.key.clone(), ids.join(",")];
        parts.push(format!("dataset:{}", self.dataset_key()?));
        parts.push(format!("threads per task:{}", self.job.compute.threads_per_task));
        if let (true, Some(warm)) = (self.warm_started(index), self.job.cosegment.warm_start.clone()) {
            let (_, first_key, _) = self.batch_location(category, 0)?;
            parts.push(format!("warm:{first_key}:{}:{:?}", warm.epochs, warm.learning_rate));
        }
        let refs: Vec<&str> = parts.iter().map(String::as_str).collect();
        let batch_key = key(&refs);
        let at = self.layout.batch(&CategoryKey::of(category), &batch_key);
        Ok((ids, batch_key, at))
    }

    /// Co-segments one batch; `true` when it was already finished.
    pub fn batch(&mut self, category: &str, index: usize) -> Result<bool, JobError> {
        let (ids, _, at) = self.batch_location(category, index)?;
        if at.exists(RunLayout::BATCH_RESULT)? {
            return Ok(true);
        }
        let (init, epochs, learning_rate) = match self.job.cosegment.warm_start.clone() {
            Some(warm) if self.warm_started(index) => {
                let (_, _, first) = self.batch_location(category, 0)?;
                if !first.exists(RunLayout::BATCH_RESULT)? {
                    return Err(stage_error(
                        &format!("cosegment {category} batch {index}"),
                        format!("{}: batch 0, which this batch starts from, is not finished", first.url()),
                    ));
                }
                let rate = warm.learning_rate.unwrap_or(self.presets.coseg.schedule.learning_rate / 10.0);
                (Some(first), Some(warm.epochs), Some(rate))
            }
            _ => (None, self.job.cosegment.epochs, None),
        };
        let prior = self.category_prior(category)?;
        let dataset = self.dataset()?;
        let options = CosegOptions {
            category: category.to_string(),
            shapes: ids.clone(),
            k: Some(self.presets.k),
            epochs,
            learning_rate,
            init,
        };
        let result = cosegment(&prior.prior, &dataset, &self.presets.coseg, &options, &mut |_| {})?;
        if let Some(why) = &result.stopped {
            return Err(stage_error(&format!("cosegment {category} batch {index}"), why.clone()));
        }
        let provenance = serde_json::json!({
            "stage": "cosegment", "batch": index, "shapes": ids, "k": self.presets.k, "init": result.init,
        });
        write_result(&result, &at, &provenance)?;
        Ok(false)
    }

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
        layout_version: crate::files::LAYOUT_VERSION,
        plan: plan.clone(),
        batch_keys,
        maps: stitched.maps.clone(),
        overlaps: stitched.overlaps.clone(),
        consistency: stitched.consistency,
    }
    .write(at)?;
    Ok(())
}
