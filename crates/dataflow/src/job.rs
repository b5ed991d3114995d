//! Job files (`pipelines/*.toml`): what a whole-repository run reads, trains, co-segments
//! and writes.
use std::path::{Path, PathBuf};

use coseg_stitch::Strategy;
use serde::Deserialize;

use crate::JobError;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Job {
    pub name: String,
    /// Where every stage writes (a folder); `--out` overrides it.
    pub out: String,
    /// Generate built-in data into `{out}/raw` first.
    pub synth: Option<SynthStage>,
    pub input: InputStage,
    pub prior: PriorStage,
    pub cosegment: CosegStage,
    pub batches: BatchStage,
    /// What every task computes with (part of every trained stage's key).
    #[serde(default)]
    pub compute: ComputeStage,
    /// How `coseg benchmark` scores the result (the job's own summary always scores points).
    #[serde(default)]
    pub evaluate: EvaluateStage,
}

/// What a task computes with, fixed by the job rather than by the cluster it runs on, so
/// that labels do not depend on `-w`, `-n` or the host's cores.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ComputeStage {
    /// libtorch threads of each task. Its reductions split work by thread, so the thread
    /// count changes the sums' rounding and, over an optimisation, the labels: measured on the
    /// demo job, 1 thread against 2 labelled 28 of 32 shapes differently. Parallelism comes
    /// from workers (`-w`, `-n`), which do not change what a task computes.
    #[serde(default = "default_threads_per_task")]
    pub threads_per_task: usize,
}

impl Default for ComputeStage {
    fn default() -> Self {
        Self { threads_per_task: default_threads_per_task() }
    }
}

fn default_threads_per_task() -> usize {
    1
}

/// Scoring for `coseg benchmark`: on what, and which published tables to print beside.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EvaluateStage {
    /// `points`, `faces` (the source meshes' faces, the COSEG and PSB protocol) or `edges` (MeshCNN).
    #[serde(default)]
    pub on: coseg_eval::Elements,
    /// How faces without a sampled point get their label (`surface` or `nearest`).
    #[serde(default)]
    pub transfer: coseg_eval::FaceTransfer,
    #[serde(default)]
    pub area_weighted: bool,
    /// Ids of tables in coseg-eval's `data/published.toml` (`adacoseg-coseg`, `psb-humans`).
    #[serde(default)]
    pub published: Vec<String>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SynthStage {
    pub categories: Vec<String>,
    pub shapes: usize,
    #[serde(default)]
    pub seed: u64,
}

/// The shapes to co-segment (with ground truth where the format has it).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputStage {
    pub format: String,
    /// `{out}` is replaced by the job's output folder.
    pub path: String,
    #[serde(default = "default_points")]
    pub points: usize,
    /// Only these categories (all when empty).
    #[serde(default)]
    pub categories: Vec<String>,
}

fn default_points() -> usize {
    2048
}

/// The prior of each category: trained on `path` (in `format`), or a trained one reused from
/// `given` (a checkpoint folder); `{out}` and `{category}` are replaced in both.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PriorStage {
    pub format: Option<String>,
    pub path: Option<String>,
    pub given: Option<String>,
    /// Train on this category of the prior data instead of the one co-segmented: for a
    /// category with no inconsistent segmentations of its own (a cross-category prior).
    pub category: Option<String>,
    pub config: PathBuf,
    pub epochs: Option<usize>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosegStage {
    pub config: PathBuf,
    pub k: Option<usize>,
    pub epochs: Option<usize>,
    /// Co-segment each category's batch 0 first and start every other batch from its
    /// trained classifier, so that all batches start in one label space (the stitch then
    /// confirms the labels instead of reconciling independent ones).
    pub warm_start: Option<WarmStart>,
}

/// How the batches after a category's first one are trained when they start from its
/// classifier.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WarmStart {
    /// Epochs of fine-tuning per batch (0: label with the first batch's classifier as is).
    pub epochs: usize,
    /// The fine-tuning's learning rate; default a tenth of the preset's. A fresh Adam's
    /// first steps move every weight by about the learning rate, which at the preset's rate
    /// undoes what batch 0 learnt before the batch settles again.
    pub learning_rate: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchStage {
    pub strategy: Strategy,
    pub size: usize,
    pub overlap: usize,
    #[serde(default)]
    pub seed: u64,
    /// The order shapes are partitioned in.
    #[serde(default)]
    pub order: ShapeOrder,
}

/// How a category's shapes are ordered before the partition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeOrder {
    /// As the dataset lists them.
    #[default]
    Dataset,
    /// A nearest-neighbour walk over a cheap global descriptor (extents and point
    /// histograms), so that a batch holds similar shapes.
    Descriptor,
}

impl Job {
    /// Reads a job file; relative preset paths are taken from the current directory (the
    /// repository root, where `coseg run` is started).
    pub fn from_file(path: &Path) -> Result<Self, JobError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| JobError::Io { file: file.clone(), source })?;
        let job: Job =
            toml::from_str(&text).map_err(|e| JobError::Job { file: file.clone(), message: e.to_string() })?;
        if job.batches.size < 2 || job.batches.overlap >= job.batches.size {
            return Err(JobError::Job { file, message: "batches need size >= 2 and overlap < size".into() });
        }
        if job.compute.threads_per_task == 0 {
            return Err(JobError::Job { file, message: "[compute] threads_per_task must be at least 1".into() });
        }
        let p = &job.prior;
        if p.given.is_none() && (p.format.is_none() || p.path.is_none()) {
            return Err(JobError::Job {
                file,
                message: "[prior] needs `given`, or `format` and `path` to train on".into(),
            });
        }
        Ok(job)
    }

    pub(crate) fn expand(&self, template: &str, out: &str, category: &str) -> String {
        template.replace("{out}", out).replace("{category}", category)
    }
}
