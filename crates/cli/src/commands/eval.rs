use coseg_eval::{Elements, EvalOptions, FaceTransfer};
use coseg_store::{Dataset, Location};

#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// A dataset with `predicted` segmentations (`coseg cosegment --out`, a job's `final/<category>`).
    #[arg(long, required_unless_present = "humans")]
    pred: Option<String>,
    /// A dataset with ground-truth segmentations of the same shapes, or only human ones
    /// (PSB: each mesh is scored against all of them, averaged per mesh, then per category).
    #[arg(long, required_unless_present = "humans")]
    truth: Option<String>,
    /// Instead: how far apart the people of a benchmark are (PSB): `1 − RI` between every pair
    /// of a mesh's human segmentations on its faces, averaged per mesh, then per category.
    #[arg(long, conflicts_with_all = ["pred", "truth"])]
    humans: Option<String>,
    /// The predicted segmentation to score, when shapes have several.
    #[arg(long)]
    segmentation: Option<String>,
    /// Only this category of the predictions (default: every one the truth has too).
    #[arg(long, conflicts_with = "humans")]
    category: Option<String>,
    /// What to compare the labels on.
    #[arg(long, value_enum, default_value = "points")]
    on: Elements,
    /// How faces without a sampled point get their label (with `--on faces` or `edges`).
    #[arg(long, value_enum, default_value_t)]
    transfer: FaceTransfer,
    /// Weight faces by their area (with `--on faces`).
    #[arg(long, requires = "on")]
    area_weighted: bool,
    /// Print `{"categories": {NAME: {"ri_error": x, "accuracy": y, "miou": z, "shapes": n, ...}}}`.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    if let Some(humans) = &args.humans {
        let report = coseg_eval::human_agreement(&Dataset::open(&Location::existing(humans)?)?)?;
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
    if args.area_weighted && args.on != Elements::Faces {
        anyhow::bail!("--area-weighted weighs faces: use it with --on faces");
    }
    let pred = Dataset::open(&Location::existing(pred)?)?;
    let truth = Dataset::open(&Location::existing(truth)?)?;
    let options = EvalOptions {
        segmentation: args.segmentation.clone(),
        elements: args.on,
        area_weighted: args.area_weighted,
        transfer: args.transfer,
        category: args.category.clone(),
    };
    let report = coseg_eval::evaluate(&pred, &truth, &options)?;
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    println!(
        "| category | 1 − RI | accuracy | mIoU | accuracy (vote) | mIoU (vote) | parts per shape | shapes | missing |\n|---|---|---|---|---|---|---|---|---|"
    );
    let score = |x: Option<f64>| x.map_or("–".to_string(), |r| format!("{r:.4}"));
    for (name, c) in &report.categories {
        println!(
            "| {name} | {:.4} | {} | {} | {} | {} | {:.2} | {} of {} | {} |",
            c.ri_error,
            score(c.accuracy),
            score(c.miou),
            score(c.majority.as_ref().map(|m| m.accuracy)),
            score(c.majority.as_ref().map(|m| m.miou)),
            c.parts_per_shape,
            c.shapes,
            c.truth_shapes,
            c.missing.join(", ")
        );
        for part in &c.per_part {
            let matched: Vec<String> = part.matched.iter().map(|l| format!("label {l}")).collect();
            println!(
                "|   {} ({}) | | | IoU {:.4} | | | | | |",
                part.name.clone().unwrap_or_else(|| part.label.to_string()),
                if matched.is_empty() { "no label matched".to_string() } else { matched.join(", ") },
                part.iou
            );
        }
    }
    Ok(())
}
