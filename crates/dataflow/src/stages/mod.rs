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
use coseg_ingest::{IngestOptions, SourceShape, ingest_selected};
use coseg_model::ShapeLabels;
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_stitch::ensemble::VoteMethod;
use coseg_stitch::{BatchLabels, OverlapPlan, similarity_order, stitch_with_fixed};
use coseg_store::{
    CategoryKey, Dataset, DatasetWriter, Location, Manifest, RunLayout, SegmentationKind, SegmentationRecord,
    ShapeRecord,
};
use serde::{Deserialize, Serialize};

use crate::files::StitchFile;
use crate::inputs::{
    Inputs, StageOutcome, inputs_key, key, make_ready, record, recorded_key, remake_unless_current, sources_fingerprint,
};
use crate::{Job, JobError, PartCount, PriorSource, ShapeOrder};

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
    /// Labels merged after the stitch because the prior gives their union back as one part
    /// (`[cosegment] merge_labels`).
    #[serde(default)]
    pub merges: Vec<coseg_cosegment::LabelMerge>,
    /// Batches in which two labels were made one as mirror images (a left and a right wing;
    /// `merge_mirrored` in the co-segmentation preset).
    #[serde(default)]
    pub mirrored_batches: usize,
}

/// A category's vote (`[vote]`): which run named the labels, and how far each agrees.
/// (Summaries from before `[vote] poolings` named the runs `seeds` and the medoid
/// `medoid_seed`, bare seeds: they read as runs of the preset's pooling.)
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoteSummary {
    /// How each point's label was made of the runs' (summaries before the method was named
    /// were voted by the majority).
    #[serde(default = "majority")]
    pub method: VoteMethod,
    #[serde(alias = "seeds")]
    pub runs: Vec<crate::VoteRun>,
    /// The run the others agree with most (its labels, consistency and batches are the
    /// category's).
    #[serde(alias = "medoid_seed")]
    pub medoid: crate::VoteRun,
    /// Per run, the share of points where it (its labels matched) gives the vote's label.
    pub agreement: Vec<f64>,
    /// Per run, its own 1 − RI, where the dataset has ground truth.
    pub ri_errors: Vec<Option<f64>>,
    /// The shapes the runs agree on least (the share of their point labels that are the
    /// vote's), lowest first: the ones to check first.
    #[serde(default)]
    pub least_agreed: Vec<(String, f64)>,
    /// With `[vote] kmeans_starts`: each start's runs, how far they agree shape by shape, and
    /// whether they are the ones voted (`runs` above).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub starts: Vec<VoteStart>,
    /// How many points the runs disputed took another label from their regions' undisputed
    /// points (`[vote] settle`; 0 where off, and in summaries from before it).
    #[serde(default)]
    pub settled: usize,
}

/// The runs of one start of a `[vote]` with `kmeans_starts`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VoteStart {
    /// The epochs of its K-means start; none for the preset's own start.
    pub kmeans: Option<usize>,
    pub runs: Vec<crate::VoteRun>,
    /// `coseg_stitch::ensemble::shape_agreement` of the runs' final labels.
    pub shape_agreement: f64,
    pub voted: bool,
}

impl VoteStart {
    /// Each start and how far its runs agree, the voted one marked: "the preset's start
    /// 0.8516, a K-means start of 15 epochs 0.8658 (voted)".
    pub fn describe_all(starts: &[VoteStart]) -> String {
        let each: Vec<String> = starts
            .iter()
            .map(|s| {
                let start =
                    s.kmeans.map_or("the preset's start".to_string(), |e| format!("a K-means start of {e} epochs"));
                format!("{start} {:.4}{}", s.shape_agreement, if s.voted { " (voted)" } else { "" })
            })
            .collect();
        each.join(", ")
    }
}

impl VoteSummary {
    /// Every run of the vote, the starts' that were not voted too.
    pub fn every_run(&self) -> Vec<crate::VoteRun> {
        match self.starts.is_empty() {
            true => self.runs.clone(),
            false => self.starts.iter().flat_map(|s| s.runs.iter().copied()).collect(),
        }
    }
}

