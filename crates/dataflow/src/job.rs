//! Job files (`pipelines/*.toml`): what a whole-repository run reads, trains, co-segments
//! and writes.
use std::path::{Path, PathBuf};

use coseg_stitch::Strategy;
use serde::{Deserialize, Serialize};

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
    /// A category model distilled from each category's stitched labels, which labels the
    /// shapes no batch holds (`[batches] sample`, `--add`).
    pub model: Option<ModelStage>,
    /// What every task computes with (part of every trained stage's key).
    #[serde(default)]
    pub compute: ComputeStage,
    /// How `coseg benchmark` scores the result (the job's own summary always scores points).
    #[serde(default)]
    pub evaluate: EvaluateStage,
    /// The whole job run once per seed and the runs voted per point into its final labels.
    pub vote: Option<VoteStage>,
}

/// `[vote]`: every seed's run of the job (its own prior and co-segmentation, under
/// `OUT/seeds/<seed>`) voted point by point into `OUT/final/<category>`, in the label space
/// of the run the others agree with most (`crate::vote_results`; no ground truth). A seed's
/// luck moves a category's 1 − RI by 0.05 on the COSEG chairs; three seeds voted were better
/// than their mean on eight of nine benchmark sets (bench/README.md, "Seeds voted").
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VoteStage {
    /// At least three, distinct: the medoid of two runs is the first, and so is their vote.
    pub seeds: Vec<u64>,
    /// Each seed's prior also co-segments with these poolings (`[loss] pooling`), one more
    /// run per seed and pooling under `OUT/seeds/<seed>-<pooling>`, all of them voted. The
    /// two poolings fail on different sets (the max unites unlike pieces, the mean splits
    /// like ones): six runs of three seeds voted gave 0.090 over six benchmark sets against
    /// 0.128 for the max's three and 0.106 for the mean's (bench/README.md, session 26).
    #[serde(default)]
    pub poolings: Vec<coseg_cosegment::Pooling>,
    /// How each point's label is made of the runs' matched labels: Dawid and Skene's
    /// estimate (the default), the majority, or each shape's medoid run. Over the six benchmark sets' six-run votes the
    /// estimate averaged 0.169 against the majority's 0.187: better by 0.008–0.063 on three
    /// sets, within 0.002 on the other three (bench/README.md, "Dawid and Skene's vote").
    #[serde(default)]
    pub method: coseg_stitch::ensemble::VoteMethod,
    /// After the vote, merge two labels where every seed's prior says they are one part
    /// (`coseg_cosegment::merge_labels`); on unless `false`. The Labeled PSB airplanes at
    /// K = 5: 0.1232 → 0.0787 and 0.1374 → 0.1018 over two seed triples, nothing merged on
    /// the other sets (bench/README.md, "Labels the priors say are one part (session 29)").
    #[serde(default = "merging")]
    pub merge: bool,
    /// Every run again (each seed and pooling) from a K-means start of each of these many
    /// epochs (`[schedule] kmeans_init_epochs`), under `OUT/seeds/<run>-kmeans<epochs>` with
    /// the seed's own prior. The runs of each start (the preset's own among them) are a
    /// group, and only the group whose runs agree most with each other shape by shape
    /// (`coseg_stitch::ensemble::shape_agreement`, no ground truth) is voted. A K-means start
    /// helps some categories and harms others (the Labeled PSB airplanes' vote 0.1129 →
    /// 0.0900, their tables' 0.0113 → 0.0702); on six benchmark sets the start whose runs
    /// agreed more was the better one, or within 0.001 of it (bench/README.md, "Runs that
    /// agree (session 37)").
    #[serde(default)]
    pub kmeans_starts: Vec<usize>,
    /// Settle the points the job's runs dispute: where fewer than half of all its runs (every
    /// start's, voted or not) give a point the vote's label, the point takes the label of its
    /// valley-bounded region's undisputed points (`crate::vote::SETTLING_COST`); on unless
    /// `false`. Measured on eight benchmark sets' twelve-run votes (bench/README.md,
    /// "Disputed points settled by their regions (session 43)").
    #[serde(default = "settling")]
    pub settle: bool,
}

