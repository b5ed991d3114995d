//! The job as one timely dataflow. Tasks enter at worker 0, are routed to the worker that
//! runs them (categories' priors and stitches, and batches, round-robin over all workers of
//! all processes), and every outcome is broadcast back, so each worker sees the whole
//! job's progress. Timely epochs are the stages ([`Stage`]: data, ingest, priors and plans,
//! each category's batch 0 when the others start from its classifier, the other batches,
//! stitch and evaluation); an epoch starts once every outcome of the one before has arrived
//! everywhere.
use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;

use serde::{Deserialize, Serialize};
use timely::dataflow::channels::pact::Exchange;
use timely::dataflow::operators::vec::Broadcast;
use timely::dataflow::operators::vec::Input;
use timely::dataflow::operators::{Inspect, Operator, Probe};
use timely::dataflow::{InputHandleVec, ProbeHandle};

use crate::files::JobSummary;
use crate::inputs::StageOutcome;
use crate::stages::{CategorySummary, Presets, Stages, stage_error, to_json};
use crate::{Cluster, Job, JobError};

/// What the job reports as it goes (every process reports every outcome of the job).
#[derive(Debug, Clone, PartialEq)]
pub enum JobEvent {
    Stage { stage: String, outcome: StageOutcome },
    Batch { category: String, batch: usize, batches: usize, skipped: bool },
}

/// How a job runs: where it writes, the shapes `--add` brings, its workers and processes.
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Write here instead of the job file's `out`.
    pub out: Option<String>,
    /// A folder in the job's input format whose shapes join their categories as new batches.
    pub add: Option<String>,
    pub cluster: Cluster,
}

/// One unit of work, routed to one worker.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Task {
    Synth,
    Ingest,
    /// `slot` (the category's index) spreads categories over the workers; `second_thread`:
    /// a worker of the process has no task in the stage, so training may take its core.
    Prior {
        category: String,
        slot: usize,
        second_thread: bool,
    },
    /// `slot` spreads batches over the workers.
    Batch {
        category: String,
        index: usize,
        batches: usize,
        slot: usize,
    },
    Stitch {
        category: String,
        slot: usize,
    },
    Distil {
        category: String,
        slot: usize,
    },
    /// One shape part of the dataset labelled by the category model; `slot` spreads the
    /// parts of every category over the workers.
    Label {
        category: String,
        part: usize,
        slot: usize,
    },
    /// Sends the shapes the model was unsure of to new batches (`[model] refine_below`).
    Refine {
        category: String,
        slot: usize,
    },
    Finish {
        category: String,
        slot: usize,
    },
}

/// A failed task's message: its error, less a `stage …:` that the task's own name, which the
/// job's error puts first, already says (`stage prior chair: stage prior: …` read twice).
fn failure_message(task: &Task, error: JobError) -> String {
    match error {
        JobError::Stage { stage, message } if task.describe().starts_with(stage.as_str()) => message,
        other => other.to_string(),
    }
}

impl Task {
    fn route(&self) -> u64 {
        match self {
            Task::Synth | Task::Ingest => 0,
            Task::Prior { slot, .. }
            | Task::Batch { slot, .. }
            | Task::Stitch { slot, .. }
            | Task::Distil { slot, .. }
            | Task::Label { slot, .. }
            | Task::Refine { slot, .. }
            | Task::Finish { slot, .. } => *slot as u64,
        }
    }

    /// Lends the task the core of an idle worker, if it has use for one: a prior's
    /// training (its result is the same to the bit with or without, `coseg_prior::train`).
    fn lend_second_thread(&mut self) -> bool {
        match self {
            Task::Prior { second_thread, .. } => {
                *second_thread = true;
                true
            }
            _ => false,
        }
    }

