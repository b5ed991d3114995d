use std::time::Instant;

use anyhow::Context;
use coseg_model::CategoryModel;
use coseg_nn::Runtime;
use coseg_store::{Dataset, DatasetWriter, Location, Manifest};

#[derive(Debug, clap::Args)]
pub struct LabelArgs {
    /// A category model (a job's `final/<category>/model` folder).
    #[arg(long)]
    model: String,
    /// The dataset holding the shapes to label (at the model's point count).
    #[arg(long)]
    data: String,
    /// The category to label (the model's own).
    #[arg(long)]
    category: String,
    /// Where the labels go: a dataset of the shapes and their `predicted` segmentations
    /// (segmentation `model`, its confidence in the provenance).
    #[arg(long)]
    out: String,
    #[arg(long)]
    threads: Option<usize>,
}

pub fn run(args: LabelArgs, progress: &crate::progress::Progress) -> anyhow::Result<()> {
    let started = Instant::now();
    Runtime::cpu_or_all_cores(args.threads);
    let model = CategoryModel::load(&Location::existing(&args.model)?)?;
    let dataset = Dataset::open(&Location::existing(&args.data)?)?;
    let category = dataset.category(&args.category)?.clone();
    model.check_category(&args.model, &category.name)?;
    if category.points != model.points() {
        anyhow::bail!(
            "{}: {} has shapes of {} points, and the model at {} labels shapes of {} (its prior preset '{}'): ingest them with --points {}",
            args.data,
            category.name,
            category.points,
            args.model,
            model.points(),
            model.file.prior_preset,
            model.points()
        );
    }
    let out = Location::parse(&args.out)?;
    let mut writer = DatasetWriter::create(&out)?;
    let bar = progress.bar(category.shape_parts.len() as u64, "label");
    let mut confidences: Vec<(String, f64)> = Vec::with_capacity(category.shapes);
    // One shape part at a time: memory stays flat in the category's size.
    for part in 0..category.shape_parts.len() {
        let shapes = dataset.read_shape_part(&category.name, part)?;
        let labelled = model.label(&shapes).with_context(|| format!("labelling {} of {}", category.name, args.data))?;
        for (shape, labels) in shapes.into_iter().zip(labelled) {
            confidences.push((labels.shape_id.clone(), labels.confidence));
            writer.add_segmentation(labels.segmentation(&shape.category))?;
            writer.add_shape(shape)?;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let provenance = serde_json::json!({"stage": "label", "model": args.model, "data": args.data});
    writer.commit(Manifest { produced_by: provenance, ..Manifest::default() })?;
    let seconds = started.elapsed().as_secs_f64();
    let mean = confidences.iter().map(|c| c.1).sum::<f64>() / confidences.len().max(1) as f64;
    println!(
        "labelled {} shapes of {} in {seconds:.1} s ({:.1} shapes/s), mean confidence {mean:.3}: {}",
        confidences.len(),
        category.name,
        confidences.len() as f64 / seconds.max(1e-9),
        out.url()
    );
    println!("least confident: {}", coseg_model::describe_confidences(&coseg_model::least_confident(confidences)));
    Ok(())
}
