//! A benchmark run (`coseg benchmark pipelines/benchmarks/<name>.toml --out DIR`): the whole
//! job on a benchmark's data, scored as the job file's `[evaluate]` says, with the published
//! figures it names printed beside, as `benchmark.md` and `benchmark.json`.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::sync::Arc;
use std::time::Instant;

use coseg_eval::{Elements, EvalOptions, EvalReport, PublishedTable, published_key, published_tables};
use coseg_store::{CategoryKey, Dataset, Location, RunLayout};
use serde::Serialize;

use crate::{Job, JobError, JobEvent, RunOptions, VoteMethod, VoteRun, VoteSummary, run};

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
    /// Batches that made two mirror-image labels one (`merge_mirrored`); with `[vote]`, the
    /// batches of the run that names the vote's labels.
    pub mirrored_batches: usize,
    pub consistency: f64,
    pub low_overlaps: usize,
    /// Wall time of the job that produced it (all its categories), seconds.
    pub job_seconds: f64,
    /// Published value per method, from the tables the benchmark names.
    /// The job's warnings for the category (a collapse into one part, single-part shapes).
    pub warnings: Vec<String>,
    pub published: BTreeMap<String, f64>,
    /// With `[vote]`: every run the vote is of, scored as the vote is (its seed spread).
    pub vote_runs: Vec<VoteRunScore>,
    /// With `[vote] kmeans_starts`: each start's runs and how far they agree (one is voted).
    pub vote_starts: Vec<crate::VoteStart>,
    /// Each true part's IoU and the labels matched to it (the category-wide Hungarian map):
    /// what names a label after the part where the ground truth names its parts.
    pub parts: Vec<coseg_eval::PartIou>,
}

/// One run of a job's `[vote]`, scored as the benchmark scores the vote.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VoteRunScore {
    pub run: VoteRun,
    /// Among the runs voted (not a start `[vote] kmeans_starts` left out).
    pub voted: bool,
    pub ri_error: f64,
    /// 1 − RI on each of `[evaluate] also`'s elements, in its order (as the vote's).
    pub also: Vec<(Elements, f64)>,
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
    /// How this host's kernels round (`coseg_nn::Runtime::numerics`, as `coseg env` prints
    /// it): a figure from a host that prints another is a draw of other roundings, not of
    /// other code (bench/README.md, session 39).
    pub numerics: String,
    pub categories: BTreeMap<String, BenchmarkCategory>,
    /// The same labels scored on `[evaluate] also`'s elements, in its order.
    pub also: Vec<AlsoScored>,
    /// The published tables the job names (`published` in `benchmark.json`).
    #[serde(rename = "published")]
    pub tables: Vec<PublishedTable>,
}

/// How the job's `[evaluate]` scores its labels (on its main elements).
fn eval_options(job: &Job) -> EvalOptions {
    EvalOptions {
        segmentation: None,
        elements: job.evaluate.on,
        area_weighted: job.evaluate.area_weighted,
        transfer: job.evaluate.transfer,
        category: None,
    }
}