fn merging() -> bool {
    true
}

fn settling() -> bool {
    true
}

/// One run of a `[vote]`: a seed, the pooling it co-segments with when not its preset's
/// (`[vote] poolings`), and its K-means start when not its preset's (`[vote] kmeans_starts`).
/// Read from a bare seed too, as summaries before poolings wrote it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(from = "VoteRunFile")]
pub struct VoteRun {
    pub seed: u64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pooling: Option<coseg_cosegment::Pooling>,
    /// The epochs of its K-means start (`[schedule] kmeans_init_epochs`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kmeans: Option<usize>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum VoteRunFile {
    Seed(u64),
    Run { seed: u64, pooling: Option<coseg_cosegment::Pooling>, kmeans: Option<usize> },
}

impl From<VoteRunFile> for VoteRun {
    fn from(file: VoteRunFile) -> Self {
        match file {
            VoteRunFile::Seed(seed) => Self::own(seed),
            VoteRunFile::Run { seed, pooling, kmeans } => Self { seed, pooling, kmeans },
        }
    }
}

impl VoteRun {
    /// The seed's own run: the preset's pooling and start (the run whose prior the seed's
    /// other runs take).
    pub fn own(seed: u64) -> Self {
        Self { seed, pooling: None, kmeans: None }
    }

    /// Its folder under `OUT/seeds` (`coseg_store::RunLayout::seed_run`): the seed, then the
    /// pooling and the K-means start where they are not the preset's.
    pub fn folder(&self) -> String {
        let pooling = self.pooling.map(|p| format!("-{}", p.name())).unwrap_or_default();
        let kmeans = self.kmeans.map(|e| format!("-kmeans{e}")).unwrap_or_default();
        format!("{}{pooling}{kmeans}", self.seed)
    }

    /// For a voted job's run folder under `OUT/seeds` (`folder`'s names, e.g. `4-kmeans15`),
    /// the folder of its seed's own run, whose prior it took; `None` for a seed's own run or
    /// a name that is not a run's.
    pub fn own_folder_of(folder: &str) -> Option<String> {
        let (seed, _variant) = folder.split_once('-')?;
        seed.parse::<u64>().ok().map(|seed| Self::own(seed).folder())
    }
}

impl std::fmt::Display for VoteRun {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut variants = Vec::new();
        if let Some(pooling) = self.pooling {
            variants.push(format!("{} pooling", pooling.name()));
        }
        if let Some(epochs) = self.kmeans {
            variants.push(format!("K-means start of {epochs} epochs"));
        }
        match variants.is_empty() {
            true => write!(f, "seed {}", self.seed),
            false => write!(f, "seed {} ({})", self.seed, variants.join(", ")),
        }
    }
}

impl VoteStage {
    /// Every run the vote makes: each seed's own, then each seed again per extra pooling;
    /// all of those again per extra K-means start.
    pub fn runs(&self) -> Vec<VoteRun> {
        let own = self.seeds.iter().map(|&seed| VoteRun::own(seed));
        let extra = self
            .poolings
            .iter()
            .flat_map(|&p| self.seeds.iter().map(move |&seed| VoteRun { pooling: Some(p), ..VoteRun::own(seed) }));
        let start: Vec<VoteRun> = own.chain(extra).collect();
        let again =
            self.kmeans_starts.iter().flat_map(|&e| start.iter().map(move |r| VoteRun { kmeans: Some(e), ..*r }));
        start.iter().copied().chain(again).collect()
    }
}

