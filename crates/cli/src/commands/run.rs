use std::path::PathBuf;

use coseg_dataflow::{Job, JobEvent};

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The job file, e.g. pipelines/demo.toml.
    job: PathBuf,
    /// Write here instead of the job file's `out`.
    #[arg(long)]
    out: Option<String>,
}

pub fn run(args: RunArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let job = Job::from_file(&args.job)?;
    let bar = progress.bar(0, "run");
    let summary = coseg_dataflow::run(&job, args.out.as_deref(), &mut |event| match event {
        JobEvent::Stage { stage, skipped } => {
            let verb = if *skipped { "reused" } else { "done" };
            bar.println(format!("{stage}: {verb}"));
            tracing::info!(stage, skipped, "stage");
        }
        JobEvent::Batch { category, batch, batches, skipped } => {
            bar.set_length(*batches as u64);
            bar.set_position(*batch as u64 + 1);
            bar.set_message(format!(
                "{category} batch {}/{batches}{}",
                batch + 1,
                if *skipped { " (reused)" } else { "" }
            ));
            tracing::info!(category, batch, skipped, "batch");
        }
    })?;
    bar.finish_and_clear();
    println!("run {}: {}", job.name, summary.out);
    println!(
        "| category | shapes | batches (reused) | labels used | consistency | low overlaps | 1 − RI |\n|---|---|---|---|---|---|---|"
    );
    for c in &summary.categories {
        let ri = c.ri_error.map_or("–".to_string(), |r| format!("{r:.4}"));
        println!(
            "| {} | {} | {} ({}) | {} | {:.3} | {} | {ri} |",
            c.category, c.shapes, c.batches, c.batches_reused, c.labels_used, c.consistency, c.low_overlaps
        );
    }
    Ok(())
}
