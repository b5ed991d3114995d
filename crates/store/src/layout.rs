//! Where a job's stages write, relative to its output location: the one place that names
//! the folders and files of a run, for the job itself, the report, the benchmark and tests.
//!
//! ```text
//! OUT/raw/                          built-in data ([synth]; a local folder)
//! OUT/dataset/                      the shapes to co-segment (a dataset)
//! OUT/added/<key>/                  shapes brought by `--add`, before the merge
//! OUT/prior-data/<category>/        the prior's training data (a dataset)
//! OUT/priors/<category>/            the trained prior
//! OUT/plans/<category>/<key>.json   the category's batch plan
//! OUT/batches/<category>/<key>/     one co-segmented batch (cosegment.json last)
//! OUT/final/<category>/             the category's labels (a dataset) and stitch.json
//! OUT/final/<category>/model/       its category model ([model]; model.json last)
//! OUT/labels/<category>/<key>/      labels the model gave, one file per shape part
//! OUT/summary.json                  the job's summary
//! OUT/seeds/<seed>/                 with [vote]: the job run under one seed, a whole run;
//!                                   OUT/dataset is the first seed's, OUT/final the vote
//! OUT/seeds/<seed>-<pooling>/       with [vote] poolings: the seed's prior co-segmenting
//!                                   with another pooling (a whole run, prior given)
//! ```
//!
//! An input stage's folder (`raw`, `dataset`, `prior-data/<category>`, `priors/<category>`)
//! also holds [`RunLayout::STAGE_RECORD`], the inputs it was made from.
use crate::{CategoryKey, Location, StoreError};

/// The folder of the trained priors, one per category.
const PRIORS: &str = "priors";

/// The paths of one job's output.
#[derive(Debug, Clone)]
pub struct RunLayout {
    root: Location,
}

impl RunLayout {
    /// Built-in data, a folder below the output (the generator writes local files).
    pub const RAW: &'static str = "raw";
    /// A stage's record of the inputs its folder was made from.
    pub const STAGE_RECORD: &'static str = "_stage.json";
    /// In a batch's folder, written last: the batch is finished.
    pub const BATCH_RESULT: &'static str = "cosegment.json";
    /// In `final/<category>`: the batches' keys and maps into the category's labels.
    pub const STITCH: &'static str = "stitch.json";
    pub const SUMMARY: &'static str = "summary.json";
    /// The layout version of the JSON files a run writes (`summary.json`, `stitch.json`,
    /// `cosegment.json`), each in its `layout_version` field.
    pub const VERSION: u32 = 2;

    /// Reads a run's JSON file `rel` under `at` (`None` when absent), refusing by name one
    /// written in another layout version, or in none (an older coseg's), rather than
    /// half-reading it.
    pub fn read_json<T: serde::de::DeserializeOwned>(at: &Location, rel: &str) -> Result<Option<T>, StoreError> {
        let Some(bytes) = at.get(rel)? else { return Ok(None) };
        let url = at.child(rel).url().to_string();
        let json = |source| StoreError::Json { url: url.clone(), source };
        let found = serde_json::from_slice::<serde_json::Value>(&bytes)
            .map_err(json)?
            .get("layout_version")
            .and_then(serde_json::Value::as_u64);
        if found != Some(u64::from(Self::VERSION)) {
            return Err(StoreError::Version {
                url,
                found: found
                    .map_or("an older coseg's layout (no version)".to_string(), |v| format!("layout version {v}")),
                expected: format!("layout version {} (remove it, or run into a new --out)", Self::VERSION),
            });
        }
        serde_json::from_slice(&bytes).map(Some).map_err(json)
    }

    pub fn new(root: Location) -> Self {
        Self { root }
    }

    pub fn parse(url: &str) -> Result<Self, StoreError> {
        Location::parse(url).map(Self::new)
    }

    pub fn root(&self) -> &Location {
        &self.root
    }

    pub fn dataset(&self) -> Location {
        self.root.child("dataset")
    }

    pub fn added(&self, key: &str) -> Location {
        self.root.child(&format!("added/{key}"))
    }

    pub fn prior_data(&self, category: &CategoryKey) -> Location {
        self.root.child(&format!("prior-data/{category}"))
    }

    pub fn prior(&self, category: &CategoryKey) -> Location {
        self.root.child(&format!("{PRIORS}/{category}"))
    }

    /// Every category's [`RunLayout::prior`] as a job's `[prior] given` spells it: the job
    /// puts each category's key for `{category}`.
    pub fn priors_given(&self) -> String {
        self.root.child(&format!("{PRIORS}/{{category}}")).url().to_string()
    }

    /// The plan file, relative to the root.
    pub fn plan_file(&self, category: &CategoryKey, key: &str) -> String {
        format!("plans/{category}/{key}.json")
    }

    pub fn batch(&self, category: &CategoryKey, key: &str) -> Location {
        self.root.child(&format!("batches/{category}/{key}"))
    }

    pub fn final_labels(&self, category: &CategoryKey) -> Location {
        self.root.child(&format!("final/{category}"))
    }

    /// The category model distilled from the category's stitched labels.
    pub fn model(&self, category: &CategoryKey) -> Location {
        self.root.child(&format!("final/{category}/model"))
    }

    /// With `[vote]`: one whole run of the job, by its folder's name (its seed, and its
    /// pooling when not the preset's: `coseg_dataflow::VoteRun::folder`).
    pub fn seed_run(&self, run: &str) -> Location {
        self.root.child(&format!("seeds/{run}"))
    }

    /// The labels a model (of key `key`) gave the category's shapes outside its batches.
    pub fn model_labels(&self, category: &CategoryKey, key: &str) -> Location {
        self.root.child(&format!("labels/{category}/{key}"))
    }
}