impl Job {
    /// The job with every seed it draws set to `seed`: the co-segmentation's, and the
    /// prior's training seed when the job trains its prior (a given prior is trained
    /// already). One run per seed of `coseg benchmark --seeds`, and of `[vote]`, is this job,
    /// with no vote of its own.
    pub fn with_seed(&self, seed: u64) -> Job {
        let mut job = self.clone();
        job.vote = None;
        if matches!(job.prior.source, PriorSource::Train { .. }) {
            job.prior.seed = Some(seed);
        }
        job.cosegment.seed = Some(seed);
        job
    }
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
    /// Also scored on these (a table each in `benchmark.md`, `also` in `benchmark.json`): a
    /// benchmark's own protocol beside the one its published figures use, e.g. the COSEG
    /// chairs on faces beside AdaCoSeg's points.
    #[serde(default)]
    pub also: Vec<coseg_eval::Elements>,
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
    pub format: coseg_ingest::Format,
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
#[serde(try_from = "PriorStageFile")]
pub struct PriorStage {
    pub source: PriorSource,
    /// Train on this category of the prior data instead of the one co-segmented: for a
    /// category with no inconsistent segmentations of its own (a cross-category prior).
    pub category: Option<String>,
    pub config: PathBuf,
    pub epochs: Option<usize>,
    /// The prior's training seed instead of its preset's (`[training] seed`): a figure over
    /// several priors, without a copy of the preset per seed.
    pub seed: Option<u64>,
    /// Each training shape turned about the up axis (y) by up to this many degrees, drawn
    /// anew per shape and epoch (`[training] augment`'s `rotate`, the preset's stretch
    /// kept): for prior data from another collection than the set, whose shapes face other
    /// ways (the PSB chairs' backs face five directions, the MeshCNN chairs' one of them).
    pub turn: Option<f64>,
}

/// Where a category's prior comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum PriorSource {
    /// Trained by the job on a collection of inconsistent segmentations.
    Train {
        format: coseg_ingest::Format,
        path: String,
        /// Label-free over-segmentations of the collection's meshes added to its
        /// segmentations, one per region count (`coseg ingest --geometric-parts`): a prior
        /// for a category that has meshes but no person's segmentations.
        geometric_parts: Vec<usize>,
    },
    /// A trained prior (a `coseg prior train --out` folder), only checked.
    Given { path: String },
}

/// `[prior]` as the job file spells it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PriorStageFile {
    format: Option<coseg_ingest::Format>,
    path: Option<String>,
    given: Option<String>,
    category: Option<String>,
    config: PathBuf,
    epochs: Option<usize>,
    seed: Option<u64>,
    turn: Option<f64>,
    #[serde(default)]
    geometric_parts: Vec<usize>,
}

impl TryFrom<PriorStageFile> for PriorStage {
    type Error = String;

