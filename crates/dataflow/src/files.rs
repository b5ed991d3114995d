//! The JSON files a job writes beside its datasets, one type each, and their readers. Each
//! carries the layout version it was written in; a file of another version (or of none, an
//! older coseg's) is refused by name rather than half-read.
use coseg_stitch::{Overlap, OverlapPlan};
use coseg_store::{Location, RunLayout};
use serde::{Deserialize, Serialize};

use crate::JobError;
use crate::stages::CategorySummary;

/// The version of `summary.json` and `stitch.json` this coseg writes and reads.
pub const LAYOUT_VERSION: u32 = 2;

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

fn read<T: serde::de::DeserializeOwned>(
    at: &Location,
    rel: &str,
    version: fn(&T) -> u32,
) -> Result<Option<T>, JobError> {
    let Some(bytes) = at.get(rel)? else { return Ok(None) };
    let file = at.child(rel).url().to_string();
    // The version first, so that a file of another layout is named as such, not as damaged.
    let found = serde_json::from_slice::<serde_json::Value>(&bytes)
        .map_err(|e| JobError::Job { file: file.clone(), message: e.to_string() })?
        .get("layout_version")
        .and_then(serde_json::Value::as_u64);
    if found != Some(u64::from(LAYOUT_VERSION)) {
        let written = found.map_or("an older coseg (no layout version)".to_string(), |v| format!("layout version {v}"));
        return Err(JobError::Job {
            file,
            message: format!(
                "written by {written}; this coseg reads layout version {LAYOUT_VERSION} (remove it, or run the job into a new --out)"
            ),
        });
    }
    let value: T = serde_json::from_slice(&bytes).map_err(|e| JobError::Job { file, message: e.to_string() })?;
    debug_assert_eq!(version(&value), LAYOUT_VERSION);
    Ok(Some(value))
}

impl JobSummary {
    /// The summary of the job whose output is `layout`; `None` before the job finished.
    pub fn read(layout: &RunLayout) -> Result<Option<Self>, JobError> {
        read(layout.root(), RunLayout::SUMMARY, |s: &Self| s.layout_version)
    }
}

impl StitchFile {
    /// The stitch record in a category's `final/` folder; `None` before its first stitch.
    pub fn read(final_labels: &Location) -> Result<Option<Self>, JobError> {
        read(final_labels, RunLayout::STITCH, |s: &Self| s.layout_version)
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
        let summary = JobSummary { layout_version: LAYOUT_VERSION, out: "x".into(), categories: Vec::new() };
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
