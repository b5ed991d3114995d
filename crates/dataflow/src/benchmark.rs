//! A benchmark run (`coseg benchmark pipelines/benchmarks/<name>.toml --out DIR`): the whole
//! job on a benchmark's data, scored as the job file's `[evaluate]` says, with the published
//! figures it names printed beside, as `benchmark.md` and `benchmark.json`.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Arc;
use std::time::Instant;

use coseg_eval::{Elements, EvalOptions, PublishedTable, published_key, published_tables};
use coseg_store::{CategoryKey, Dataset, RunLayout};
use serde::Serialize;

use crate::{Job, JobError, JobEvent, RunOptions, run};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchmarkCategory {
    pub ri_error: f64,
    pub ri: f64,
    /// Category-wide accuracy and mIoU (one Hungarian label map against the ground truth).
    pub accuracy: Option<f64>,
    pub miou: Option<f64>,
    /// The same under the many-to-one majority vote (BAE-NET, DAE-Net).
    pub majority_accuracy: Option<f64>,
    pub majority_miou: Option<f64>,
    /// Distinct labels the category's result uses, and their mean count per shape.
    pub labels_used: usize,
    pub parts_per_shape: f64,
    pub shapes: usize,
    pub truth_shapes: usize,
    pub missing: Vec<String>,
    pub batches: usize,
    pub consistency: f64,
    pub low_overlaps: usize,
    /// Wall time of the job that produced it (all its categories), seconds.
    pub job_seconds: f64,
    /// Published value per method, from the tables the benchmark names.
    /// The job's warnings for the category (a collapse into one part, single-part shapes).
    pub warnings: Vec<String>,
    pub published: BTreeMap<String, f64>,
}

/// A category's score on other elements than the benchmark's main ones (`[evaluate] also`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlsoScore {
    pub ri_error: f64,
    pub accuracy: Option<f64>,
    pub miou: Option<f64>,
    pub parts_per_shape: f64,
}

/// Every category scored on one more kind of element.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlsoScored {
    pub elements: Elements,
    pub area_weighted: bool,
    pub categories: BTreeMap<String, AlsoScore>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchmarkReport {
    pub name: String,
    /// `points` or `faces`.
    pub elements: Elements,
    pub area_weighted: bool,
    pub job_seconds: f64,
    pub categories: BTreeMap<String, BenchmarkCategory>,
    /// The same labels scored on `[evaluate] also`'s elements, in its order.
    pub also: Vec<AlsoScored>,
    /// The published tables the job names (`published` in `benchmark.json`).
    #[serde(rename = "published")]
    pub tables: Vec<PublishedTable>,
}

/// Runs `job` and scores its final labels against the ground truth it ingested.
pub fn run_benchmark(
    job: &Job,
    options: &RunOptions,
    events: Arc<dyn Fn(&JobEvent) + Send + Sync>,
) -> Result<BenchmarkReport, JobError> {
    let wanted = &job.evaluate.published;
    let tables: Vec<PublishedTable> = published_tables().into_iter().filter(|t| wanted.contains(&t.id)).collect();
    if let Some(unknown) = wanted.iter().find(|id| !tables.iter().any(|t| &t.id == *id)) {
        let known: Vec<String> = published_tables().into_iter().map(|t| t.id).collect();
        return Err(JobError::Job {
            file: job.name.clone(),
            message: format!("[evaluate] published: no table '{unknown}' (known: {})", known.join(", ")),
        });
    }
    let started = Instant::now();
    let summary = run(job, options, events)?;
    let job_seconds = started.elapsed().as_secs_f64();
    let layout = RunLayout::parse(&summary.out)?;
    let truth = Dataset::open(&layout.dataset())?;
    let eval = EvalOptions {
        segmentation: None,
        elements: job.evaluate.on,
        area_weighted: job.evaluate.area_weighted,
        transfer: job.evaluate.transfer,
    };
    // Area weights are for faces only, whatever the job file says.
    let weighted = |elements: Elements| eval.area_weighted && elements == Elements::Faces;
    let mut categories = BTreeMap::new();
    let mut also: Vec<AlsoScored> = job
        .evaluate
        .also
        .iter()
        .map(|&elements| AlsoScored { elements, area_weighted: weighted(elements), categories: BTreeMap::new() })
        .collect();
    for c in &summary.categories {
        let pred = Dataset::open(&layout.final_labels(&CategoryKey::of(&c.category)))?;
        for scored in &mut also {
            let report =
                coseg_eval::evaluate(&pred, &truth, &EvalOptions { elements: scored.elements, ..eval.clone() })?;
            for (name, s) in report.categories {
                let score = AlsoScore {
                    ri_error: s.ri_error,
                    accuracy: s.accuracy,
                    miou: s.miou,
                    parts_per_shape: s.parts_per_shape,
                };
                scored.categories.insert(name, score);
            }
        }
        let report = coseg_eval::evaluate(&pred, &truth, &eval)?;
        let Some((name, score)) = report.categories.into_iter().next() else { continue };
        let key = published_key(&name);
        let published = tables
            .iter()
            .flat_map(|t| t.rows.iter())
            .filter_map(|row| row.values.get(&key).map(|v| (row.method.clone(), *v)))
            .collect();
        categories.insert(
            name,
            BenchmarkCategory {
                ri_error: score.ri_error,
                ri: score.ri,
                accuracy: score.accuracy,
                miou: score.miou,
                majority_accuracy: score.majority.as_ref().map(|m| m.accuracy),
                majority_miou: score.majority.as_ref().map(|m| m.miou),
                labels_used: score.labels_used,
                parts_per_shape: score.parts_per_shape,
                shapes: score.shapes,
                truth_shapes: score.truth_shapes,
                missing: score.missing,
                batches: c.batches,
                consistency: c.consistency,
                low_overlaps: c.low_overlaps,
                job_seconds,
                warnings: c.warnings.clone(),
                published,
            },
        );
    }
    Ok(BenchmarkReport {
        name: job.name.clone(),
        elements: eval.elements,
        area_weighted: weighted(eval.elements),
        job_seconds,
        categories,
        also,
        tables,
    })
}