fn majority() -> VoteMethod {
    VoteMethod::Majority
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

/// A preset's text with the job's settings written into it (`(table, key, value)`, e.g. the
/// job's `[schedule] seed`); the text as it is without any. The text is what the stage keys
/// hold and what a prior's checkpoint records, so what a stage ran with is in both, and a
/// resumed prior finds its own preset again.
fn with_settings(text: String, settings: &[(&str, &str, toml::Value)], file: &Path) -> Result<String, JobError> {
    if settings.is_empty() {
        return Ok(text);
    }
    let bad = |message: String| JobError::Job { file: file.display().to_string(), message };
    let mut preset: toml::Table = text.parse().map_err(|e: toml::de::Error| bad(e.to_string()))?;
    // Not the preset's path: a key holds what a stage computes with, not where it was read.
    let mut header = String::new();
    for (table, key, value) in settings {
        match preset.entry(*table).or_insert_with(|| toml::Value::Table(toml::Table::new())) {
            toml::Value::Table(t) => match (t.get_mut(*key), value) {
                // A table merges into the preset's: `[prior] turn` keeps the preset's stretch.
                (Some(toml::Value::Table(existing)), toml::Value::Table(new)) => {
                    existing.extend(new.iter().map(|(k, v)| (k.clone(), v.clone())));
                }
                _ => {
                    t.insert((*key).into(), value.clone());
                }
            },
            _ => return Err(bad(format!("`{table}` is not a table"))),
        }
        header.push_str(&format!("# [{table}] {key} = {value}, set by the job\n"));
    }
    let body = toml::to_string(&preset).map_err(|e| bad(e.to_string()))?;
    Ok(format!("{header}{body}"))
}

/// A job's seed as a preset setting (`[table] seed`).
fn seed_setting(
    seed: u64,
    table: &'static str,
    file: &Path,
) -> Result<(&'static str, &'static str, toml::Value), JobError> {
    let value = i64::try_from(seed).map_err(|_| JobError::Job {
        file: file.display().to_string(),
        message: format!("seed {seed} is too large"),
    })?;
    Ok((table, "seed", toml::Value::Integer(value)))
}

/// The presets a job runs with, read once before any worker starts.
#[derive(Debug, Clone)]
pub(crate) struct Presets {
    pub prior: PriorConfig,
    pub prior_text: String,
    pub coseg: CosegConfig,
    pub coseg_text: String,
    /// K: the job's (for every category or per category), else the preset's.
    k: PartCount,
    /// The category model's presets (`[model]`), with the preset's K (`Presets::model`
    /// gives a category's).
    model: Option<coseg_model::ModelPresets>,
}

impl Presets {
    pub fn read(job: &Job) -> Result<Self, JobError> {
        let prior_file = &job.prior.config;
        let mut prior_settings: Vec<_> =
            job.prior.seed.map(|s| seed_setting(s, "training", prior_file)).transpose()?.into_iter().collect();
        if let Some(turn) = job.prior.turn {
            let turn = toml::Table::from_iter([("rotate".to_string(), toml::Value::Float(turn))]);
            prior_settings.push(("training", "augment", toml::Value::Table(turn)));
        }
        let prior_text = with_settings(read_text(prior_file)?, &prior_settings, prior_file)?;
        let prior = PriorConfig::from_toml_str(&prior_text, &prior_file.display().to_string())?;
        let coseg_file = &job.cosegment.config;
        let mut coseg_settings: Vec<_> =
            job.cosegment.seed.map(|s| seed_setting(s, "schedule", coseg_file)).transpose()?.into_iter().collect();
        if let Some(pooling) = job.cosegment.pooling {
            coseg_settings.push(("loss", "pooling", toml::Value::String(pooling.name().into())));
        }
        if let Some(epochs) = job.cosegment.kmeans_init_epochs {
            let epochs = i64::try_from(epochs).map_err(|_| {
                stage_error("cosegment", format!("a K-means start of {epochs} epochs is more than a preset holds"))
            })?;
            coseg_settings.push(("schedule", "kmeans_init_epochs", toml::Value::Integer(epochs)));
        }
        let coseg_text = with_settings(read_text(coseg_file)?, &coseg_settings, coseg_file)?;
        let coseg = CosegConfig::from_toml_str(&coseg_text, &job.cosegment.config.display().to_string())?;
        let k = job.cosegment.k.clone().unwrap_or(PartCount::Every(coseg.k));
        let model = match &job.model {
            Some(stage) => {
                let file = stage.config.as_ref().unwrap_or(&job.cosegment.config);
                let text = read_text(file)?;
                let (prior_file, coseg_file) = (job.prior.config.display().to_string(), file.display().to_string());
                Some(coseg_model::ModelPresets::from_texts(&prior_text, &prior_file, &text, &coseg_file, None)?)
            }
            None => None,
        };
        Ok(Self { prior, prior_text, coseg, coseg_text, k, model })
    }

    /// The category's K.
    pub fn k(&self, category: &str) -> Result<usize, JobError> {
        self.k.of(category).ok_or_else(|| {
            stage_error("cosegment", format!("[cosegment] k = {} gives no K for category '{category}'", self.k))
        })
    }

    /// The category model's presets for the category (its K the category's); `None` without
    /// `[model]`.
    pub fn model(&self, category: &str) -> Result<Option<coseg_model::ModelPresets>, JobError> {
        let Some(mut presets) = self.model.clone() else { return Ok(None) };
        presets.coseg.k = self.k(category)?;
        Ok(Some(presets))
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
    use coseg_cosegment::Pooling;

    use super::*;

    #[test]
    fn a_job_s_seed_and_pooling_are_written_into_the_preset_text_that_keys_and_checkpoints_hold() {
        let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        for (file, table) in [("configs/coseg-fast.toml", "schedule"), ("configs/prior-paper-fast.toml", "training")] {
            let path = repo.join(file);
            let text = read_text(&path).unwrap();
            assert_eq!(with_settings(text.clone(), &[], &path).unwrap(), text);
            let seeded = with_settings(text.clone(), &[seed_setting(7, table, &path).unwrap()], &path).unwrap();
            // The header of a seeded preset is what it was before other settings existed:
            // the keys of runs made then still match.
            assert!(seeded.starts_with(&format!("# [{table}] seed = 7, set by the job\n")), "{seeded}");
            if table == "schedule" {
                let plain = CosegConfig::from_toml_str(&text, file).unwrap();
                let mut back = CosegConfig::from_toml_str(&seeded, file).unwrap();
                assert_eq!(back.schedule.seed, 7);
                back.schedule.seed = plain.schedule.seed;
                assert_eq!(back, plain);
                let pooling = ("loss", "pooling", toml::Value::String(Pooling::Mean.name().into()));
                let both = [seed_setting(7, table, &path).unwrap(), pooling];
                let mut back =
                    CosegConfig::from_toml_str(&with_settings(text.clone(), &both, &path).unwrap(), file).unwrap();
                assert_eq!((back.schedule.seed, back.loss.pooling), (7, Pooling::Mean));
                (back.schedule.seed, back.loss.pooling) = (plain.schedule.seed, plain.loss.pooling);
                assert_eq!(back, plain, "only the two settings change");
            } else {
                let plain = PriorConfig::from_toml_str(&text, file).unwrap();
                let mut back = PriorConfig::from_toml_str(&seeded, file).unwrap();
                assert_eq!(back.training.seed, 7);
                back.training.seed = plain.training.seed;
                assert_eq!(back, plain);
            }
        }
        // `[prior] turn`: the turn joins the preset's augmentation, whose stretch stays.
        let path = repo.join("configs/prior-fast.toml");
        let text = read_text(&path).unwrap();
        let stretched = text.replace("batch = 16\n", "batch = 16\naugment = { stretch = 0.2 }\n");
        let turn = || toml::Value::Table(toml::Table::from_iter([("rotate".to_string(), toml::Value::Float(90.0))]));
        for (preset, stretch) in [(text, 0.0), (stretched, 0.2)] {
            let turned = with_settings(preset, &[("training", "augment", turn())], &path).unwrap();
            let augment = PriorConfig::from_toml_str(&turned, "p").unwrap().training.augment.unwrap();
            assert_eq!((augment.rotate, augment.stretch), (90.0, stretch), "{turned}");
        }
        let c = Path::new("c.toml");
        let bad = with_settings("schedule = 3\n".into(), &[seed_setting(1, "schedule", c).unwrap()], c).unwrap_err();
        assert!(bad.to_string().contains("c.toml") && bad.to_string().contains("not a table"), "{bad}");
    }
}
