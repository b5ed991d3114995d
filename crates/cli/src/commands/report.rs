use std::path::PathBuf;

use coseg_report::ReportOptions;

#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// A finished job's output folder (`coseg run`'s `out`).
    run: String,
    /// Folder for `index.html` and `images/`.
    #[arg(long)]
    out: PathBuf,
    /// Pixels per image side.
    #[arg(long, default_value_t = 220)]
    size: usize,
    /// Shapes drawn per category.
    #[arg(long, default_value_t = 24)]
    max_shapes: usize,
}

pub fn run(args: ReportArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let spinner = progress.bar(0, "rendering report");
    let options = ReportOptions { size: args.size, max_shapes: args.max_shapes };
    let summary = coseg_report::write_report(&args.run, &args.out, &options)?;
    spinner.finish_and_clear();
    println!(
        "report: {} ({} categories, {} images{})",
        args.out.join("index.html").display(),
        summary.categories,
        summary.images,
        if summary.drawn_as_points > 0 {
            format!("; {} shapes drawn from sampled points, their sources unreadable", summary.drawn_as_points)
        } else {
            String::new()
        }
    );
    Ok(())
}
