use std::path::PathBuf;

use anyhow::Context;
use coseg_synth::{Category, SynthOptions};

#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Folder to write the collections into (COSEG layout under coseg/, components under components/).
    #[arg(long)]
    out: PathBuf,
    /// Categories (case-insensitive): chair, table, airplane, lamp.
    #[arg(long, value_delimiter = ',', default_value = "chair,table,airplane,lamp")]
    categories: Vec<String>,
    /// Shapes per category.
    #[arg(long, default_value_t = 20)]
    shapes: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn run(args: SynthArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let categories = args.categories.iter().map(|c| Category::parse(c)).collect::<Result<Vec<_>, _>>()?;
    let bar = progress.bar(categories.len() as u64, "synth");
    let mut total = 0;
    for category in categories {
        bar.set_message(category.name());
        let options = SynthOptions { categories: vec![category], shapes: args.shapes, seed: args.seed };
        total += coseg_synth::generate(&args.out, &options)
            .with_context(|| format!("generating {} into {}", category.name(), args.out.display()))?
            .shapes;
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!(
        "synth: {total} shapes in {} (ground truth: coseg/, inconsistent components: components/)",
        args.out.display()
    );
    Ok(())
}