    fn describe(&self) -> String {
        match self {
            Task::Synth => "synth".into(),
            Task::Ingest => "ingest".into(),
            Task::Prior { category, .. } => format!("prior {category}"),
            Task::Batch { category, index, .. } => format!("cosegment {category} batch {index}"),
            Task::Stitch { category, .. } => format!("stitch {category}"),
            Task::Distil { category, .. } => format!("model {category}"),
            Task::Label { category, part, .. } => format!("label {category} part {part}"),
            Task::Refine { category, .. } => format!("refine {category}"),
            Task::Finish { category, .. } => format!("finish {category}"),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
enum Report {
    Synth(StageOutcome),
    Ingest {
        outcome: StageOutcome,
        categories: Vec<String>,
    },
    Prior {
        outcome: StageOutcome,
        batches: usize,
    },
    Batch {
        skipped: bool,
    },
    Stitch(CategorySummary),
    /// The model's outcome, and the category's shape parts for the labelling stage.
    Distil {
        outcome: StageOutcome,
        parts: usize,
    },
    Label {
        skipped: bool,
        shapes: usize,
    },
    /// The category's batches before the refinement, and with its new ones.
    Refine {
        base: usize,
        batches: usize,
    },
    Finish(CategorySummary),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Outcome {
    task: Task,
    /// The error's text when the task failed (the other tasks of its stage still finish).
    result: Result<Report, String>,
}

fn perform(stages: &mut Stages, task: &Task) -> Result<Report, JobError> {
    Ok(match task {
        Task::Synth => Report::Synth(stages.synth()?),
        Task::Ingest => {
            let (outcome, categories) = stages.ingest()?;
            Report::Ingest { outcome, categories }
        }
        Task::Prior { category, second_thread, .. } => {
            let (outcome, batches) = stages.prior(category, *second_thread)?;
            Report::Prior { outcome, batches }
        }
        Task::Batch { category, index, .. } => Report::Batch { skipped: stages.batch(category, *index)? },
        Task::Stitch { category, .. } => Report::Stitch(stages.stitch(category)?),
        Task::Distil { category, .. } => {
            let (outcome, parts) = stages.distil(category)?;
            Report::Distil { outcome, parts }
        }
        Task::Label { category, part, .. } => {
            let (skipped, shapes) = stages.label_part(category, *part)?;
            Report::Label { skipped, shapes }
        }
        Task::Refine { category, .. } => {
            let (base, batches) = stages.refine(category)?;
            Report::Refine { base, batches }
        }
        Task::Finish { category, .. } => Report::Finish(stages.finish(category)?),
    })
}

fn event_of(outcome: &Outcome) -> Option<JobEvent> {
    let Ok(report) = &outcome.result else { return None };
    let stage = |how: &StageOutcome| JobEvent::Stage { stage: outcome.task.describe(), outcome: how.clone() };
    Some(match (report, &outcome.task) {
        (
            Report::Synth(how)
            | Report::Ingest { outcome: how, .. }
            | Report::Prior { outcome: how, .. }
            | Report::Distil { outcome: how, .. },
            _,
        ) => stage(how),
        (Report::Batch { skipped }, Task::Batch { category, index, batches, .. }) => {
            JobEvent::Batch { category: category.clone(), batch: *index, batches: *batches, skipped: *skipped }
        }
        (Report::Stitch(_), _) => stage(&StageOutcome::Computed("every run stitches".into())),
        (Report::Label { skipped: true, .. }, _) => stage(&StageOutcome::Reused),
        (Report::Label { shapes, .. }, _) => {
            stage(&StageOutcome::Computed(format!("{shapes} shapes outside the batches")))
        }
        (Report::Refine { base, batches }, _) if batches == base => return None,
        (Report::Refine { base, batches }, _) => stage(&StageOutcome::Computed(format!(
            "{} new batches for the shapes the model was unsure of",
            batches - base
        ))),
        (Report::Finish(_), _) => stage(&StageOutcome::Computed("the batches' and the model's labels joined".into())),
        (Report::Batch { .. }, _) => return None,
    })
}

/// The job's stages, in order; each is one timely epoch, which starts once every outcome of
/// the one before has arrived at every worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stage {
    Synth,
    Ingest,
    /// Each category's prior and batch plan.
    Priors,
    /// Each category's batch 0, alone, when the others start from it (`warm_start`).
    FirstBatches,
    /// The (other) batches.
    Batches,
    /// Stitching and evaluation, per category.
    Stitch,
    /// Each category's model (`[model]`), distilled from its stitched labels.
    Distil,
    /// The shapes outside the batches labelled by the model, one shape part per task.
    Label,
    /// Each category's shapes the model was unsure of, planned into new batches.
    Refine,
    /// Those batches.
    RefineBatches,
    /// The stitched and the model's labels joined and scored, per category.
    Finish,
}

impl Stage {
    const ALL: [Stage; 11] = [
        Stage::Synth,
        Stage::Ingest,
        Stage::Priors,
        Stage::FirstBatches,
        Stage::Batches,
        Stage::Stitch,
        Stage::Distil,
        Stage::Label,
        Stage::Refine,
        Stage::RefineBatches,
        Stage::Finish,
    ];

    /// The timely epoch the stage's tasks are sent at.
    fn epoch(self) -> u64 {
        self as u64
    }
}

/// The tasks of `stage`, from the outcomes so far (worker 0 only sends them); with
/// `warm_start`, batch 0 of every category runs in a stage of its own before the others;
/// without `model`, the model's stages have none.
fn tasks(stage: Stage, outcomes: &[Outcome], warm_start: bool, model: bool) -> Vec<Task> {
    let categories: Vec<String> = outcomes
        .iter()
        .find_map(|o| match &o.result {
            Ok(Report::Ingest { categories, .. }) => Some(categories.clone()),
            _ => None,
        })
        .unwrap_or_default();
    match stage {
        Stage::Synth => vec![Task::Synth],
        Stage::Ingest => vec![Task::Ingest],
        Stage::Priors => categories
            .into_iter()
            .enumerate()
            .map(|(slot, category)| Task::Prior { category, slot, second_thread: false })
            .collect(),
        Stage::FirstBatches | Stage::Batches => {
            let first = match (stage, warm_start) {
                (Stage::FirstBatches, false) => return Vec::new(),
                (Stage::FirstBatches, true) => 0..1,
                (_, true) => 1..usize::MAX,
                (_, false) => 0..usize::MAX,
            };
            let batches = |category: &str| {
                reported(outcomes, |task, report| match (task, report) {
                    (Task::Prior { category: c, .. }, Report::Prior { batches, .. }) if c == category => Some(*batches),
                    _ => None,
                })
            };
            spread(&categories, batches, |category, index, batches, slot| {
                first.contains(&index).then(|| Task::Batch { category: category.to_string(), index, batches, slot })
            })
        }
        Stage::Stitch => {
            categories.into_iter().enumerate().map(|(slot, category)| Task::Stitch { category, slot }).collect()
        }
        Stage::Distil | Stage::Label | Stage::Refine | Stage::RefineBatches | Stage::Finish if !model => Vec::new(),
        Stage::Distil => {
            categories.into_iter().enumerate().map(|(slot, category)| Task::Distil { category, slot }).collect()
        }
        Stage::Label => {
            let parts = |category: &str| {
                reported(outcomes, |task, report| match (task, report) {
                    (Task::Distil { category: c, .. }, Report::Distil { parts, .. }) if c == category => Some(*parts),
                    _ => None,
                })
            };
            spread(&categories, parts, |category, part, _, slot| {
                Some(Task::Label { category: category.to_string(), part, slot })
            })
        }
        Stage::Refine => {
            categories.into_iter().enumerate().map(|(slot, category)| Task::Refine { category, slot }).collect()
        }
        Stage::RefineBatches => {
            // The refinement's batches come after the category's own (`base` of them).
            let refined = |category: &str, base: bool| {
                reported(outcomes, |task, report| match (task, report) {
                    (Task::Refine { category: c, .. }, Report::Refine { base: b, batches }) if c == category => {
                        Some(if base { *b } else { *batches })
                    }
                    _ => None,
                })
            };
            spread(
                &categories,
                |c| refined(c, false),
                |category, index, batches, slot| {
                    (index >= refined(category, true)).then(|| Task::Batch {
                        category: category.to_string(),
                        index,
                        batches,
                        slot,
                    })
                },
            )
        }
        Stage::Finish => {
            categories.into_iter().enumerate().map(|(slot, category)| Task::Finish { category, slot }).collect()
        }
    }
}

/// Lends the cores of a stage's idle workers to its tasks: a process whose `per_process`
/// workers hold fewer tasks of the stage than workers gives that many of its tasks a second
/// thread (a one-category job with `-w 2` trained its prior on one core while the other
/// waited: issue 15). Workers of other processes are not lent: a process may be on a host of
/// its own. Worker `i` is process `i / per_process`'s, and a task goes to worker `route %
/// peers` (timely's exchange).
fn lend_idle_workers(tasks: &mut [Task], peers: usize, per_process: usize) {
    let (peers, per_process) = (peers.max(1), per_process.max(1));
    let process_of = |task: &Task| (task.route() as usize % peers) / per_process;
    for process in 0..peers.div_ceil(per_process) {
        let held = tasks.iter().filter(|t| process_of(t) == process).count();
        let mut idle = per_process.saturating_sub(held);
        for task in tasks.iter_mut().filter(|t| process_of(t) == process) {
            if idle == 0 {
                break;
            }
            if task.lend_second_thread() {
                idle -= 1;
            }
        }
    }
}

/// The first successful outcome's count that `count` reads (0 when none has one).
fn reported(outcomes: &[Outcome], count: impl Fn(&Task, &Report) -> Option<usize>) -> usize {
    outcomes.iter().find_map(|o| o.result.as_ref().ok().and_then(|r| count(&o.task, r))).unwrap_or(0)
}

/// The tasks of every category's units (`units` of each: batches, shape parts), through
/// `task`, which may skip a unit; slots run across categories, so the units of small
/// categories spread over the workers too.
fn spread(
    categories: &[String],
    units: impl Fn(&str) -> usize,
    task: impl Fn(&str, usize, usize, usize) -> Option<Task>,
) -> Vec<Task> {
    let mut tasks = Vec::new();
    for category in categories {
        let count = units(category);
        for unit in 0..count {
            if let Some(t) = task(category, unit, count, tasks.len()) {
                tasks.push(t);
            }
        }
    }
    tasks
}

/// The summary of a finished job, from its outcomes.
fn summary(out: String, outcomes: &[Outcome]) -> JobSummary {
    // A category's finished summary (over the model's labels too) replaces its stitch's.
    let finished: Vec<&CategorySummary> = outcomes
        .iter()
        .filter_map(|o| match &o.result {
            Ok(Report::Finish(summary)) => Some(summary),
            _ => None,
        })
        .collect();
    let mut categories: Vec<CategorySummary> = outcomes
        .iter()
        .filter_map(|o| match &o.result {
            Ok(Report::Stitch(summary)) => {
                Some(finished.iter().find(|f| f.category == summary.category).map_or(summary, |f| *f).clone())
            }
            _ => None,
        })
        .collect();
    for summary in &mut categories {
        summary.batches_reused = outcomes
            .iter()
            .filter(|o| {
                matches!((&o.task, &o.result), (Task::Batch { category, .. }, Ok(Report::Batch { skipped: true }))
                    if *category == summary.category)
            })
            .count();
    }
    // Category order does not depend on which worker finished first.
    categories.sort_by(|a, b| a.category.cmp(&b.category));
    JobSummary { layout_version: coseg_store::RunLayout::VERSION, out, categories }
}

/// One worker's part of the job.
fn work(
    worker: &mut timely::worker::Worker,
    job: &Job,
    out_dir: &str,
    presets: &Presets,
    options: &RunOptions,
    on_event: &Arc<dyn Fn(&JobEvent) + Send + Sync>,
) -> Result<JobSummary, JobError> {
    coseg_nn::Runtime::cpu(job.compute.threads_per_task);
    let index = worker.index();
    // One worker per process reports, so a process shows every outcome once.
    let reporter = index.is_multiple_of(options.cluster.threads.max(1));
    let stages = Rc::new(RefCell::new(Stages::new(job, out_dir, presets, options.add.as_deref())?));
    let outcomes: Rc<RefCell<Vec<Outcome>>> = Rc::new(RefCell::new(Vec::new()));

    let (mut input, probe): (InputHandleVec<u64, Task>, ProbeHandle<u64>) = worker.dataflow::<u64, _, _>(|scope| {
        let (input, tasks) = scope.new_input::<Task>();
        let probe = ProbeHandle::new();
        let seen = outcomes.clone();
        let on_event = on_event.clone();
        tasks
            .unary(Exchange::new(|task: &Task| task.route()), "Stage", move |_, _| {
                move |input, output| {
                    input.for_each_stamp(|cap, data| {
                        let mut session = output.session(&cap);
                        for batch in data {
                            for task in batch.drain(..) {
                                tracing::info!(worker = index, task = task.describe(), "start");
                                // A panicking task would leave the other workers waiting for
                                // this one forever: it becomes a failed outcome instead.
                                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                                    perform(&mut stages.borrow_mut(), &task).map_err(|e| failure_message(&task, e))
                                }))
                                .unwrap_or_else(|panic| Err(format!("panicked: {}", coseg_nn::panic_message(&*panic))));
                                if let Err(message) = &result {
                                    tracing::error!(worker = index, task = task.describe(), message, "failed");
                                }
                                session.give(Outcome { task, result });
                            }
                        }
                    });
                }
            })
            .container::<Vec<Outcome>>()
            .broadcast()
            .inspect(move |outcome: &Outcome| {
                if reporter && let Some(event) = event_of(outcome) {
                    on_event(&event);
                }
                seen.borrow_mut().push(outcome.clone());
            })
            .probe_with(&probe);
        (input, probe)
    });

