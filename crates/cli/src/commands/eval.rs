use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A dataset with `predicted` segmentations (`coseg cosegment --out`).
    #[arg(long)]
    pred: String,
    /// A dataset with ground-truth segmentations of the same shapes.
    #[arg(long)]
    truth: String,
    /// The predicted segmentation to score, when shapes have several.
    #[arg(long)]
    segmentation: Option<String>,
    /// Print `{"categories": {NAME: {"ri_error": x, "shapes": n, ...}}}`.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let pred = Dataset::open(&Location::parse(&args.pred)?)?;
    let truth = Dataset::open(&Location::parse(&args.truth)?)?;
    let report = coseg_eval::evaluate(&pred, &truth, args.segmentation.as_deref())?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!("| category | 1 − RI | category-wide accuracy | shapes | missing |\n|---|---|---|---|---|");
    for (name, c) in &report.categories {
        println!(
            "| {name} | {:.4} | {:.4} | {} of {} | {} |",
            c.ri_error,
            c.accuracy,
            c.shapes,
            c.truth_shapes,
            c.missing.join(", ")
        );
    }
    Ok(())
}
