//! The stages of a job, each keyed by its inputs and skipped when its output exists. A
//! worker holds one `Stages` and runs whichever tasks the dataflow routes to it; everything a
//! stage hands to the next goes through the job's output location, so any worker (in any
//! process sharing that location) can run any task. One module per stage: `input` (built-in
//! data, ingest, `--add`), `prior` (a category's prior), `plan` (its batch plan), `batch`
//! (one co-segmented batch), `stitch` (the category's labels and their scores), `model`
//! (the category model distilled from them, and the labels it gives the other shapes).
mod batch;
mod input;
mod model;
mod plan;
mod prior;
mod stitch;

pub use model::ModelSummary;
pub(crate) use stitch::summarised;

use std::collections::HashMap;
use std::path::Path;
use std::rc::Rc;

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
use coseg_geometry::global_descriptor;
use coseg_ingest::{IngestOptions, ingest};
use coseg_model::ShapeLabels;
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_stitch::{BatchLabels, OverlapPlan, similarity_order, stitch_with_fixed};
use coseg_store::{
    CategoryKey, Dataset, DatasetWriter, Location, Manifest, RunLayout, SegmentationKind, SegmentationRecord,
    ShapeRecord,
};
use serde::{Deserialize, Serialize};

use crate::files::StitchFile;
use crate::inputs::{
    Inputs, StageOutcome, files_fingerprint, inputs_key, key, make_ready, record, recorded_key, remake_unless_current,
};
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
    /// What the category model did, when the job has one.
    #[serde(default)]
    pub model: Option<ModelSummary>,
    /// How the seeds' runs were voted, when the job has a `[vote]`.
    #[serde(default)]
    pub vote: Option<VoteSummary>,
}

/// A category's vote (`[vote]`): which seed's run named the labels, and how far each agrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoteSummary {
    pub seeds: Vec<u64>,
    /// The seed whose run the others agree with most (its labels, consistency and batches
    /// are the category's).
    pub medoid_seed: u64,
    /// Per seed, the share of points where its run (its labels matched) gives the vote's label.
    pub agreement: Vec<f64>,
    /// Per seed, its run's own 1 − RI, where the dataset has ground truth.
    pub ri_errors: Vec<Option<f64>>,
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

/// A preset's text with `[table] seed` set to the job's `seed` (the text as it is without
/// one). The text is what the stage keys hold and what a prior's checkpoint records, so the
/// seed a stage ran with is in both, and a resumed prior finds its own preset again.
fn with_seed(text: String, table: &str, seed: Option<u64>, file: &Path) -> Result<String, JobError> {
    let Some(seed) = seed else { return Ok(text) };
    let bad = |message: String| JobError::Job { file: file.display().to_string(), message };
    let mut preset: toml::Table = text.parse().map_err(|e: toml::de::Error| bad(e.to_string()))?;
    let seed_value = i64::try_from(seed).map_err(|_| bad(format!("seed {seed} is too large")))?;
    match preset.entry(table).or_insert_with(|| toml::Value::Table(toml::Table::new())) {
        toml::Value::Table(t) => {
            t.insert("seed".into(), toml::Value::Integer(seed_value));
        }
        _ => return Err(bad(format!("`{table}` is not a table"))),
    }
    let body = toml::to_string(&preset).map_err(|e| bad(e.to_string()))?;
    // Not the preset's path: a key holds what a stage computes with, not where it was read.
    Ok(format!("# [{table}] seed = {seed}, set by the job\n{body}"))
}

/// The presets a job runs with, read once before any worker starts.
#[derive(Debug, Clone)]
pub(crate) struct Presets {
    pub prior: PriorConfig,
    pub prior_text: String,
    pub coseg: CosegConfig,
    pub coseg_text: String,
    pub k: usize,
    /// The category model's presets (`[model]`).
    pub model: Option<coseg_model::ModelPresets>,
}

impl Presets {
    pub fn read(job: &Job) -> Result<Self, JobError> {
        let prior_text = with_seed(read_text(&job.prior.config)?, "training", job.prior.seed, &job.prior.config)?;
        let prior = PriorConfig::from_toml_str(&prior_text, &job.prior.config.display().to_string())?;
        let coseg_text =
            with_seed(read_text(&job.cosegment.config)?, "schedule", job.cosegment.seed, &job.cosegment.config)?;
        let coseg = CosegConfig::from_toml_str(&coseg_text, &job.cosegment.config.display().to_string())?;
        let k = job.cosegment.k.unwrap_or(coseg.k);
        let model = match &job.model {
            Some(stage) => {
                let file = stage.config.as_ref().unwrap_or(&job.cosegment.config);
                let text = read_text(file)?;
                let (prior_file, coseg_file) = (job.prior.config.display().to_string(), file.display().to_string());
                Some(coseg_model::ModelPresets::from_texts(&prior_text, &prior_file, &text, &coseg_file, Some(k))?)
            }
            None => None,
        };
        Ok(Self { prior, prior_text, coseg, coseg_text, k, model })
    }
}

