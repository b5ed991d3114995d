use std::collections::HashMap;

use anyhow::Context;
use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord};

#[derive(Debug, clap::Args)]
pub struct VoteArgs {
    /// Two or more results over the same shapes: job outputs (every `final/<category>`), e.g.
    /// the runs of `coseg benchmark --seeds`, or `final/<category>` datasets.
    #[arg(required = true, num_args = 2..)]
    results: Vec<String>,
    /// Where the vote goes: `OUT/final/<category>`, one dataset per category, which `coseg
    /// eval --pred` and `coseg export` read as they read a job's.
    #[arg(long)]
    out: String,
}

/// One result's labels of one category, in the order of the first result's shapes.
struct RunLabels {
    url: String,
    labels: Vec<Vec<i32>>,
    records: Vec<SegmentationRecord>,
    shapes: Vec<ShapeRecord>,
}

fn read_run(at: &Location, category: &str, order: Option<&[String]>) -> anyhow::Result<RunLabels> {
    let url = at.url().to_string();
    let data = Dataset::open(at)?;
    let name =
        data.category(category).with_context(|| format!("{url}: no category '{category}' to vote on"))?.name.clone();
    let mut shapes = data.read_shapes(&name)?;
    let mut predicted: HashMap<String, SegmentationRecord> = HashMap::new();
    for record in data.read_segmentations(&name)?.into_iter().filter(|r| r.kind == SegmentationKind::Predicted) {
        if let Some(first) = predicted.get(&record.shape_id) {
            anyhow::bail!(
                "{url}: shape '{}' has two predicted segmentations ('{}', '{}'); vote on results with one each",
                record.shape_id,
                first.segmentation_id,
                record.segmentation_id
            );
        }
        predicted.insert(record.shape_id.clone(), record);
    }
    if let Some(order) = order {
        let mut by_id: HashMap<String, ShapeRecord> = shapes.into_iter().map(|s| (s.shape_id.clone(), s)).collect();
        shapes = order
            .iter()
            .map(|id| by_id.remove(id).with_context(|| format!("{url}: no shape '{id}', which the first result has")))
            .collect::<anyhow::Result<_>>()?;
        if let Some(extra) = by_id.keys().min() {
            anyhow::bail!("{url}: shape '{extra}' is not in the first result: vote on results over the same shapes");
        }
    }
    let mut labels = Vec::with_capacity(shapes.len());
    let mut records = Vec::with_capacity(shapes.len());
    for shape in &shapes {
        let record = predicted
            .remove(&shape.shape_id)
            .with_context(|| format!("{url}: shape '{}' has no predicted segmentation", shape.shape_id))?;
        if record.point_labels.len() != shape.points.len() {
            anyhow::bail!(
                "{url}: shape '{}' has {} labels for {} points",
                shape.shape_id,
                record.point_labels.len(),
                shape.points.len()
            );
        }
        labels.push(record.point_labels.clone());
        records.push(record);
    }
    Ok(RunLabels { url, labels, records, shapes })
}

pub fn run(args: VoteArgs) -> anyhow::Result<()> {
    let results: Vec<Vec<Location>> =
        args.results.iter().map(|r| super::export::datasets(r)).collect::<anyhow::Result<_>>()?;
    let out = Location::parse(&args.out)?;
    println!("| category | shapes | results | medoid | agreement with the vote, per result |\n|---|---|---|---|---|");
    for first in &results[0] {
        let folder = first.url().trim_end_matches('/').rsplit('/').next().unwrap_or_default().to_string();
        let category = Dataset::open(first)?.categories().into_iter().next().unwrap_or_else(|| folder.clone());
        let reference = read_run(first, &category, None)?;
        let order: Vec<String> = reference.shapes.iter().map(|s| s.shape_id.clone()).collect();
        let mut runs = vec![reference];
        for (r, result) in results.iter().enumerate().skip(1) {
            let at = result
                .iter()
                .find(|l| l.url().trim_end_matches('/').ends_with(&format!("/{folder}")))
                .or_else(|| (result.len() == 1).then(|| &result[0]))
                .with_context(|| format!("{}: no final/{folder}, which the first result has", args.results[r]))?;
            let run = read_run(at, &category, Some(&order))?;
            for (a, b) in runs[0].shapes.iter().zip(&run.shapes) {
                if a.points != b.points {
                    anyhow::bail!(
                        "{}: shape '{}' has other points than in {}: the results were not made from one dataset",
                        run.url,
                        a.shape_id,
                        runs[0].url
                    );
                }
            }
            runs.push(run);
        }
        let k = runs.iter().flat_map(|r| r.labels.iter().flatten()).copied().max().unwrap_or(0).max(0) as usize + 1;
        let labellings: Vec<&[Vec<i32>]> = runs.iter().map(|r| r.labels.as_slice()).collect();
        let medoid = coseg_stitch::ensemble::medoid(&labellings, k)?;
        let mut ordered = vec![labellings[medoid]];
        ordered.extend(labellings.iter().enumerate().filter(|&(i, _)| i != medoid).map(|(_, l)| *l));
        let voted = coseg_stitch::ensemble::vote(&ordered, k)?;
        let points: usize = voted.iter().map(Vec::len).sum();
        let agreement: Vec<String> = labellings
            .iter()
            .enumerate()
            .map(|(i, l)| {
                let agreeing = coseg_stitch::ensemble::matching(&voted, l, k, i).map(|m| m.1)?;
                Ok(format!("{:.3}", agreeing as f64 / points.max(1) as f64))
            })
            .collect::<Result<_, coseg_stitch::StitchError>>()?;
        let medoid_run = runs.swap_remove(medoid);
        let target = out.child(&format!("final/{folder}"));
        let mut writer = DatasetWriter::create(&target)?;
        for ((shape, mut record), labels) in medoid_run.shapes.into_iter().zip(medoid_run.records).zip(voted) {
            record.point_labels = labels;
            // Face labels are carried from the points again by whoever reads them.
            record.element_labels = None;
            record.provenance = Some(serde_json::json!({"vote": args.results, "medoid": medoid}).to_string());
            writer.add_segmentation(record)?;
            writer.add_shape(shape)?;
        }
        let provenance = serde_json::json!({"stage": "vote", "results": args.results, "medoid": args.results[medoid]});
        writer.commit(Manifest { produced_by: provenance, ..Manifest::default() })?;
        println!(
            "| {category} | {} | {} | {} | {} |",
            order.len(),
            runs.len() + 1,
            args.results[medoid],
            agreement.join(" / ")
        );
    }
    println!("written under {}", out.url());
    Ok(())
}
