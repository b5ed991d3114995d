use std::path::PathBuf;

use anyhow::Context;
use coseg_dataflow::{Job, RunOptions};

use super::run::{ClusterArgs, job_events};

/// `-h` is timely's hostfile flag, as in `coseg run`, so help is `--help` only.
#[derive(Debug, clap::Args)]
#[command(disable_help_flag = true)]
pub struct BenchmarkArgs {
    /// Print help.
    #[arg(long, action = clap::ArgAction::Help)]
    help: Option<bool>,
    /// A benchmark job file, e.g. pipelines/benchmarks/coseg-chairs.toml.
    job: PathBuf,
    /// Folder for `benchmark.md`, `benchmark.json` and the run itself (`run/`).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    cluster: ClusterArgs,
}

pub fn run(args: BenchmarkArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let job = Job::from_file(&args.job)?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let run_dir = args.out.join("run");
    let options =
        RunOptions { out: Some(run_dir.display().to_string()), add: None, cluster: args.cluster.cluster(&job) };
    let bar = progress.bar(0, "benchmark");
    let report = coseg_dataflow::run_benchmark(&job, &options, job_events(&bar))?;
    bar.finish_and_clear();
    let markdown = report.markdown();
    let json = serde_json::to_string_pretty(&report)?;
    // Only process 0 of a cluster job writes the report (every process holds the same one).
    if args.cluster.process_index() == 0 {
        for (name, text) in [("benchmark.md", &markdown), ("benchmark.json", &json)] {
            let file = args.out.join(name);
            coseg_ingest::formats::write_atomically(&file, text.as_bytes())?;
        }
    }
    print!("{markdown}");
    Ok(())
}