    fn try_from(file: PriorStageFile) -> Result<Self, String> {
        let source = match (file.given, file.format, file.path) {
            (Some(_), None, None) if file.seed.is_some() => {
                return Err(
                    "[prior] seed is the seed of a prior the job trains; a `given` prior is trained already".into()
                );
            }
            (Some(_), None, None) if file.turn.is_some() => {
                return Err(
                    "[prior] turn is how a prior the job trains sees its data; a `given` prior is trained already"
                        .into(),
                );
            }
            (Some(_), None, None) if !file.geometric_parts.is_empty() => {
                return Err("[prior] geometric_parts is training data of a prior the job trains; a `given` prior is \
                            trained already"
                    .into());
            }
            (Some(path), None, None) => PriorSource::Given { path },
            (None, Some(format), Some(path)) => {
                if let Some(&n) = file.geometric_parts.iter().find(|&&n| n < 2) {
                    return Err(format!("[prior] geometric_parts: {n} region(s) is no segmentation; use 2 or more"));
                }
                PriorSource::Train { format, path, geometric_parts: file.geometric_parts }
            }
            (Some(_), _, _) => return Err("[prior] takes `given` or `format` and `path`, not both".into()),
            _ => return Err("[prior] needs `given`, or `format` and `path` to train on".into()),
        };
        if let Some(turn) = file.turn
            && !coseg_prior::Augmentation::ROTATE_RANGE.contains(&turn)
        {
            return Err(format!("[prior] turn = {turn}: a turn of 0 to 180 degrees either way"));
        }
        Ok(Self {
            source,
            category: file.category,
            config: file.config,
            epochs: file.epochs,
            seed: file.seed,
            turn: file.turn,
        })
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CosegStage {
    pub config: PathBuf,
    /// K, the most parts a shape gets, instead of the preset's.
    pub k: Option<PartCount>,
    pub epochs: Option<usize>,
    /// The co-segmentation's seed instead of its preset's (`[schedule] seed`).
    pub seed: Option<u64>,
    /// How part descriptors pool a label's points instead of the preset's (`[loss] pooling`):
    /// what `[vote] poolings` varies.
    pub pooling: Option<coseg_cosegment::Pooling>,
    /// A K-means start of this many epochs instead of the preset's (`[schedule]
    /// kmeans_init_epochs`): what `[vote] kmeans_starts` varies.
    pub kmeans_init_epochs: Option<usize>,
    /// Co-segment each category's batch 0 first and start every other batch from its
    /// trained classifier, so that all batches start in one label space (the stitch then
    /// confirms the labels instead of reconciling independent ones).
    pub warm_start: Option<WarmStart>,
}

/// `[cosegment] k`: the most parts a shape gets (an upper bound, not a count to fill), for
/// every category (`k = 4`) or per category (`k = { chair = 4, table = 3 }`, by the
/// category's name as the input names it, in any case): a benchmark's K is its category's
/// number of part names, and categories of one job have different ones.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(untagged, expecting = "a number of parts, or a table of one number of parts per category")]
pub enum PartCount {
    Every(usize),
    PerCategory(std::collections::BTreeMap<String, usize>),
}

impl PartCount {
    /// The category's K; `None` when a table of them names no such category.
    pub fn of(&self, category: &str) -> Option<usize> {
        match self {
            Self::Every(k) => Some(*k),
            Self::PerCategory(ks) => {
                let wanted = coseg_store::CategoryKey::of(category);
                ks.iter().find(|(name, _)| coseg_store::CategoryKey::of(name) == wanted).map(|(_, &k)| k)
            }
        }
    }

    fn values(&self) -> Vec<usize> {
        match self {
            Self::Every(k) => vec![*k],
            Self::PerCategory(ks) => ks.values().copied().collect(),
        }
    }
}

/// As a job file writes it.
impl std::fmt::Display for PartCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Every(k) => write!(f, "{k}"),
            Self::PerCategory(ks) => {
                let each: Vec<String> = ks.iter().map(|(name, k)| format!("{name} = {k}")).collect();
                write!(f, "{{ {} }}", each.join(", "))
            }
        }
    }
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
    /// Co-segment only this many shapes of each category (spread along the descriptor
    /// order, so the sample spans the category); `[model]` labels the rest.
    pub sample: Option<usize>,
}

/// `[model]`: one classifier per category trained on the stitched labels of its batches'
/// shapes, which labels every shape the batches do not hold by one forward pass.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelStage {
    /// The co-segmentation preset whose classifier the model is (its `[classifier]` and
    /// minibatch); the job's `[cosegment] config` when absent.
    pub config: Option<PathBuf>,
    #[serde(default = "default_model_epochs")]
    pub epochs: usize,
    #[serde(default = "default_model_learning_rate")]
    pub learning_rate: f64,
    /// Only the shapes of each category's first `batches` batches feed it (all when absent).
    pub batches: Option<usize>,
    /// Shapes the model labels with a confidence below this are co-segmented in new batches
    /// overlapping the old ones, and take the stitched labels instead of the model's.
    pub refine_below: Option<f64>,
}

fn default_model_epochs() -> usize {
    30
}