/// `pred` scored as the job's `[evaluate]` says: on its main elements, then on each of `also`'s
/// in its order. A run and the seeds' vote are scored by this one function.
fn scored(job: &Job, pred: &Dataset, truth: &Dataset) -> Result<(EvalReport, Vec<EvalReport>), JobError> {
    let eval = eval_options(job);
    let also = job
        .evaluate
        .also
        .iter()
        .map(|&elements| coseg_eval::evaluate(pred, truth, &EvalOptions { elements, ..eval.clone() }))
        .collect::<Result<_, _>>()?;
    Ok((coseg_eval::evaluate(pred, truth, &eval)?, also))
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
    let eval = eval_options(job);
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
        let category_key = CategoryKey::of(&c.category);
        let pred = Dataset::open(&layout.final_labels(&category_key))?;
        let (report, also_reports) = scored(job, &pred, &truth)?;
        for (scored, also_report) in also.iter_mut().zip(also_reports) {
            for (name, s) in also_report.categories {
                let score = AlsoScore {
                    ri_error: s.ri_error,
                    accuracy: s.accuracy,
                    miou: s.miou,
                    parts_per_shape: s.parts_per_shape,
                };
                scored.categories.insert(name, score);
            }
        }
        let Some((name, score)) = report.categories.into_iter().next() else { continue };
        let mut vote_runs = Vec::new();
        for run in c.vote.iter().flat_map(VoteSummary::every_run) {
            let run_layout = RunLayout::new(layout.seed_run(&run.folder()));
            let pred = Dataset::open(&run_layout.final_labels(&category_key))?;
            let (report, also_reports) = scored(job, &pred, &truth)?;
            let ri_error = |r: &EvalReport| {
                r.categories
                    .values()
                    .next()
                    .map(|s| s.ri_error)
                    .ok_or_else(|| JobError::Failed(format!("{run}'s run: no labels of '{}' to score", c.category)))
            };
            vote_runs.push(VoteRunScore {
                run,
                voted: c.vote.as_ref().is_some_and(|v| v.runs.contains(&run)),
                ri_error: ri_error(&report)?,
                also: job
                    .evaluate
                    .also
                    .iter()
                    .zip(&also_reports)
                    .map(|(&elements, r)| Ok((elements, ri_error(r)?)))
                    .collect::<Result<_, JobError>>()?,
            });
        }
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
                mirrored_batches: c.mirrored_batches,
                consistency: c.consistency,
                low_overlaps: c.low_overlaps,
                job_seconds,
                warnings: c.warnings.clone(),
                published,
                vote_runs,
                vote_starts: c.vote.as_ref().map(|v| v.starts.clone()).unwrap_or_default(),
                parts: score.per_part,
            },
        );
    }
    Ok(BenchmarkReport {
        name: job.name.clone(),
        elements: eval.elements,
        area_weighted: weighted(eval.elements),
        job_seconds,
        numerics: coseg_nn::host_numerics_or_reason(),
        categories,
        also,
        tables,
    })
}

/// The reports' sentence naming the host's numerics fingerprint.
fn numerics_sentence(numerics: &str) -> String {
    format!(
        "libtorch numerics {numerics} (`coseg env`): a host that prints another rounds otherwise and may give other labels."
    )
}

/// The lowest, mean and highest value of one figure over a benchmark's seeds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub min: f64,
    pub mean: f64,
    pub max: f64,
}

impl Spread {
    /// `None` for no values.
    pub fn of(values: &[f64]) -> Option<Spread> {
        let first = *values.first()?;
        let (min, max) = values.iter().fold((first, first), |(lo, hi), &v| (lo.min(v), hi.max(v)));
        // Clamped: the mean of equal values can round below them (three of 0.4798438094930083
        // averaged to …0826).
        let mean = (values.iter().sum::<f64>() / values.len() as f64).clamp(min, max);
        Some(Spread { min, mean, max })
    }
}

/// One category's figures over a benchmark's seeds, each seed's value in `seeds`' order.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CategorySpread {
    pub ri_error: Vec<f64>,
    pub ri_error_spread: Spread,
    pub accuracy: Option<Spread>,
    pub miou: Option<Spread>,
    pub parts_per_shape: Spread,
    /// 1 − RI on each of `[evaluate] also`'s elements, in its order.
    pub also: Vec<(Elements, Vec<f64>, Spread)>,
    /// How many seeds' runs warned (a collapse, single-part shapes).
    pub runs_with_warnings: usize,
}

/// A benchmark run once per seed (`coseg benchmark --seeds`): a quality figure of one run
/// is one draw; the spread over seeds is what a recipe can be judged by.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeededBenchmark {
    pub name: String,
    pub seeds: Vec<u64>,
    /// Each seed's whole report, in `seeds`' order.
    pub runs: Vec<BenchmarkReport>,
    /// Per category scored by every run.
    pub categories: BTreeMap<String, CategorySpread>,
    /// Per category, the seeds' runs voted into one labelling (`vote_seeds`), scored as each
    /// run is; empty unless voted.
    pub voted: BTreeMap<String, VotedScore>,
}

/// The vote of a benchmark's seeds for one category (`crate::vote_results`), scored as each
/// seed's run is.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VotedScore {
    pub ri_error: f64,
    pub accuracy: Option<f64>,
    pub parts_per_shape: f64,
    /// The seed whose run named the labels (the runs' medoid).
    pub medoid_seed: u64,
    /// 1 − RI on each of `[evaluate] also`'s elements, in its order.
    pub also: Vec<(Elements, f64)>,
    /// Labels merged after the vote (as `[vote] merge` does).
    pub merges: Vec<coseg_cosegment::LabelMerge>,
    /// Each true part and the vote's labels matched to it (as `BenchmarkCategory::parts`).
    pub parts: Vec<coseg_eval::PartIou>,
}