impl BenchmarkReport {
    /// The report as Markdown: coseg's figures per category, then the published tables with
    /// coseg's row added where the metric matches.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let on = self.elements.describe(self.area_weighted);
        let _ = writeln!(md, "# Benchmark {}\n", self.name);
        let _ = writeln!(md, "Scored on {on}; the job took {:.1} s.\n", self.job_seconds);
        let _ = writeln!(
            md,
            "| category | 1 − RI | accuracy | mIoU | accuracy (vote) | mIoU (vote) | labels used | parts per shape | shapes | batches | consistency | low overlaps |"
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        let f = |x: Option<f64>| x.map_or("–".to_string(), |v| format!("{v:.4}"));
        for (name, c) in &self.categories {
            let _ = writeln!(
                md,
                "| {name} | {:.4} | {} | {} | {} | {} | {} | {:.2} | {} of {} | {} | {:.3} | {} |",
                c.ri_error,
                f(c.accuracy),
                f(c.miou),
                f(c.majority_accuracy),
                f(c.majority_miou),
                c.labels_used,
                c.parts_per_shape,
                c.shapes,
                c.truth_shapes,
                c.batches,
                c.consistency,
                c.low_overlaps
            );
            if !c.missing.is_empty() {
                let _ = writeln!(md, "\n{name}: no prediction for {}\n", c.missing.join(", "));
            }
            for warning in &c.warnings {
                let _ = writeln!(md, "\n**WARNING {name}: {warning}**\n");
            }
        }
        for scored in &self.also {
            let on = scored.elements.describe(scored.area_weighted);
            let _ = writeln!(md, "\nAlso scored on {on}:\n");
            let _ = writeln!(md, "| category | 1 − RI | accuracy | mIoU | parts per shape |");
            let _ = writeln!(md, "|---|---|---|---|---|");
            for (name, c) in &scored.categories {
                let (accuracy, miou) = (f(c.accuracy), f(c.miou));
                let _ = writeln!(md, "| {name} | {:.4} | {accuracy} | {miou} | {:.2} |", c.ri_error, c.parts_per_shape);
            }
        }
        for table in &self.tables {
            let mut columns: Vec<String> = table.rows.iter().flat_map(|r| r.values.keys().cloned()).collect();
            columns.sort();
            columns.dedup();
            let _ = writeln!(md, "\n## {}\n", table.title);
            let _ = writeln!(md, "| method | {} |", columns.join(" | "));
            let _ = writeln!(md, "|---|{}", "---|".repeat(columns.len()));
            for row in &table.rows {
                let cells: Vec<String> = columns.iter().map(|c| f(row.values.get(c).copied())).collect();
                let _ = writeln!(md, "| {} | {} |", row.method, cells.join(" | "));
            }
            if table.metric == "ri_error" {
                let ours: Vec<String> = columns
                    .iter()
                    .map(|col| {
                        f(self.categories.iter().find(|(n, _)| published_key(n) == *col).map(|(_, c)| c.ri_error))
                    })
                    .collect();
                let _ = writeln!(md, "| **coseg (this run, {on})** | {} |", ours.join(" | "));
            }
        }
        md
    }
}