fn default_model_learning_rate() -> f64 {
    1e-3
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
        if let Some(sample) = job.batches.sample {
            if job.model.is_none() {
                return Err(JobError::Job {
                    file,
                    message: "[batches] sample needs a [model] to label the shapes outside the sample".into(),
                });
            }
            if sample < job.batches.size {
                return Err(JobError::Job { file, message: "[batches] sample must be at least the batch size".into() });
            }
        }
        if job.compute.threads_per_task == 0 {
            return Err(JobError::Job { file, message: "[compute] threads_per_task must be at least 1".into() });
        }
        if let Some(k) = &job.cosegment.k
            && k.values().iter().any(|&k| k < 2)
        {
            return Err(JobError::Job { file, message: format!("[cosegment] k = {k}: K must be at least 2") });
        }
        if let Some(vote) = &job.vote {
            if vote.seeds.len() < 3 || !all_distinct(&vote.seeds) {
                return Err(JobError::Job {
                    file,
                    message: format!(
                        "[vote] seeds = {:?}: give three distinct seeds or more (a vote of two runs is the first of them)",
                        vote.seeds
                    ),
                });
            }
            if vote.kmeans_starts.contains(&0) || !all_distinct(&vote.kmeans_starts) {
                return Err(JobError::Job {
                    file,
                    message: format!(
                        "[vote] kmeans_starts = {:?}: give each start's epochs once, each at least 1",
                        vote.kmeans_starts
                    ),
                });
            }
            if !all_distinct(&vote.poolings) {
                return Err(JobError::Job {
                    file,
                    message: format!(
                        "[vote] poolings = {:?}: give each pooling once",
                        vote.poolings.iter().map(|p| p.name()).collect::<Vec<_>>()
                    ),
                });
            }
        }
        Ok(job)
    }

    pub(crate) fn expand(&self, template: &str, out: &str, category: &str) -> String {
        template.replace("{out}", out).replace("{category}", category)
    }
}