impl SeededBenchmark {
    /// The spreads of the categories every run scored.
    pub fn of(name: String, seeds: Vec<u64>, runs: Vec<BenchmarkReport>) -> Self {
        let mut categories = BTreeMap::new();
        let Some(first) = runs.first() else { return Self { name, seeds, runs, categories, voted: BTreeMap::new() } };
        for category in first.categories.keys() {
            let scores: Vec<&BenchmarkCategory> = runs.iter().filter_map(|r| r.categories.get(category)).collect();
            if scores.len() < runs.len() {
                continue;
            }
            let values = |f: &dyn Fn(&BenchmarkCategory) -> Option<f64>| -> Option<Spread> {
                Spread::of(&scores.iter().map(|c| f(c)).collect::<Option<Vec<f64>>>()?)
            };
            let ri_error: Vec<f64> = scores.iter().map(|c| c.ri_error).collect();
            let also = first
                .also
                .iter()
                .enumerate()
                .filter_map(|(i, scored)| {
                    let v: Vec<f64> = runs
                        .iter()
                        .map(|r| r.also.get(i).and_then(|a| a.categories.get(category)).map(|c| c.ri_error))
                        .collect::<Option<_>>()?;
                    Some((scored.elements, v.clone(), Spread::of(&v)?))
                })
                .collect();
            let (Some(ri_error_spread), Some(parts_per_shape)) =
                (Spread::of(&ri_error), values(&|c| Some(c.parts_per_shape)))
            else {
                continue;
            };
            categories.insert(
                category.clone(),
                CategorySpread {
                    ri_error_spread,
                    ri_error,
                    accuracy: values(&|c| c.accuracy),
                    miou: values(&|c| c.miou),
                    parts_per_shape,
                    also,
                    runs_with_warnings: scores.iter().filter(|c| !c.warnings.is_empty()).count(),
                },
            );
        }
        Self { name, seeds, runs, categories, voted: BTreeMap::new() }
    }

    /// Votes every category's labels of the seeds' runs (`runs[i]` the output of seed i's run,
    /// `seed-<s>/run`) into `out/final/<category>` and scores each vote against the first
    /// run's ground truth as the job scores a run. Needs three runs or more: two runs' medoid
    /// is the first, and so is their vote.
    pub fn vote_seeds(&mut self, job: &Job, runs: &[String], out: &str) -> Result<(), JobError> {
        if runs.len() < 3 || runs.len() != self.seeds.len() {
            return Ok(());
        }
        let layouts: Vec<RunLayout> = runs.iter().map(|r| RunLayout::parse(r)).collect::<Result<_, _>>()?;
        let truth = Dataset::open(&layouts[0].dataset())?;
        let into = RunLayout::parse(out)?;
        for category in self.categories.keys() {
            let key = CategoryKey::of(category);
            let finals: Vec<_> = layouts.iter().map(|l| l.final_labels(&key)).collect();
            let voted = crate::vote_results(&finals, category, &into.final_labels(&key), VoteMethod::default())?;
            // Merged as a job's `[vote]` merges, by every seed's prior.
            let priors: Vec<Location> =
                layouts.iter().map(|l| crate::vote::own_prior(job, l, &key)).collect::<Result<_, _>>()?;
            let merges = crate::vote::merge_voted(job, &priors, category, &truth, &into.final_labels(&key))?.merges;
            // Settled as a job's `[vote]` settles, unless its `[vote] settle = false`.
            if job.vote.as_ref().is_none_or(|v| v.settle) {
                crate::vote::settle_voted(&into.final_labels(&key), &finals, category)?;
            }
            let pred = Dataset::open(&into.final_labels(&key))?;
            let (report, also_reports) = scored(job, &pred, &truth)?;
            let Some(score) = report.categories.into_values().next() else { continue };
            let also = job
                .evaluate
                .also
                .iter()
                .zip(also_reports)
                .filter_map(|(&elements, r)| r.categories.into_values().next().map(|s| (elements, s.ri_error)))
                .collect();
            self.voted.insert(
                category.clone(),
                VotedScore {
                    ri_error: score.ri_error,
                    accuracy: score.accuracy,
                    parts_per_shape: score.parts_per_shape,
                    medoid_seed: self.seeds[voted.medoid],
                    also,
                    merges,
                    parts: score.per_part,
                },
            );
        }
        Ok(())
    }

