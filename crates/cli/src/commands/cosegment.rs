use std::path::PathBuf;

use anyhow::Context;
use coseg_cosegment::{Baseline, CosegConfig, CosegEvent, CosegOptions};
use coseg_nn::Runtime;
use coseg_prior::TrainedPrior;
use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct CosegmentArgs {
    /// The category's trained prior (`coseg prior train --out`).
    #[arg(long)]
    prior: String,
    /// The dataset holding the shapes.
    #[arg(long)]
    data: String,
    #[arg(long)]
    category: String,
    /// Accept a prior trained on another category (as a job's `[prior] category` does): for
    /// a category with no inconsistent segmentations of its own.
    #[arg(long)]
    cross_category: bool,
    /// Only these shapes (comma-separated ids); default: every shape of the category.
    #[arg(long, value_delimiter = ',')]
    shapes: Vec<String>,
    /// Upper bound on the parts per shape (default: the preset's).
    #[arg(long)]
    k: Option<usize>,
    /// The preset, e.g. configs/coseg-fast.toml.
    #[arg(long)]
    config: PathBuf,
    /// Where the labels go (a dataset with `predicted` segmentations, cosegment.json, ply/).
    #[arg(long)]
    out: String,
    /// Train this many epochs instead of the preset's.
    #[arg(long)]
    epochs: Option<usize>,
    /// Train with this learning rate instead of the preset's (lower it with `--init`, or
    /// the first steps undo what the classifier had learnt).
    #[arg(long)]
    learning_rate: Option<f64>,
    /// Start from the classifier of a finished co-segmentation (its `--out`) instead of a
    /// random one, so that these shapes start in its label space (same K and prior preset).
    #[arg(long)]
    init: Option<String>,
    /// Start from these labels (`DATASET[#SEGMENTATION]`: a dataset holding a segmentation of
    /// every shape, e.g. a category model's or another run's; the id may be left out when there
    /// is one per shape): a fresh classifier is fitted to them before the co-segmentation loss
    /// takes over.
    #[arg(long, conflicts_with = "init")]
    start_labels: Option<String>,
    /// Run a baseline instead of co-segmentation.
    #[arg(long, value_enum)]
    baseline: Option<Baseline>,
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(args: CosegmentArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let runtime = Runtime::cpu_or_all_cores(args.threads);
    let config_text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("{}: cannot read the preset", args.config.display()))?;
    let config = CosegConfig::from_toml_str(&config_text, &args.config.display().to_string())?;
    let mut prior = TrainedPrior::load(&Location::existing(&args.prior)?, runtime.device)?;
    if args.cross_category {
        tracing::info!("a prior of '{}' co-segments '{}'", prior.metadata.category, args.category);
        prior.metadata.category.clone_from(&args.category);
    }
    let dataset = Dataset::open(&Location::existing(&args.data)?)?;
    let out = Location::parse(&args.out)?;
    let options = CosegOptions {
        category: args.category.clone(),
        shapes: args.shapes.clone(),
        k: args.k,
        epochs: args.epochs,
        learning_rate: args.learning_rate,
        init: args.init.as_deref().map(Location::existing).transpose()?,
        start_labels: match &args.start_labels {
            Some(spec) => Dataset::read_labelling_at(spec, &args.category)?,
            None => Vec::new(),
        },
    };
    let result = match args.baseline {
        Some(kind) => {
            let k = args.k.unwrap_or(config.k);
            coseg_cosegment::baseline(&prior, &dataset, &args.category, &args.shapes, k, kind, config.schedule.seed)?
        }
        None => {
            let mut bar = progress.bar(0, "cosegment");
            coseg_cosegment::cosegment(&prior, &dataset, &config, &options, &mut |event| match event {
                CosegEvent::Start { steps, .. } => bar = progress.bar(*steps as u64, "cosegment"),
                CosegEvent::Step { epoch, terms, .. } => {
                    bar.set_message(format!(
                        "epoch {} loss {:.3} (rank max {:.3} pair min {:.3} conf {:.3} gaps {:.3})",
                        epoch + 1,
                        terms.total,
                        terms.max_rank,
                        terms.min_pair_rank,
                        terms.confidence,
                        terms.completeness
                    ));
                    bar.inc(1);
                }
            })
            .inspect(|_| bar.finish_and_clear())?
        }
    };
    let provenance = serde_json::json!({
        "stage": "cosegment",
        "method": result.method,
        "config": args.config.display().to_string(),
        "config_text": config_text,
        "k": result.k,
        "seed": result.seed,
        "prior": args.prior,
        "data": args.data,
        "category": result.category,
        "init": result.init,
    });
    coseg_cosegment::write_result(&result, &out, &provenance)?;
    let labels: Vec<String> =
        result.label_stats.iter().map(|l| format!("{}: {} points in {} shapes", l.label, l.points, l.shapes)).collect();
    let mut counts = result.parts_per_shape.clone();
    counts.sort_unstable();
    println!(
        "cosegment: {} shapes of '{}' with {} in {:.0} s; {} labels used (K = {}): {}; parts per shape {}..{}; wrote {}",
        result.shape_ids.len(),
        result.category,
        result.method,
        result.seconds,
        result.label_stats.len(),
        result.k,
        labels.join(", "),
        counts.first().unwrap_or(&0),
        counts.last().unwrap_or(&0),
        out.url()
    );
    if !result.restarts.is_empty() {
        let losses: Vec<String> = result.restarts.iter().map(|r| format!("{:.4}", r.loss.total)).collect();
        let kept = if result.restarts_voted { "voted in the label space of seed" } else { "kept seed" };
        println!(
            "cosegment: {} restarts, final losses {}; {kept} {} (the lowest)",
            result.restarts.len(),
            losses.join(", "),
            result.seed
        );
    }
    if let Some(why) = &result.stopped {
        anyhow::bail!("co-segmentation stopped early: {why}; the last good labels were written to {}", out.url());
    }
    Ok(())
}
