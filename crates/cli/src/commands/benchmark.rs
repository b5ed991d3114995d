use std::path::{Path, PathBuf};

use anyhow::Context;
use coseg_dataflow::{Job, RunOptions, SeededBenchmark};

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
    /// Run the job once per seed (comma-separated, e.g. `0,1,2`), each seed its
    /// co-segmentation's and, where the job trains its prior, the prior's; each run's report
    /// goes to `seed-<s>/`, each figure's range over the seeds to `benchmark.md`; with three
    /// seeds or more, their runs voted (`coseg vote`) to `vote/` and scored beside them.
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
    #[command(flatten)]
    cluster: ClusterArgs,
}

pub fn run(args: BenchmarkArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let job = Job::from_file(&args.job)?;
    if let (Some(vote), false) = (&job.vote, args.seeds.is_empty()) {
        anyhow::bail!(
            "{}: the job votes its own seeds ([vote] seeds = {:?}); run it without --seeds, or drop its [vote] to compare seeds",
            args.job.display(),
            vote.seeds
        );
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("{}: cannot create", args.out.display()))?;
    let options = |dir: PathBuf| RunOptions {
        out: Some(dir.join("run").display().to_string()),
        add: None,
        cluster: args.cluster.cluster(&job),
    };
    // Only process 0 of a cluster job writes reports (every process holds the same ones).
    let write = |dir: &Path, markdown: &str, json: &str| -> anyhow::Result<()> {
        if args.cluster.process_index() == 0 {
            std::fs::create_dir_all(dir).with_context(|| format!("{}: cannot create", dir.display()))?;
            for (name, text) in [("benchmark.md", markdown), ("benchmark.json", json)] {
                coseg_ingest::formats::write_atomically(&dir.join(name), text.as_bytes())?;
            }
        }
        Ok(())
    };
    let bar = progress.bar(0, "benchmark");
    let markdown = if args.seeds.is_empty() {
        let report = coseg_dataflow::run_benchmark(&job, &options(args.out.clone()), job_events(&bar))?;
        let markdown = report.markdown();
        write(&args.out, &markdown, &serde_json::to_string_pretty(&report)?)?;
        markdown
    } else {
        // Each seed's report is written as its run ends: a failed later seed loses nothing
        // (and a rerun reuses every finished run's stages).
        let mut runs = Vec::with_capacity(args.seeds.len());
        for &seed in &args.seeds {
            let dir = args.out.join(format!("seed-{seed}"));
            let report = coseg_dataflow::run_benchmark(&job.with_seed(seed), &options(dir.clone()), job_events(&bar))?;
            write(&dir, &report.markdown(), &serde_json::to_string_pretty(&report)?)?;
            runs.push(report);
        }
        let mut seeded = SeededBenchmark::of(job.name.clone(), args.seeds.clone(), runs);
        if args.cluster.process_index() == 0 {
            let run_dirs: Vec<String> =
                args.seeds.iter().map(|s| args.out.join(format!("seed-{s}/run")).display().to_string()).collect();
            seeded.vote_seeds(&job, &run_dirs, &args.out.join("vote").display().to_string())?;
        }
        let markdown = seeded.markdown();
        write(&args.out, &markdown, &serde_json::to_string_pretty(&seeded)?)?;
        markdown
    };
    bar.finish_and_clear();
    print!("{markdown}");
    Ok(())
}
