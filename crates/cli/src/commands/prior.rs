use std::path::PathBuf;

use anyhow::Context;
use coseg_nn::Runtime;
use coseg_prior::{EvalOptions, PriorConfig, TrainEvent, TrainOptions, TrainedPrior};
use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct PriorArgs {
    #[command(subcommand)]
    command: PriorCommand,
}

#[derive(Debug, clap::Subcommand)]
enum PriorCommand {
    /// Train a category's part prior on its inconsistent (human / component) segmentations.
    Train(TrainArgs),
    /// Measure how much a trained prior denoises parts of shapes it did not train on.
    Eval(EvalArgs),
}

#[derive(Debug, clap::Args)]
struct TrainArgs {
    /// The dataset written by `coseg ingest`.
    #[arg(long)]
    data: String,
    #[arg(long)]
    category: String,
    /// The preset, e.g. configs/prior-fast.toml.
    #[arg(long)]
    config: PathBuf,
    /// Where the checkpoint goes (`prior.safetensors` under it); a rerun resumes from it.
    #[arg(long)]
    out: String,
    /// Fraction of the category's shapes kept out of training for `coseg prior eval`.
    #[arg(long, default_value_t = 0.25)]
    holdout: f64,
    /// Train this many epochs instead of the preset's.
    #[arg(long)]
    epochs: Option<usize>,
    /// libtorch threads (default: every core).
    #[arg(long)]
    threads: Option<usize>,
    /// Train the whole-shape encoder on a second thread beside the MSG encoder, each with
    /// `--threads` libtorch threads (presets whose MSG encoder does not see the indicator):
    /// the same prior to the bit.
    #[arg(long)]
    side_by_side: bool,
}

#[derive(Debug, clap::Args)]
struct EvalArgs {
    /// The prior's location (as given to `prior train --out`).
    #[arg(long)]
    prior: String,
    #[arg(long)]
    data: String,
    #[arg(long)]
    category: String,
    /// Seed of the evaluation noise.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Evaluate on the shapes the prior trained on (an over-fitting check) instead of the held-out ones.
    #[arg(long)]
    training_shapes: bool,
    /// Print `{"noisy_iou": x, "denoised_iou": y, "parts": n, "shapes": s}`.
    #[arg(long)]
    json: bool,
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(args: PriorArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    match args.command {
        PriorCommand::Train(a) => train(a, progress),
        PriorCommand::Eval(a) => eval(a, progress),
    }
}

fn train(args: TrainArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    if !(0.0..1.0).contains(&args.holdout) {
        anyhow::bail!("--holdout must be in [0, 1), got {}", args.holdout);
    }
    Runtime::cpu_or_all_cores(args.threads);
    let preset_text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("{}: cannot read the preset", args.config.display()))?;
    let config = PriorConfig::from_toml_str(&preset_text, &args.config.display().to_string())?;
    if args.side_by_side && config.msg.indicator {
        anyhow::bail!(
            "{}: --side-by-side trains the whole-shape encoder beside an MSG encoder of the points alone, \
             and this preset's MSG encoder sees the indicator (set `[msg] indicator = false`, or drop the flag)",
            args.config.display()
        );
    }
    let dataset = Dataset::open(&Location::existing(&args.data)?)?;
    let out = Location::parse(&args.out)?;
    let options = TrainOptions {
        category: args.category.clone(),
        holdout: args.holdout,
        epochs: args.epochs,
        second_thread: args.side_by_side,
    };
    let mut bar = progress.bar(0, "prior");
    let mut last_epoch_loss = None;
    let summary = coseg_prior::train(&config, &preset_text, &dataset, &out, &options, &mut |event| match event {
        TrainEvent::Start { epoch, epochs, steps: per_epoch, samples } => {
            bar = progress.bar((epochs - epoch) as u64 * *per_epoch as u64, "prior");
            tracing::info!(samples, epoch, epochs, "training the prior");
        }
        TrainEvent::Step { epoch, loss, .. } => {
            let previous = last_epoch_loss.map(|l: f64| format!(", last epoch {l:.4}")).unwrap_or_default();
            bar.set_message(format!("epoch {} loss {loss:.4}{previous}", epoch + 1));
            bar.inc(1);
        }
        TrainEvent::Epoch { loss, .. } => last_epoch_loss = Some(*loss),
    })?;
    bar.finish_and_clear();
    let m = &summary.metadata;
    if summary.epochs_run == 0 {
        println!("prior train: {} already holds all {} epochs; nothing to do", args.out, m.epochs_completed);
    } else {
        println!(
            "prior train: {} ({}) on {} parts of {} shapes of '{}', epochs {}..{} in {:.0} s; loss {:.4} → {:.4}; {} shapes held out; wrote {}",
            config.name,
            args.config.display(),
            m.samples,
            m.shapes.len(),
            m.category,
            summary.resumed_from + 1,
            m.epochs_completed,
            m.epoch_seconds[summary.resumed_from..].iter().sum::<f64>(),
            m.epoch_losses.first().copied().unwrap_or(f64::NAN),
            m.epoch_losses.last().copied().unwrap_or(f64::NAN),
            m.held_out.len(),
            out.child(coseg_prior::CHECKPOINT_FILE).url(),
        );
    }
    Ok(())
}

fn eval(args: EvalArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let runtime = Runtime::cpu_or_all_cores(args.threads);
    let prior = TrainedPrior::load(&Location::existing(&args.prior)?, runtime.device)?;
    let dataset = Dataset::open(&Location::existing(&args.data)?)?;
    let options =
        EvalOptions { seed: args.seed, training_shapes: args.training_shapes, ..EvalOptions::for_prior(&prior) };
    let bar = progress.bar(0, "eval");
    let report = coseg_prior::evaluate(&prior, &dataset, &args.category, &options, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        println!(
            "prior eval: {} parts of {} {} shapes of '{}': IoU noisy {:.3} → denoised {:.3}",
            report.parts,
            report.shapes,
            if args.training_shapes { "training" } else { "held-out" },
            args.category,
            report.noisy_iou,
            report.denoised_iou
        );
    }
    Ok(())
}