    /// The spreads as Markdown, then the published tables with the mean and range of
    /// coseg's runs; each run's own report is beside it (`seed-<s>/benchmark.md`).
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let seeds: Vec<String> = self.seeds.iter().map(u64::to_string).collect();
        let Some(first) = self.runs.first() else { return md };
        let on = first.elements.describe(first.area_weighted);
        let seconds: Vec<String> = self.runs.iter().map(|r| format!("{:.0}", r.job_seconds)).collect();
        let _ = writeln!(md, "# Benchmark {} over seeds {}\n", self.name, seeds.join(", "));
        let _ = writeln!(
            md,
            "Each seed is one whole run of the job, the seed its co-segmentation's and, where the job trains \
             its prior, the prior's training seed. Scored on {on}; the runs took {} s. {}\n",
            seconds.join(" / "),
            numerics_sentence(&first.numerics)
        );
        let range = |s: &Spread| format!("{:.4} – {:.4}", s.min, s.max);
        let mean = |s: Option<Spread>| s.map_or("–".to_string(), |s| format!("{:.4}", s.mean));
        let each = |v: &[f64]| v.iter().map(|x| format!("{x:.4}")).collect::<Vec<_>>().join(" / ");
        let _ = writeln!(
            md,
            "| category | 1 − RI, seeds {} | range | mean | accuracy (mean) | mIoU (mean) | parts per shape (mean) | runs with warnings |",
            seeds.join(" / ")
        );
        let _ = writeln!(md, "|---|---|---|---|---|---|---|---|");
        for (name, c) in &self.categories {
            let _ = writeln!(
                md,
                "| {name} | {} | {} | **{:.4}** | {} | {} | {:.2} | {} of {} |",
                each(&c.ri_error),
                range(&c.ri_error_spread),
                c.ri_error_spread.mean,
                mean(c.accuracy),
                mean(c.miou),
                c.parts_per_shape.mean,
                c.runs_with_warnings,
                self.runs.len()
            );
        }
        if !self.voted.is_empty() {
            let _ = writeln!(
                md,
                "\nThe seeds voted (`vote/final/<category>`): each point takes its most likely part given every run's \
                 label (Dawid and Skene's estimate), in the label space of the run the others agree with most (no \
                 ground truth), scored on {on}{}:\n",
                first.also.iter().map(|a| format!(" and {}", a.elements.describe(a.area_weighted))).collect::<String>()
            );
            let _ = writeln!(md, "| category | 1 − RI | also | accuracy | parts per shape | medoid seed |");
            let _ = writeln!(md, "|---|---|---|---|---|---|");
            for (name, v) in &self.voted {
                let also: Vec<String> = v.also.iter().map(|(_, x)| format!("{x:.4}")).collect();
                let also = if also.is_empty() { "–".to_string() } else { also.join(" / ") };
                let accuracy = v.accuracy.map_or("–".to_string(), |a| format!("{a:.4}"));
                let _ = writeln!(
                    md,
                    "| {name} | **{:.4}** | {also} | {accuracy} | {:.2} | {} |",
                    v.ri_error, v.parts_per_shape, v.medoid_seed
                );
            }
            for (name, v) in &self.voted {
                write_matched_parts(&mut md, name, "of the vote's labels", &v.parts);
            }
            for (name, v) in self.voted.iter().filter(|(_, v)| !v.merges.is_empty()) {
                let merges: Vec<String> = v.merges.iter().map(ToString::to_string).collect();
                let _ = writeln!(
                    md,
                    "
{name}: the vote then merged {} (every seed's prior gives the two back as one part).",
                    merges.join(", ")
                );
            }
        }
        for (i, scored) in first.also.iter().enumerate() {
            let on = scored.elements.describe(scored.area_weighted);
            let _ = writeln!(md, "\nAlso scored on {on}:\n");
            let _ = writeln!(md, "| category | 1 − RI, seeds {} | range | mean |", seeds.join(" / "));
            let _ = writeln!(md, "|---|---|---|---|");
            for (name, c) in &self.categories {
                if let Some((_, values, spread)) = c.also.get(i) {
                    let _ = writeln!(md, "| {name} | {} | {} | **{:.4}** |", each(values), range(spread), spread.mean);
                }
            }
        }
        for table in first.tables.iter().filter(|t| t.metric == "ri_error") {
            let label = format!("**coseg (mean of {} seeds, range; {on})**", self.seeds.len());
            published_table(&mut md, table, &label, &|column| {
                self.categories.iter().find(|(n, _)| published_key(n) == column).map_or("–".into(), |(_, c)| {
                    let s = c.ri_error_spread;
                    format!("{:.4} ({:.4} – {:.4})", s.mean, s.min, s.max)
                })
            });
        }
        md
    }
}