/// No value twice (`[vote]`'s seeds and poolings).
fn all_distinct<T: Ord + Clone>(values: &[T]) -> bool {
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    sorted.windows(2).all(|w| w[0] != w[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn job_text(prior: &str, format: &str) -> String {
        format!(
            "name = \"t\"\nout = \"out/t\"\n[input]\nformat = \"{format}\"\npath = \"in\"\n[prior]\n{prior}\nconfig = \"p.toml\"\n\
             [cosegment]\nconfig = \"c.toml\"\n[batches]\nstrategy = \"chain\"\nsize = 4\noverlap = 1\n"
        )
    }

    fn parse(text: &str) -> Result<Job, JobError> {
        let dir = tempfile::tempdir().map_err(|source| JobError::Io { file: "tempdir".into(), source })?;
        let file = dir.path().join("job.toml");
        std::fs::write(&file, text).map_err(|source| JobError::Io { file: "job.toml".into(), source })?;
        Job::from_file(&file)
    }

    #[test]
    fn the_prior_source_and_formats_are_typed_and_checked_by_name() {
        let trained = parse(&job_text("format = \"complementme\"\npath = \"d\"", "labeled-psb")).unwrap();
        assert_eq!(trained.input.format, coseg_ingest::Format::LabeledPsb);
        assert_eq!(
            trained.prior.source,
            PriorSource::Train {
                format: coseg_ingest::Format::ComplementMe,
                path: "d".into(),
                geometric_parts: Vec::new()
            }
        );
        let given = parse(&job_text("given = \"priors/{category}\"", "coseg")).unwrap();
        assert_eq!(given.prior.source, PriorSource::Given { path: "priors/{category}".into() });
        assert_eq!(given.compute.threads_per_task, 1);

        let both = parse(&job_text("given = \"g\"\nformat = \"psb\"\npath = \"d\"", "coseg")).unwrap_err();
        assert!(both.to_string().contains("job.toml") && both.to_string().contains("not both"), "{both}");
        let seeded = parse(
            &job_text("format = \"psb\"\npath = \"d\"\nseed = 3", "coseg")
                .replace("[cosegment]\n", "[cosegment]\nseed = 4\n"),
        )
        .unwrap();
        assert_eq!((seeded.prior.seed, seeded.cosegment.seed, given.prior.seed), (Some(3), Some(4), None));
        let seeded_given = parse(&job_text("given = \"g\"\nseed = 3", "coseg")).unwrap_err().to_string();
        assert!(seeded_given.contains("job.toml") && seeded_given.contains("[prior] seed"), "{seeded_given}");
        let geometric =
            parse(&job_text("format = \"meshes\"\npath = \"d\"\ngeometric_parts = [4, 8]", "coseg")).unwrap();
        assert!(
            matches!(&geometric.prior.source, PriorSource::Train { geometric_parts, .. } if geometric_parts == &[4, 8])
        );
        let turned = parse(&job_text("format = \"psb\"\npath = \"d\"\nturn = 180", "coseg")).unwrap();
        assert_eq!((turned.prior.turn, trained.prior.turn), (Some(180.0), None));
        for (prior, expected) in [
            ("given = \"g\"\nturn = 90", "[prior] turn"),
            ("format = \"psb\"\npath = \"d\"\nturn = 270", "turn = 270"),
            ("format = \"psb\"\npath = \"d\"\nturn = -5", "turn = -5"),
        ] {
            let bad = parse(&job_text(prior, "coseg")).unwrap_err().to_string();
            assert!(bad.contains("job.toml") && bad.contains(expected), "{bad}");
        }
        let one_region = parse(&job_text("format = \"meshes\"\npath = \"d\"\ngeometric_parts = [1]", "coseg"))
            .unwrap_err()
            .to_string();
        assert!(one_region.contains("job.toml") && one_region.contains("geometric_parts: 1 region"), "{one_region}");
        let given_cuts = parse(&job_text("given = \"g\"\ngeometric_parts = [4]", "coseg")).unwrap_err().to_string();
        assert!(given_cuts.contains("[prior] geometric_parts"), "{given_cuts}");
        // `Job::with_seed` seeds a trained prior and the co-segmentation, a given prior not.
        let reseeded = seeded.with_seed(7);
        assert_eq!((reseeded.prior.seed, reseeded.cosegment.seed), (Some(7), Some(7)));
        let reseeded_given = given.with_seed(7);
        assert_eq!((reseeded_given.prior.seed, reseeded_given.cosegment.seed), (None, Some(7)));
        let neither = parse(&job_text("format = \"psb\"", "coseg")).unwrap_err();
        assert!(neither.to_string().contains("needs `given`"), "{neither}");
        let sampled = job_text("given = \"g\"", "coseg").replace("overlap = 1\n", "overlap = 1\nsample = 10\n");
        let err = parse(&sampled).unwrap_err().to_string();
        assert!(err.contains("job.toml") && err.contains("sample needs a [model]"), "{err}");
        let modelled = parse(&format!("{sampled}[model]\nepochs = 3\n")).unwrap();
        assert_eq!(
            (modelled.batches.sample, modelled.model.map(|m| (m.epochs, m.batches))),
            (Some(10), Some((3, None)))
        );
        let too_small = parse(&format!("{}[model]\n", sampled.replace("sample = 10", "sample = 3"))).unwrap_err();
        assert!(too_small.to_string().contains("at least the batch size"), "{too_small}");
        let unknown = parse(&job_text("given = \"g\"", "obj")).unwrap_err().to_string();
        assert!(unknown.contains("job.toml") && unknown.contains("unknown variant `obj`"), "{unknown}");
    }

    #[test]
    fn k_is_one_number_or_one_per_category_each_at_least_two() {
        let with_k = |k: &str| {
            parse(&job_text("given = \"g\"", "coseg").replace("[cosegment]\n", &format!("[cosegment]\nk = {k}\n")))
        };
        assert_eq!(with_k("4").unwrap().cosegment.k, Some(PartCount::Every(4)));
        let each = with_k("{ chair = 4, Table = 3 }").unwrap().cosegment.k.unwrap();
        assert_eq!((each.of("Chair"), each.of("table"), each.of("lamp")), (Some(4), Some(3), None));
        assert_eq!(each.to_string(), "{ Table = 3, chair = 4 }");
        let one = with_k("{ chair = 1 }").unwrap_err().to_string();
        assert!(one.contains("job.toml") && one.contains("k = { chair = 1 }: K must be at least 2"), "{one}");
        let word = with_k("\"four\"").unwrap_err().to_string();
        assert!(word.contains("a number of parts, or a table of one number of parts per category"), "{word}");
        // The demo's categories have other part counts (the generator's part names).
        let demo = Job::from_file(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines/demo.toml")).unwrap();
        let k = demo.cosegment.k.unwrap();
        assert_eq!((k.of("chair"), k.of("table")), (Some(4), Some(3)));
    }

    #[test]
    fn a_vote_takes_three_distinct_seeds_or_more_and_its_runs_vote_no_further() {
        let voting = |seeds: &str| parse(&format!("{}[vote]\nseeds = {seeds}\n", job_text("given = \"g\"", "coseg")));
        let job = voting("[4, 0, 9]").unwrap();
        assert_eq!(job.vote.as_ref().map(|v| v.seeds.clone()), Some(vec![4, 0, 9]));
        assert_eq!(job.with_seed(4).vote, None, "a seed's run is one run");
        for bad in ["[0, 1]", "[0, 1, 1]", "[]"] {
            let err = voting(bad).unwrap_err().to_string();
            assert!(
                err.contains("job.toml") && err.contains("[vote] seeds") && err.contains("three distinct"),
                "{err}"
            );
        }
    }

    #[test]
    fn every_shipped_job_file_parses() {
        let pipelines = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../pipelines");
        let mut files = Vec::new();
        for dir in [pipelines.clone(), pipelines.join("benchmarks")] {
            for entry in std::fs::read_dir(&dir).unwrap() {
                let path = entry.unwrap().path();
                if path.extension().is_some_and(|e| e == "toml") {
                    files.push(path);
                }
            }
        }
        assert!(files.len() >= 10, "{files:?}");
        for file in files {
            let parsed = Job::from_file(&file);
            assert!(parsed.is_ok(), "{}: {:?}", file.display(), parsed.err());
        }
    }

    #[test]
    fn a_vote_over_poolings_runs_each_seed_again_per_pooling_after_the_seeds_own_runs() {
        use coseg_cosegment::Pooling;
        let text = format!("{}[vote]\nseeds = [4, 0, 9]\n", job_text("given = \"g\"", "coseg"));
        let plain = parse(&text).unwrap();
        let folders = |job: &Job| job.vote.as_ref().unwrap().runs().iter().map(VoteRun::folder).collect::<Vec<_>>();
        assert_eq!(folders(&plain), ["4", "0", "9"]);
        let pooled = parse(&format!("{text}poolings = [\"mean\"]\n")).unwrap();
        assert_eq!(folders(&pooled), ["4", "0", "9", "4-mean", "0-mean", "9-mean"]);
        let runs = pooled.vote.as_ref().unwrap().runs();
        assert_eq!((runs[3].to_string(), runs[0].to_string()), ("seed 4 (mean pooling)".into(), "seed 4".into()));
        let twice = parse(&format!("{text}poolings = [\"mean\", \"mean\"]\n")).unwrap_err().to_string();
        assert!(twice.contains("job.toml") && twice.contains("each pooling once"), "{twice}");
        let unknown = parse(&format!("{text}poolings = [\"median\"]\n")).unwrap_err().to_string();
        assert!(unknown.contains("job.toml") && unknown.contains("median"), "{unknown}");
        // A run is written with its pooling and read back; a summary's bare seed (before
        // poolings) reads as the seed's own run.
        let json = serde_json::to_string(&runs[3..4]).unwrap();
        assert_eq!(json, r#"[{"seed":4,"pooling":"mean"}]"#);
        assert_eq!(serde_json::from_str::<Vec<VoteRun>>(&json).unwrap(), &runs[3..4]);
        let bare: Vec<VoteRun> = serde_json::from_str("[4, {\"seed\": 0}]").unwrap();
        assert_eq!(bare, [VoteRun::own(4), VoteRun::own(0)]);
        assert_eq!(runs[3].pooling, Some(Pooling::Mean));
        let old = r#"{"seeds": [3, 5, 7], "medoid_seed": 5, "agreement": [1, 1, 1], "ri_errors": [null, null, null]}"#;
        let old: crate::VoteSummary = serde_json::from_str(old).unwrap();
        assert_eq!((old.runs.len(), old.medoid), (3, VoteRun::own(5)));
        // Summaries before the method was named were voted by the majority; a job votes by
        // Dawid and Skene's estimate unless it says otherwise.
        use crate::VoteMethod;
        assert_eq!(old.method, VoteMethod::Majority);
        assert_eq!(plain.vote.as_ref().unwrap().method, VoteMethod::DawidSkene);
        let majority = parse(&format!("{text}method = \"majority\"\n")).unwrap();
        assert_eq!(majority.vote.unwrap().method, VoteMethod::Majority);
        let unknown = parse(&format!("{text}method = \"mode\"\n")).unwrap_err().to_string();
        assert!(unknown.contains("job.toml") && unknown.contains("mode"), "{unknown}");
    }

    #[test]
    fn a_vote_over_k_means_starts_runs_every_run_again_per_start() {
        let text = format!("{}[vote]\nseeds = [4, 0, 9]\npoolings = [\"mean\"]\n", job_text("given = \"g\"", "coseg"));
        let started = parse(&format!("{text}kmeans_starts = [15]\n")).unwrap();
        let runs = started.vote.as_ref().unwrap().runs();
        let folders: Vec<String> = runs.iter().map(VoteRun::folder).collect();
        assert_eq!(
            folders,
            ["4", "0", "9", "4-mean", "0-mean", "9-mean"]
                .iter()
                .map(|f| f.to_string())
                .chain(
                    ["4-kmeans15", "0-kmeans15", "9-kmeans15", "4-mean-kmeans15", "0-mean-kmeans15", "9-mean-kmeans15"]
                        .map(String::from)
                )
                .collect::<Vec<_>>()
        );
        assert_eq!(runs[9].to_string(), "seed 4 (mean pooling, K-means start of 15 epochs)");
        assert_eq!(runs[6].to_string(), "seed 4 (K-means start of 15 epochs)");
        let json = serde_json::to_string(&runs[9..10]).unwrap();
        assert_eq!(json, r#"[{"seed":4,"pooling":"mean","kmeans":15}]"#);
        assert_eq!(serde_json::from_str::<Vec<VoteRun>>(&json).unwrap(), &runs[9..10]);
        // Every run but a seed's own names the folder of the seed's own run (whose prior it took).
        for (run, folder) in runs.iter().zip(&folders) {
            let own = (run.pooling.is_some() || run.kmeans.is_some()).then(|| run.seed.to_string());
            assert_eq!(VoteRun::own_folder_of(folder), own, "{folder}");
        }
        assert_eq!(VoteRun::own_folder_of("seed-1"), None);
        for bad in ["[0]", "[15, 15]"] {
            let err = parse(&format!("{text}kmeans_starts = {bad}\n")).unwrap_err().to_string();
            assert!(err.contains("job.toml") && err.contains("[vote] kmeans_starts"), "{err}");
        }
    }
}