    for stage in Stage::ALL {
        if index == 0 {
            let mut stage_tasks =
                tasks(stage, &outcomes.borrow(), job.cosegment.warm_start.is_some(), job.model.is_some());
            lend_idle_workers(&mut stage_tasks, worker.peers(), options.cluster.threads);
            for task in stage_tasks {
                input.send(task);
            }
        }
        input.advance_to(stage.epoch() + 1);
        while probe.less_than(input.time()) {
            // Park while waiting: a spinning worker would take a core from the one that works.
            worker.step_or_park(None);
        }
        // Every worker has the same outcomes here, so every worker stops at the same stage.
        if let Some(failed) = outcomes.borrow().iter().find(|o| o.result.is_err()) {
            let message = failed.result.clone().err().unwrap_or_default();
            return Err(stage_error(&failed.task.describe(), message));
        }
    }
    let root = coseg_store::Location::parse(out_dir)?;
    let summary = summary(root.url().to_string(), &outcomes.borrow());
    if index == 0 {
        root.put(coseg_store::RunLayout::SUMMARY, to_json("summary", &summary)?.into())?;
    }
    Ok(summary)
}

/// Runs `job` as this process's part of a (possibly one-process) timely cluster; a job with a
/// `[vote]` runs once per seed (and pooling), and its runs are voted (`crate::vote::run_voted`).
pub fn run(
    job: &Job,
    options: &RunOptions,
    on_event: Arc<dyn Fn(&JobEvent) + Send + Sync>,
) -> Result<JobSummary, JobError> {
    match &job.vote {
        Some(vote) => crate::vote::run_voted(job, vote, options, on_event),
        None => run_once(job, options, on_event),
    }
}