/// "{category}, each {labels} named after the true part it matches …: label 0 wing (IoU
/// 0.8066), label 1 body (0.5593); no label matched engine.", where the truth names its parts
/// (nothing where it does not).
fn write_matched_parts(md: &mut String, category: &str, labels: &str, parts: &[coseg_eval::PartIou]) {
    let named: Vec<(&coseg_eval::PartIou, &str)> =
        parts.iter().filter_map(|p| p.name.as_deref().map(|n| (p, n))).collect();
    if named.is_empty() {
        return;
    }
    let mut matched: Vec<(i32, String)> = named
        .iter()
        .flat_map(|&(p, n)| p.matched.iter().map(move |&l| (l, format!("label {l} {n} (IoU {:.4})", p.iou))))
        .collect();
    matched.sort();
    let mut line = matched.into_iter().map(|(_, text)| text).collect::<Vec<_>>().join(", ");
    let unmatched: Vec<&str> = named.iter().filter(|(p, _)| p.matched.is_empty()).map(|&(_, n)| n).collect();
    if !unmatched.is_empty() {
        line.push_str(&format!("; no label matched {}", unmatched.join(", ")));
    }
    let _ = writeln!(
        md,
        "\n{category}, each {labels} named after the true part it matches (matched against the ground truth, not learnt): {line}."
    );
}

impl BenchmarkReport {
    /// The report as Markdown: coseg's figures per category, then the published tables with
    /// coseg's row added where the metric matches.
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let on = self.elements.describe(self.area_weighted);
        let _ = writeln!(md, "# Benchmark {}\n", self.name);
        let _ = writeln!(
            md,
            "Scored on {on}; the job took {:.1} s. {}\n",
            self.job_seconds,
            numerics_sentence(&self.numerics)
        );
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
            if c.mirrored_batches > 0 {
                let _ = writeln!(
                    md,
                    "\n{name}: in {} of {} batches{} two labels were each other's mirror image and were made one (`merge_mirrored`).\n",
                    c.mirrored_batches,
                    c.batches,
                    if c.vote_runs.is_empty() { "" } else { " of the run that names the vote's labels" }
                );
            }
        }
        for (name, c) in &self.categories {
            write_matched_parts(&mut md, name, "label", &c.parts);
        }
        for (name, c) in self.categories.iter().filter(|(_, c)| !c.vote_runs.is_empty()) {
            let _ = writeln!(
                md,
                "\n{name}, the {} runs {} (`[vote]`), each scored as the vote is:\n",
                c.vote_runs.len(),
                if c.vote_starts.is_empty() { "voted" } else { "of the vote's starts" }
            );
            let also: Vec<String> =
                self.also.iter().map(|a| a.elements.describe(a.area_weighted).to_string()).collect();
            let _ = writeln!(md, "| run | 1 − RI |{}", also.iter().map(|a| format!(" on {a} |")).collect::<String>());
            let _ = writeln!(md, "|---|---|{}", "---|".repeat(also.len()));
            for r in &c.vote_runs {
                let cells: String = r.also.iter().map(|(_, v)| format!(" {v:.4} |")).collect();
                let left_out = if r.voted { "" } else { " (not voted)" };
                let _ = writeln!(md, "| {}{left_out} | {:.4} |{cells}", r.run, r.ri_error);
            }
            let each: Vec<f64> = c.vote_runs.iter().filter(|r| r.voted).map(|r| r.ri_error).collect();
            if let Some(spread) = Spread::of(&each) {
                let _ = writeln!(
                    md,
                    "\nThe voted runs' mean {:.4} (range {:.4}–{:.4}); their vote {:.4}.",
                    spread.mean, spread.min, spread.max, c.ri_error
                );
            }
            if !c.vote_starts.is_empty() {
                let _ = writeln!(
                    md,
                    "\nHow far each start's runs agree shape by shape (the most agreeing voted): {}.",
                    crate::VoteStart::describe_all(&c.vote_starts)
                );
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
            let label = format!("**coseg (this run, {on})**");
            published_table(&mut md, table, &label, &|column| {
                f(self.categories.iter().find(|(n, _)| published_key(n) == column).map(|(_, c)| c.ri_error))
            });
        }
        md
    }
}

