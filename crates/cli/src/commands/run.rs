use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use coseg_dataflow::{Cluster, Job, JobEvent, RunOptions, StageOutcome};

/// `-h` is timely's hostfile flag (as in every timely program), so help is `--help` only.
#[derive(Debug, clap::Args)]
#[command(disable_help_flag = true)]
pub struct RunArgs {
    /// Print help.
    #[arg(long, action = clap::ArgAction::Help)]
    help: Option<bool>,
    /// The job file, e.g. pipelines/demo.toml.
    job: PathBuf,
    /// Write here instead of the job file's `out`.
    #[arg(long)]
    out: Option<String>,
    /// A folder in the job's input format: its shapes join their (finished) categories as
    /// new batches overlapping the old ones (old batches and label ids are kept), or, when
    /// the job has a `[model]`, are labelled by the category's model without new batches.
    #[arg(long)]
    add: Option<String>,
    #[command(flatten)]
    cluster: ClusterArgs,
}

/// Workers and processes of a job, with timely's flags.
#[derive(Debug, clap::Args)]
pub struct ClusterArgs {
    /// Worker threads in this process; default: this host's cores over the job's
    /// `[compute] threads_per_task` (each task computes with that many, whatever `-w`, so
    /// the labels do not depend on it).
    #[arg(short = 'w', long)]
    threads: Option<usize>,
    /// Processes of the job (all of them need --hostfile and their own --process).
    #[arg(short = 'n', long, default_value_t = 1)]
    processes: usize,
    /// This process's index, 0..processes.
    #[arg(short = 'p', long, default_value_t = 0)]
    process: usize,
    /// One host:port per process, in process order.
    #[arg(short = 'h', long)]
    hostfile: Option<PathBuf>,
    /// Seconds to wait for every process to connect.
    #[arg(long, default_value_t = 120)]
    connect_timeout: u64,
}

impl ClusterArgs {
    pub fn process_index(&self) -> usize {
        self.process
    }

    /// The cluster for `job`.
    pub fn cluster(&self, job: &Job) -> Cluster {
        // Default: as many workers as the host's cores hold tasks of `threads_per_task`.
        let threads =
            self.threads.unwrap_or_else(|| coseg_nn::Runtime::threads_per_worker(job.compute.threads_per_task));
        Cluster {
            threads,
            processes: self.processes,
            process: self.process,
            hostfile: self.hostfile.clone(),
            connect_timeout: Duration::from_secs(self.connect_timeout),
        }
    }
}

pub fn run(args: RunArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let job = Job::from_file(&args.job)?;
    let options = RunOptions { out: args.out, add: args.add, cluster: args.cluster.cluster(&job) };
    let bar = progress.bar(0, "run");
    let summary = coseg_dataflow::run(&job, &options, job_events(&bar))?;
    bar.finish_and_clear();
    println!("run {}: {}", job.name, summary.out);
    println!(
        "| category | shapes | batches (reused) | labels used | consistency | low overlaps | 1 − RI | accuracy | mIoU |\n|---|---|---|---|---|---|---|---|---|"
    );
    for c in &summary.categories {
        let score = |x: Option<f64>| x.map_or("–".to_string(), |r| format!("{r:.4}"));
        let (ri, accuracy, miou) = (score(c.ri_error), score(c.accuracy), score(c.miou));
        println!(
            "| {} | {} | {} ({}) | {} | {:.3} | {} | {ri} | {accuracy} | {miou} |",
            c.category, c.shapes, c.batches, c.batches_reused, c.labels_used, c.consistency, c.low_overlaps
        );
    }
    for c in &summary.categories {
        if let Some(m) = &c.model {
            let least = coseg_model::describe_confidences(&m.least_confident);
            let mean = m.mean_confidence.map_or("–".to_string(), |c| format!("{c:.3}"));
            println!(
                "model {}: learnt the stitched labels of {} shapes (agreement {:.3}); labelled {} other shapes, mean confidence {mean}{}{}",
                c.category,
                m.trained_on,
                m.agreement,
                m.labelled,
                if m.refined > 0 {
                    format!(" ({} it was unsure of went to new batches)", m.refined)
                } else {
                    String::new()
                },
                if least.is_empty() { String::new() } else { format!("; least confident: {least}") }
            );
        }
    }
    for c in &summary.categories {
        if let Some(v) = &c.vote {
            let runs: Vec<String> = v.runs.iter().map(ToString::to_string).collect();
            let agreement: Vec<String> = v.agreement.iter().map(|a| format!("{a:.3}")).collect();
            let scores: Vec<String> =
                v.ri_errors.iter().map(|r| r.map_or("–".to_string(), |r| format!("{r:.4}"))).collect();
            println!(
                "vote {}: the runs of {} voted per point in {}'s label space; each run agrees with the vote on {} of the points{}{}",
                c.category,
                runs.join(", "),
                v.medoid,
                agreement.join(" / "),
                if v.ri_errors.iter().any(Option::is_some) {
                    format!("; the runs' own 1 − RI {}", scores.join(" / "))
                } else {
                    String::new()
                },
                if v.least_agreed.is_empty() {
                    String::new()
                } else {
                    format!("; they agree least on {}", coseg_model::describe_confidences(&v.least_agreed))
                }
            );
        }
    }
    for (c, v) in summary.categories.iter().filter_map(|c| c.vote.as_ref().map(|v| (c, v))) {
        if !v.starts.is_empty() {
            println!(
                "vote {}: how far each start's runs agree shape by shape: {}",
                c.category,
                coseg_dataflow::VoteStart::describe_all(&v.starts)
            );
        }
    }
    for c in summary.categories.iter().filter(|c| !c.merges.is_empty()) {
        println!("merged {}: {}", c.category, super::describe_merges(&c.merges));
    }
    for c in summary.categories.iter().filter(|c| c.mirrored_batches > 0) {
        println!(
            "mirror images {}: two labels made one (a left and a right copy of a part) in {} of {} batches",
            c.category, c.mirrored_batches, c.batches
        );
    }
    for c in &summary.categories {
        for warning in &c.warnings {
            eprintln!("WARNING {}: {warning}", c.category);
        }
    }
    Ok(())
}

/// Progress-bar updates and log lines for a job's events.
pub fn job_events(bar: &indicatif::ProgressBar) -> Arc<dyn Fn(&JobEvent) + Send + Sync> {
    let events = bar.clone();
    Arc::new(move |event: &JobEvent| match event {
        JobEvent::Stage { stage, outcome } => {
            let line = match outcome {
                StageOutcome::Reused => format!("{stage}: reused (made from the same inputs)"),
                StageOutcome::Computed(why) => format!("{stage}: done ({why})"),
            };
            tracing::info!(stage, reused = outcome.reused(), "stage");
            // On stderr with the warnings (stdout is the result: `benchmark` prints its report
            // there), and also when the bar is hidden, whose `println` prints nothing.
            events.suspend(|| eprintln!("{line}"));
        }
        JobEvent::Batch { category, batch, batches, skipped } => {
            events.set_length(*batches as u64);
            events.inc(1);
            events.set_message(format!("{category} batch {}{}", batch + 1, if *skipped { " (reused)" } else { "" }));
            tracing::info!(category, batch, skipped, "batch");
        }
    })
}
