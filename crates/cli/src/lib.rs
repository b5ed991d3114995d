//! The `coseg` command line: a thin layer of argument parsing, progress bars and summaries
//! over the library crates.

mod commands;
mod progress;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "coseg", version, about = "Co-segment whole 3D shape repositories (AdaCoSeg at scale)")]
struct Cli {
    /// Log filter, e.g. `info`, `debug`, `coseg_ingest=trace` (also COSEG_LOG).
    #[arg(long, global = true, env = "COSEG_LOG", default_value = "warn")]
    log: String,
    /// No progress bars (they are also off when stderr is not a terminal).
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Read a shape collection in its own layout into Parquet tables.
    Ingest(commands::ingest::IngestArgs),
    /// Co-segment a set of shapes of one category with its trained prior.
    Cosegment(commands::cosegment::CosegmentArgs),
    /// Score predicted segmentations against ground truth (1 − Rand Index).
    Eval(commands::eval::EvalArgs),
    /// Write a result's labels back onto the source meshes and clouds (.seg, coloured PLY).
    Export(commands::export::ExportArgs),
    /// Write a static HTML report of a job's output: renders, metrics, losses, stitching.
    Report(commands::report::ReportArgs),
    /// Run a benchmark job and write benchmark.md and benchmark.json beside published figures.
    Benchmark(commands::benchmark::BenchmarkArgs),
    /// Vote several results over the same shapes (e.g. a benchmark's seeds) into one labelling.
    Vote(commands::vote::VoteArgs),
    /// Label shapes of a category with its category model (a job's `final/<category>/model`).
    Label(commands::label::LabelArgs),
    /// Run a whole job: ingest, priors, overlapping batches, stitching, evaluation.
    Run(commands::run::RunArgs),
    /// Train or evaluate a category's part prior.
    Prior(commands::prior::PriorArgs),
    /// Generate part-labelled synthetic collections (built-in demo data).
    Synth(commands::synth::SynthArgs),
    /// Check that libtorch loads and computes, and show its settings.
    Env(commands::env::EnvArgs),
}

/// Parses the command line, runs the command, and turns errors into a message and exit code 1.
pub fn run() -> ExitCode {
    let cli = Cli::parse();
    let filter =
        tracing_subscriber::EnvFilter::try_new(&cli.log).unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn"));
    // Colours only on a terminal: a cluster job's log file or a pipe gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi).init();
    let progress = progress::Progress::new(cli.quiet);
    let result = match cli.command {
        Command::Ingest(args) => commands::ingest::run(args, &progress),
        Command::Cosegment(args) => commands::cosegment::run(args, &progress),
        Command::Eval(args) => commands::eval::run(args),
        Command::Export(args) => commands::export::run(args),
        Command::Report(args) => commands::report::run(args, &progress),
        Command::Benchmark(args) => commands::benchmark::run(args, &progress),
        Command::Label(args) => commands::label::run(args, &progress),
        Command::Vote(args) => commands::vote::run(args),
        Command::Run(args) => commands::run::run(args, &progress),
        Command::Prior(args) => commands::prior::run(args, &progress),
        Command::Synth(args) => commands::synth::run(args, &progress),
        Command::Env(args) => commands::env::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error}");
            for cause in error.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::FAILURE
        }
    }
}