/// Sizes rayon's pool (grouping plans in the batches) to this process's share of the host's
/// cores, as libtorch gets: a pool over every core in each process oversubscribes the host,
/// and rayon's idle threads spin before they sleep, taking time from the other processes (on
/// 2,000 synthetic chairs, 2 processes: batches 31–33 s without this, 26.5 s with it). The
/// pool is the process's, built once: the first call sizes it, later ones keep it.
pub(crate) fn size_rayon_pool(job: &Job, workers: usize) {
    let share = job.compute.threads_per_task * workers.max(1);
    if rayon::ThreadPoolBuilder::new().num_threads(share).build_global().is_err() {
        tracing::debug!(share, "rayon's pool was already built; keeping it");
    }
}

/// One run of `job` (no vote): every stage over the cluster's workers.
pub(crate) fn run_once(
    job: &Job,
    options: &RunOptions,
    on_event: Arc<dyn Fn(&JobEvent) + Send + Sync>,
) -> Result<JobSummary, JobError> {
    let out_dir = options.out.clone().unwrap_or_else(|| job.out.clone());
    coseg_store::Location::parse(&out_dir)?;
    let presets = Presets::read(job)?;
    options.cluster.warn_if_oversubscribed(job.compute.threads_per_task);
    size_rayon_pool(job, options.cluster.threads);
    let (builders, others) = options.cluster.connect()?;
    let (job, options) = (job.clone(), options.clone());
    let guards = timely::execute::execute_from(builders, others, timely::WorkerConfig::default(), move |worker| {
        work(worker, &job, &out_dir, &presets, &options, &on_event).map_err(|e| e.to_string())
    })
    .map_err(JobError::Cluster)?;
    let mut first: Option<JobSummary> = None;
    for result in guards.join() {
        match result {
            Ok(Ok(summary)) => {
                first.get_or_insert(summary);
            }
            Ok(Err(message)) => return Err(JobError::Failed(message)),
            Err(panic) => return Err(JobError::Cluster(format!("a worker panicked: {panic}"))),
        }
    }
    first.ok_or_else(|| JobError::Cluster("no worker ran".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn done(task: Task, report: Report) -> Outcome {
        Outcome { task, result: Ok(report) }
    }

    #[test]
    fn a_prior_takes_the_core_of_a_worker_of_its_process_with_nothing_to_do() {
        let priors = |n: usize| -> Vec<Task> {
            (0..n).map(|slot| Task::Prior { category: format!("c{slot}"), slot, second_thread: false }).collect()
        };
        let lent = |mut tasks: Vec<Task>, peers: usize, per_process: usize| -> Vec<bool> {
            lend_idle_workers(&mut tasks, peers, per_process);
            tasks.iter().map(|t| matches!(t, Task::Prior { second_thread: true, .. })).collect()
        };
        // One category, two workers: the idle one's core goes to the prior.
        assert_eq!(lent(priors(1), 2, 2), [true]);
        // As many categories as workers, or one worker: none idle.
        assert_eq!(lent(priors(2), 2, 2), [false, false]);
        assert_eq!(lent(priors(1), 1, 1), [false]);
        // Two processes of one worker each: the idle worker is another process's, maybe
        // another host's, so nothing is lent.
        assert_eq!(lent(priors(1), 2, 1), [false]);
        // Three categories on four workers: one idle worker, one second thread.
        assert_eq!(lent(priors(3), 4, 4), [true, false, false]);
        // Two processes of two workers, three categories: process 0 holds c0, c1 (workers 0,
        // 1), process 1 holds c2 (worker 2) and has worker 3 idle.
        assert_eq!(lent(priors(3), 4, 2), [false, false, true]);
        // Tasks with no use for a second thread take none.
        let batch = Task::Batch { category: "c0".into(), index: 0, batches: 1, slot: 0 };
        let mut tasks = vec![batch.clone()];
        lend_idle_workers(&mut tasks, 2, 2);
        assert_eq!(tasks, vec![batch]);
    }

    #[test]
    fn stages_issue_their_tasks_from_the_outcomes_before_them() {
        let mut outcomes = vec![done(
            Task::Ingest,
            Report::Ingest { outcome: StageOutcome::Reused, categories: vec!["chair".into(), "table".into()] },
        )];
        assert_eq!(tasks(Stage::Priors, &outcomes, false, false).len(), 2);
        outcomes.push(done(
            Task::Prior { category: "chair".into(), slot: 0, second_thread: false },
            Report::Prior { outcome: StageOutcome::Reused, batches: 3 },
        ));
        outcomes.push(done(
            Task::Prior { category: "table".into(), slot: 1, second_thread: false },
            Report::Prior { outcome: StageOutcome::Computed("not made yet".into()), batches: 2 },
        ));
        assert!(
            tasks(Stage::FirstBatches, &outcomes, false, false).is_empty(),
            "no first-batch stage without warm_start"
        );
        let batches = tasks(Stage::Batches, &outcomes, false, false);
        // Slots run across categories, so the batches of small categories spread over workers too.
        let slots: Vec<usize> =
            batches.iter().map(|t| if let Task::Batch { slot, .. } = t { *slot } else { 99 }).collect();
        assert_eq!(slots, vec![0, 1, 2, 3, 4]);
        assert_eq!(batches.iter().map(Task::route).collect::<Vec<_>>(), vec![0, 1, 2, 3, 4]);
        assert!(matches!(&batches[3], Task::Batch { category, index: 0, batches: 2, .. } if category == "table"));
        // Categories spread over the workers; a category's prior and stitch go to the same one.
        let priors: Vec<u64> = tasks(Stage::Priors, &outcomes, false, false).iter().map(Task::route).collect();
        assert_eq!(priors, vec![0, 1]);
        let stitches = tasks(Stage::Stitch, &outcomes, false, false);
        assert_eq!(stitches.iter().map(Task::route).collect::<Vec<_>>(), priors);
        assert!(matches!(&stitches[1], Task::Stitch { category, .. } if category == "table"));

        // With warm_start, every category's batch 0 runs a stage before its other batches.
        let index_of =
            |t: &Task| if let Task::Batch { category, index, .. } = t { (category.clone(), *index) } else { panic!() };
        let first: Vec<(String, usize)> =
            tasks(Stage::FirstBatches, &outcomes, true, false).iter().map(index_of).collect();
        assert_eq!(first, vec![("chair".into(), 0), ("table".into(), 0)]);
        let rest: Vec<(String, usize)> = tasks(Stage::Batches, &outcomes, true, false).iter().map(index_of).collect();
        assert_eq!(rest, vec![("chair".into(), 1), ("chair".into(), 2), ("table".into(), 1)]);

        // The model's stages have tasks only with a [model]; labelling has one per shape part,
        // slots running across categories.
        for stage in [Stage::Distil, Stage::Label, Stage::Finish] {
            assert!(tasks(stage, &outcomes, false, false).is_empty());
        }
        assert_eq!(tasks(Stage::Distil, &outcomes, false, true).iter().map(Task::route).collect::<Vec<_>>(), priors);
        for (category, parts) in [("chair", 2), ("table", 1)] {
            outcomes.push(done(
                Task::Distil { category: category.into(), slot: 0 },
                Report::Distil { outcome: StageOutcome::Reused, parts },
            ));
        }
        let labels: Vec<(String, usize, u64)> = tasks(Stage::Label, &outcomes, false, true)
            .iter()
            .map(|t| match t {
                Task::Label { category, part, .. } => (category.clone(), *part, t.route()),
                _ => panic!("{t:?}"),
            })
            .collect();
        assert_eq!(labels, vec![("chair".into(), 0, 0), ("chair".into(), 1, 1), ("table".into(), 0, 2)]);
    }

    #[test]
    fn the_summary_counts_reused_batches_and_does_not_depend_on_arrival_order() {
        let category = |name: &str| CategorySummary {
            category: name.into(),
            shapes: 4,
            batches: 2,
            batches_reused: 0,
            consistency: 1.0,
            low_overlaps: 0,
            labels_used: 2,
            ri_error: None,
            accuracy: None,
            miou: None,
            parts_per_shape: 2.0,
            warnings: Vec::new(),
            model: None,
            vote: None,
            merges: Vec::new(),
            mirrored_batches: 0,
        };
        let batch = |c: &str, index: usize, skipped: bool| {
            done(Task::Batch { category: c.into(), index, batches: 2, slot: index }, Report::Batch { skipped })
        };
        let outcomes = vec![
            done(Task::Stitch { category: "table".into(), slot: 1 }, Report::Stitch(category("table"))),
            batch("chair", 0, true),
            batch("chair", 1, false),
            batch("table", 0, true),
            batch("table", 1, true),
            done(Task::Stitch { category: "chair".into(), slot: 0 }, Report::Stitch(category("chair"))),
        ];
        let summary = summary("out".into(), &outcomes);
        let names: Vec<&str> = summary.categories.iter().map(|c| c.category.as_str()).collect();
        assert_eq!(names, vec!["chair", "table"]);
        assert_eq!(summary.categories[0].batches_reused, 1);
        assert_eq!(summary.categories[1].batches_reused, 2);
        let failed = Outcome { task: Task::Ingest, result: Err("bad file".into()) };
        assert_eq!(event_of(&failed), None);
    }
}