/// A category's frozen prior and its identity for batch keys.
struct CategoryPrior {
    prior: TrainedPrior,
    key: String,
    /// The category its training data had (`prior.metadata.category` is the category it
    /// serves, which differs for a cross-category prior).
    trained_on: String,
}

pub(crate) struct Stages {
    job: Job,
    out_dir: String,
    layout: RunLayout,
    presets: Presets,
    add: Option<String>,
    dataset: Option<Rc<Dataset>>,
    priors: HashMap<String, Rc<CategoryPrior>>,
    plans: HashMap<String, Rc<OverlapPlan>>,
    models: HashMap<String, Rc<coseg_model::CategoryModel>>,
    /// Each category's plan with the refinement's batches (`[model] refine_below`).
    refined: HashMap<String, Rc<OverlapPlan>>,
    /// The key of the ingest's inputs (in plan and batch keys), read once.
    dataset_key: Option<String>,
}

impl Stages {
    pub fn new(job: &Job, out_dir: &str, presets: &Presets, add: Option<&str>) -> Result<Self, JobError> {
        let root = Location::parse(out_dir)?;
        Ok(Self {
            job: job.clone(),
            out_dir: out_dir.to_string(),
            layout: RunLayout::new(root),
            dataset_key: None,
            presets: presets.clone(),
            add: add.map(str::to_string),
            dataset: None,
            priors: HashMap::new(),
            plans: HashMap::new(),
            models: HashMap::new(),
            refined: HashMap::new(),
        })
    }

    pub(super) fn dataset_at(&self) -> Location {
        self.layout.dataset()
    }

    /// The key of what the dataset was ingested from, which plans and batches depend on
    /// (the same shape ids sampled at other points are other inputs).
    pub(super) fn dataset_key(&mut self) -> Result<String, JobError> {
        if let Some(key) = &self.dataset_key {
            return Ok(key.clone());
        }
        let key = recorded_key(&self.dataset_at())?
            .ok_or_else(|| stage_error("ingest", format!("{}: no record of its inputs", self.dataset_at().url())))?;
        self.dataset_key = Some(key.clone());
        Ok(key)
    }

    /// The shapes to co-segment, opened once per worker (after the ingest stage).
    pub(super) fn dataset(&mut self) -> Result<Rc<Dataset>, JobError> {
        if self.dataset.is_none() {
            self.dataset = Some(Rc::new(Dataset::open(&self.dataset_at())?));
        }
        self.dataset.clone().ok_or_else(|| stage_error("ingest", "no dataset"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_job_seed_is_written_into_the_preset_text_that_keys_and_checkpoints_hold() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for (file, table) in [("configs/coseg-fast.toml", "schedule"), ("configs/prior-paper-fast.toml", "training")] {
            let path = repo.join(file);
            let text = read_text(&path).unwrap();
            assert_eq!(with_seed(text.clone(), table, None, &path).unwrap(), text);
            let seeded = with_seed(text.clone(), table, Some(7), &path).unwrap();
            assert_ne!(seeded, text);
            if table == "schedule" {
                let plain = CosegConfig::from_toml_str(&text, file).unwrap();
                let mut back = CosegConfig::from_toml_str(&seeded, file).unwrap();
                assert_eq!(back.schedule.seed, 7);
                back.schedule.seed = plain.schedule.seed;
                assert_eq!(back, plain);
            } else {
                let plain = PriorConfig::from_toml_str(&text, file).unwrap();
                let mut back = PriorConfig::from_toml_str(&seeded, file).unwrap();
                assert_eq!(back.training.seed, 7);
                back.training.seed = plain.training.seed;
                assert_eq!(back, plain);
            }
        }
        let bad = with_seed("schedule = 3\n".into(), "schedule", Some(1), Path::new("c.toml")).unwrap_err();
        assert!(bad.to_string().contains("c.toml") && bad.to_string().contains("not a table"), "{bad}");
    }
}
