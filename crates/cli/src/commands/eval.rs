use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A dataset with `predicted` segmentations (`coseg cosegment --out`).
    #[arg(long, required_unless_present = "humans")]
    pred: Option<String>,
    /// A dataset with ground-truth segmentations of the same shapes.
    #[arg(long, required_unless_present = "humans")]
    truth: Option<String>,
    /// Instead: how far apart the people of a benchmark are (PSB): `1 − RI` between every pair
    /// of a mesh's human segmentations on its faces, averaged per mesh, then per category.
    #[arg(long, conflicts_with_all = ["pred", "truth"])]
    humans: Option<String>,
    /// The predicted segmentation to score, when shapes have several.
    #[arg(long)]
    segmentation: Option<String>,
    /// Print `{"categories": {NAME: {"ri_error": x, "shapes": n, ...}}}`.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if let Some(humans) = &args.humans {
        let report = coseg_eval::human_agreement(&Dataset::open(&Location::parse(humans)?)?)?;
        if args.json {
            println!("{}", serde_json::to_string(&report)?);
            return Ok(());
        }
        println!("| category | 1 − RI between humans | meshes | pairs |\n|---|---|---|---|");
        for (name, c) in &report.categories {
            println!("| {name} | {:.4} | {} | {} |", c.ri_error, c.meshes, c.pairs);
        }
        return Ok(());
    }
    let (Some(pred), Some(truth)) = (&args.pred, &args.truth) else {
        anyhow::bail!("--pred and --truth are needed (or --humans)");
    };
    let pred = Dataset::open(&Location::parse(pred)?)?;
    let truth = Dataset::open(&Location::parse(truth)?)?;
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