/// A published table as Markdown, and coseg's row (`label`, `ours` of each column's
/// category) where the table's metric is coseg's 1 − RI.
fn published_table(md: &mut String, table: &PublishedTable, label: &str, ours: &dyn Fn(&str) -> String) {
    let mut columns: Vec<String> = table.rows.iter().flat_map(|r| r.values.keys().cloned()).collect();
    columns.sort();
    columns.dedup();
    let _ = writeln!(md, "\n## {}\n", table.title);
    let _ = writeln!(md, "| method | {} |", columns.join(" | "));
    let _ = writeln!(md, "|---|{}", "---|".repeat(columns.len()));
    for row in &table.rows {
        let cells: Vec<String> =
            columns.iter().map(|c| row.values.get(c).map_or("–".into(), |v| format!("{v:.4}"))).collect();
        let _ = writeln!(md, "| {} | {} |", row.method, cells.join(" | "));
    }
    if table.metric == "ri_error" {
        let cells: Vec<String> = columns.iter().map(|c| ours(c)).collect();
        let _ = writeln!(md, "| {label} | {} |", cells.join(" | "));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn category(ri_error: f64, faces: f64, warnings: Vec<String>) -> (BenchmarkCategory, AlsoScore) {
        let scored = BenchmarkCategory {
            ri_error,
            ri: 1.0 - ri_error,
            accuracy: Some(1.0 - 2.0 * ri_error),
            miou: None,
            majority_accuracy: None,
            majority_miou: None,
            labels_used: 3,
            parts_per_shape: 3.0 - ri_error,
            shapes: 22,
            truth_shapes: 22,
            missing: Vec::new(),
            batches: 1,
            mirrored_batches: 0,
            consistency: 1.0,
            low_overlaps: 0,
            job_seconds: 10.0,
            warnings,
            published: BTreeMap::new(),
            vote_runs: Vec::new(),
            vote_starts: Vec::new(),
            parts: Vec::new(),
        };
        (scored, AlsoScore { ri_error: faces, accuracy: None, miou: None, parts_per_shape: 3.0 })
    }

    fn report(chairs: (BenchmarkCategory, AlsoScore), tables: Vec<PublishedTable>) -> BenchmarkReport {
        BenchmarkReport {
            name: "coseg-chairs".into(),
            elements: Elements::Points,
            area_weighted: false,
            job_seconds: 10.0,
            numerics: "69c8322a2b5c8faa".into(),
            categories: BTreeMap::from([("chairs".to_string(), chairs.0)]),
            also: vec![AlsoScored {
                elements: Elements::Faces,
                area_weighted: false,
                categories: BTreeMap::from([("chairs".to_string(), chairs.1)]),
            }],
            tables,
        }
    }

    #[test]
    fn a_voted_job_s_report_scores_each_of_its_runs_beside_the_vote() {
        let (mut chairs, faces) = category(0.1, 0.18, Vec::new());
        let run = |pooling, ri_error, face| VoteRunScore {
            run: VoteRun { pooling, ..VoteRun::own(0) },
            voted: true,
            ri_error,
            also: vec![(Elements::Faces, face)],
        };
        chairs.vote_runs = vec![run(None, 0.2, 0.25), run(Some(coseg_cosegment::Pooling::Mean), 0.15, 0.2)];
        chairs.mirrored_batches = 1;
        let md = report((chairs, faces), Vec::new()).markdown();
        assert!(
            md.contains("chairs: in 1 of 1 batches of the run that names the vote's labels two labels were each other's mirror image"),
            "{md}"
        );
        assert!(
            md.contains("chairs, the 2 runs voted (`[vote]`)")
                && md.contains("| run | 1 − RI | on mesh faces |\n|---|---|---|\n"),
            "{md}"
        );
        assert!(md.contains("| seed 0 | 0.2000 | 0.2500 |\n| seed 0 (mean pooling) | 0.1500 | 0.2000 |"), "{md}");
        assert!(md.contains("The voted runs' mean 0.1750 (range 0.1500–0.2000); their vote 0.1000."), "{md}");
        assert!(md.contains("the job took 10.0 s. libtorch numerics 69c8322a2b5c8faa (`coseg env`)"), "{md}");
        let plain = report(category(0.1, 0.18, Vec::new()), Vec::new()).markdown();
        assert!(!plain.contains("runs voted"), "{plain}");
        assert!(!plain.contains("mirror image"), "{plain}");
        assert!(!plain.contains("named after"), "a truth without part names names no label: {plain}");
    }

    #[test]
    fn each_label_is_named_after_the_true_part_it_matches_where_the_truth_names_them() {
        let (mut chairs, faces) = category(0.1, 0.18, Vec::new());
        let part = |label, name: &str, iou, matched: Vec<i32>| coseg_eval::PartIou {
            label,
            name: Some(name.to_string()),
            iou,
            matched,
        };
        chairs.parts = vec![part(0, "back", 0.8, vec![2]), part(1, "seat", 0.9, vec![0]), part(2, "arms", 0.0, vec![])];
        let md = report((chairs, faces), Vec::new()).markdown();
        assert!(
            md.contains("chairs, each label named after the true part it matches (matched against the ground truth, not learnt): label 0 seat (IoU 0.9000), label 2 back (IoU 0.8000); no label matched arms."),
            "{md}"
        );
    }

    #[test]
    fn seeded_benchmarks_give_each_figure_its_range_and_mean_over_the_seeds() {
        let same = Spread::of(&[0.4798438094930083; 3]).unwrap();
        assert!(same.min <= same.mean && same.mean <= same.max, "{same:?}");
        let table = PublishedTable {
            id: "coseg".into(),
            title: "COSEG".into(),
            metric: "ri_error".into(),
            rows: vec![coseg_eval::PublishedRow {
                method: "AdaCoSeg".into(),
                values: BTreeMap::from([("chair".to_string(), 0.055)]),
            }],
        };
        let runs = vec![
            report(category(0.12, 0.19, Vec::new()), vec![table.clone()]),
            report(category(0.10, 0.21, vec!["collapsed".into()]), vec![table.clone()]),
            report(category(0.14, 0.20, Vec::new()), vec![table]),
        ];
        let seeded = SeededBenchmark::of("coseg-chairs".into(), vec![0, 1, 2], runs);
        let chairs = &seeded.categories["chairs"];
        assert_eq!(chairs.ri_error, vec![0.12, 0.10, 0.14]);
        let close = |s: Spread, (min, mean, max): (f64, f64, f64)| {
            (s.min - min).abs() < 1e-12 && (s.mean - mean).abs() < 1e-12 && (s.max - max).abs() < 1e-12
        };
        assert!(close(chairs.ri_error_spread, (0.10, 0.12, 0.14)), "{:?}", chairs.ri_error_spread);
        assert!(close(chairs.also[0].2, (0.19, 0.20, 0.21)), "{:?}", chairs.also[0]);
        assert!(chairs.accuracy.is_some_and(|s| close(s, (0.72, 0.76, 0.80))));
        assert_eq!((chairs.miou, chairs.runs_with_warnings), (None, 1));
        let md = seeded.markdown();
        assert!(md.contains("| chairs | 0.1200 / 0.1000 / 0.1400 | 0.1000 – 0.1400 | **0.1200** |"), "{md}");
        assert!(md.contains("| chairs | 0.1900 / 0.2100 / 0.2000 | 0.1900 – 0.2100 | **0.2000** |"), "{md}");
        assert!(
            md.contains("| **coseg (mean of 3 seeds, range; sampled points)** | 0.1200 (0.1000 – 0.1400) |"),
            "{md}"
        );
        assert!(md.contains("1 of 3"), "{md}");
        // A vote that merged two labels says so.
        let mut voted = seeded;
        let merge = coseg_cosegment::LabelMerge { into: 3, from: 4, unclaimed_before: 0.2, unclaimed_after: 0.19 };
        voted.voted.insert(
            "chairs".into(),
            VotedScore {
                ri_error: 0.1,
                accuracy: None,
                parts_per_shape: 3.0,
                medoid_seed: 1,
                also: Vec::new(),
                merges: vec![merge],
                parts: vec![coseg_eval::PartIou { label: 0, name: Some("seat".into()), iou: 0.7, matched: vec![3] }],
            },
        );
        let md = voted.markdown();
        assert!(md.contains("chairs: the vote then merged label 4 into 3 (every seed's prior"), "{md}");
        assert!(
            md.contains("chairs, each of the vote's labels named after the true part it matches (matched against the ground truth, not learnt): label 3 seat (IoU 0.7000)."),
            "{md}"
        );
    }
}
