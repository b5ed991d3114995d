pub mod benchmark;
pub mod cosegment;
pub mod env;
pub mod eval;
pub mod export;
pub mod ingest;
pub mod label;
pub mod prior;
pub mod report;
pub mod run;
pub mod synth;
pub mod vote;

/// A vote's merges as `coseg run` and `coseg vote` print them: each with the unclaimed share
/// before and after, and why they were made.
pub(crate) fn describe_merges(merges: &[coseg_cosegment::LabelMerge]) -> String {
    if merges.is_empty() {
        return "none".to_string();
    }
    let each: Vec<String> = merges
        .iter()
        .map(|m| format!("{m} (unclaimed {:.4} → {:.4})", m.unclaimed_before, m.unclaimed_after))
        .collect();
    format!("{}: every seed's prior leaves fewer points unclaimed with the two as one part", each.join(", "))
}
