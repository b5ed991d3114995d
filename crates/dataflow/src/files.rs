//! Every file a job writes, one type each, listed here (paths: [`RunLayout`]):
//!
//! | file | type |
//! |---|---|
//! | `dataset/`, `prior-data/<category>/`, `final/<category>/`, `added/<key>/` (datasets) | [`coseg_store::Manifest`] and the Parquet records |
//! | `_stage.json` in each input stage's folder | `StageRecord` (`crate::inputs`) |
//! | `priors/<category>/prior.safetensors` | [`coseg_prior::Checkpoint`] |
//! | `plans/<category>/<key>.json` | [`coseg_stitch::OverlapPlan`] |
//! | `batches/<category>/<key>/cosegment.json` | [`coseg_cosegment::BatchResultFile`] |
//! | `final/<category>/stitch.json` | [`StitchFile`] |
//! | `final/<category>/model/model.json` (and its weights) | [`coseg_model::ModelFile`] |
//! | `labels/<category>/<key>/<shape part>.json` | [`ModelLabelsFile`] |
//! | `summary.json` | [`JobSummary`] |
//!
//! The JSON files carry the layout version they were written in ([`RunLayout::VERSION`]);
//! one of another version (or of none, an older coseg's) is refused by name.
pub use coseg_cosegment::BatchResultFile;
pub use coseg_prior::Checkpoint;
use coseg_stitch::{Overlap, OverlapPlan};
use coseg_store::Location;
pub use coseg_store::{Manifest, RunLayout};
use serde::{Deserialize, Serialize};

use crate::JobError;
use crate::stages::CategorySummary;

/// `labels/<category>/<key>/<shape part>.json`: the labels the category model gave the
/// shapes of one of the dataset's shape parts that no batch holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelLabelsFile {
    #[serde(default)]
    pub layout_version: u32,
    pub shapes: Vec<coseg_model::ShapeLabels>,
}

/// `summary.json`: the job's result, per category.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSummary {
    #[serde(default)]
    pub layout_version: u32,
    pub out: String,
    pub categories: Vec<CategorySummary>,
}

/// `final/<category>/stitch.json`: the plan, each batch's key and map into the category's
/// labels (a later stitch after `--add` keeps them), each overlap's agreement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StitchFile {
    #[serde(default)]
    pub layout_version: u32,
    pub plan: OverlapPlan,
    pub batch_keys: Vec<String>,
    pub maps: Vec<Vec<usize>>,
    pub overlaps: Vec<Overlap>,
    pub consistency: f64,
}

impl JobSummary {
    /// The summary of the job whose output is `layout`; `None` before the job finished.
    pub fn read(layout: &RunLayout) -> Result<Option<Self>, JobError> {
        Ok(RunLayout::read_json(layout.root(), RunLayout::SUMMARY)?)
    }
}

impl StitchFile {
    /// The stitch record in a category's `final/` folder; `None` before its first stitch.
    pub fn read(final_labels: &Location) -> Result<Option<Self>, JobError> {
        Ok(RunLayout::read_json(final_labels, RunLayout::STITCH)?)
    }

    pub fn write(&self, final_labels: &Location) -> Result<(), JobError> {
        final_labels.put(RunLayout::STITCH, crate::stages::to_json("stitch", self)?.into())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_of_another_layout_version_is_refused_by_name() {
        let layout = RunLayout::parse("memory://files-test/run").unwrap();
        assert!(JobSummary::read(&layout).unwrap().is_none());
        let summary = JobSummary { layout_version: RunLayout::VERSION, out: "x".into(), categories: Vec::new() };
        layout.root().put(RunLayout::SUMMARY, serde_json::to_vec(&summary).unwrap().into()).unwrap();
        assert_eq!(JobSummary::read(&layout).unwrap(), Some(summary));
        layout.root().put(RunLayout::SUMMARY, br#"{"out": "x", "categories": []}"#.to_vec().into()).unwrap();
        let err = JobSummary::read(&layout).unwrap_err().to_string();
        assert!(err.contains("summary.json") && err.contains("an older coseg"), "{err}");
        layout.root().put(RunLayout::SUMMARY, br#"{"layout_version": 9}"#.to_vec().into()).unwrap();
        let err = JobSummary::read(&layout).unwrap_err().to_string();
        assert!(err.contains("layout version 9"), "{err}");
    }
}
