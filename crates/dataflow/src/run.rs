//! The stages of a job, each skipped when its output exists.
use std::collections::HashMap;
use std::path::Path;

use coseg_cosegment::{CosegConfig, CosegOptions, cosegment, write_result};
use coseg_geometry::derive_seed;
use coseg_ingest::{Format, IngestOptions, ingest};
use coseg_nn::Runtime;
use coseg_prior::{PriorConfig, TrainOptions, TrainedPrior, train};
use coseg_stitch::{BatchLabels, OverlapPlan, Stitched, stitch};
use coseg_store::{Dataset, DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord};
use serde::Serialize;

use crate::{Job, JobError};

/// What the job reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum JobEvent {
    Stage { stage: String, skipped: bool },
    Batch { category: String, batch: usize, batches: usize, skipped: bool },
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CategorySummary {
    pub category: String,
    pub shapes: usize,
    pub batches: usize,
    /// Batches found finished and not recomputed.
    pub batches_reused: usize,
    pub consistency: f64,
    /// Overlaps whose agreement is low (flagged, never hidden).
    pub low_overlaps: usize,
    /// Category labels the stitched result uses (1 means the batches collapsed to one part,
    /// whatever the consistency says).
    pub labels_used: usize,
    /// `1 − RI` of the stitched labels against the ground truth, where there is one.
    pub ri_error: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JobSummary {
    pub out: String,
    pub categories: Vec<CategorySummary>,
}

fn stage_error(stage: &str, message: impl Into<String>) -> JobError {
    JobError::Stage { stage: stage.into(), message: message.into() }
}

fn format(stage: &str, name: &str) -> Result<Format, JobError> {
    Format::parse(name).ok_or_else(|| stage_error(stage, format!("unknown format '{name}'")))
}

fn read_text(path: &Path) -> Result<String, JobError> {
    std::fs::read_to_string(path).map_err(|source| JobError::Io { file: path.display().to_string(), source })
}

/// A short stable key of a stage's inputs.
fn key(parts: &[&str]) -> String {
    format!("{:016x}", derive_seed(0, &parts.join("\u{1f}")))
}

/// Runs `job`, writing under `out` (or the job's own `out`).
pub fn run(job: &Job, out: Option<&str>, on_event: &mut dyn FnMut(&JobEvent)) -> Result<JobSummary, JobError> {
    let out_dir = out.unwrap_or(&job.out).to_string();
    let root = Location::parse(&out_dir)?;
    Runtime::cpu_or_all_cores(None);

    if let Some(synth) = &job.synth {
        let raw = Path::new(&out_dir).join("raw");
        let done = raw.join(".synth-done");
        let skipped = done.exists();
        if !skipped {
            let categories =
                synth.categories.iter().map(|c| coseg_synth::Category::parse(c)).collect::<Result<Vec<_>, _>>()?;
            let options = coseg_synth::SynthOptions { categories, shapes: synth.shapes, seed: synth.seed };
            coseg_synth::generate(&raw, &options)?;
            std::fs::write(&done, b"").map_err(|source| JobError::Io { file: done.display().to_string(), source })?;
        }
        on_event(&JobEvent::Stage { stage: "synth".into(), skipped });
    }

    // Ingest of the shapes to co-segment.
    let dataset_at = root.child("dataset");
    let skipped = dataset_at.exists("_manifest.json")?;
    if !skipped {
        let options = IngestOptions {
            points: job.input.points,
            categories: job.input.categories.clone(),
            ..IngestOptions::default()
        };
        let input = job.expand(&job.input.path, &out_dir, "");
        ingest(format("input", &job.input.format)?, Path::new(&input), &dataset_at, &options, &mut |_| {})?;
    }
    on_event(&JobEvent::Stage { stage: "ingest".into(), skipped });
    let dataset = Dataset::open(&dataset_at)?;

    let prior_text = read_text(&job.prior.config)?;
    let prior_config = PriorConfig::from_toml_str(&prior_text, &job.prior.config.display().to_string())?;
    let coseg_text = read_text(&job.cosegment.config)?;
    let coseg_config = CosegConfig::from_toml_str(&coseg_text, &job.cosegment.config.display().to_string())?;
    let k = job.cosegment.k.unwrap_or(coseg_config.k);

    let mut categories = Vec::new();
    for category in dataset.categories() {
        let name = dataset.category(&category)?.name.clone();
        categories.push(run_category(
            job,
            &out_dir,
            &root,
            &dataset,
            &name,
            (&prior_config, &prior_text),
            (&coseg_config, &coseg_text),
            k,
            on_event,
        )?);
    }
    let summary = JobSummary { out: root.url().to_string(), categories };
    let text = serde_json::to_vec_pretty(&summary).map_err(|e| stage_error("summary", e.to_string()))?;
    root.put("summary.json", text.into())?;
    Ok(summary)
}

#[allow(clippy::too_many_arguments)]
fn run_category(
    job: &Job,
    out_dir: &str,
    root: &Location,
    dataset: &Dataset,
    category: &str,
    (prior_config, prior_text): (&PriorConfig, &str),
    (coseg_config, coseg_text): (&CosegConfig, &str),
    k: usize,
    on_event: &mut dyn FnMut(&JobEvent),
) -> Result<CategorySummary, JobError> {
    let key_name = category.to_lowercase();
    // The category's prior: its training data, then training (which resumes or skips itself).
    let prior_data_at = root.child(&format!("prior-data/{key_name}"));
    let skipped = prior_data_at.exists("_manifest.json")?;
    if !skipped {
        let input = job.expand(&job.prior.path, out_dir, &key_name);
        let options = IngestOptions { points: prior_config.points, ..IngestOptions::default() };
        ingest(format("prior", &job.prior.format)?, Path::new(&input), &prior_data_at, &options, &mut |_| {})?;
    }
    on_event(&JobEvent::Stage { stage: format!("prior data {category}"), skipped });
    let prior_data = Dataset::open(&prior_data_at)?;
    let prior_category = prior_data
        .categories()
        .into_iter()
        .find(|c| coseg_prior::same_category(c, category))
        .ok_or_else(|| stage_error("prior", format!("{}: no category '{category}'", prior_data_at.url())))?;
    let prior_at = root.child(&format!("priors/{key_name}"));
    let options = TrainOptions { category: prior_category, holdout: 0.0, epochs: job.prior.epochs };
    let trained = train(prior_config, prior_text, &prior_data, &prior_at, &options, &mut |_| {})?;
    on_event(&JobEvent::Stage { stage: format!("prior {category}"), skipped: trained.epochs_run == 0 });
    let prior = TrainedPrior::load(&prior_at, coseg_nn::tch::Device::Cpu)?;
    // The prior's identity for batch keys: its preset and everything training recorded.
    let prior_key = format!(
        "{}:{}",
        prior.config.name,
        serde_json::to_string(&prior.metadata).map_err(|e| stage_error("prior", e.to_string()))?
    );

    // The batch plan, checked before anything runs.
    let shapes = dataset.read_shapes(category)?;
    let ids: Vec<String> = shapes.iter().map(|s| s.shape_id.clone()).collect();
    let b = &job.batches;
    let plan = OverlapPlan::new(b.strategy, &ids, b.size, b.overlap, b.seed)?;

    // Each batch under a key of everything it depends on; finished ones are reused.
    let epochs = job.cosegment.epochs.map(|e| e.to_string()).unwrap_or_default();
    let mut batch_labels = Vec::with_capacity(plan.batches.len());
    let mut reused = 0;
    for (i, batch) in plan.batches.iter().enumerate() {
        let batch_ids: Vec<String> = batch.iter().map(|&s| ids[s].clone()).collect();
        let batch_key = key(&[coseg_text, &k.to_string(), &epochs, &prior_key, &batch_ids.join(",")]);
        let at = root.child(&format!("batches/{key_name}/{batch_key}"));
        let skipped = at.exists("cosegment.json")?;
        if !skipped {
            let options = CosegOptions {
                category: category.to_string(),
                shapes: batch_ids.clone(),
                k: Some(k),
                epochs: job.cosegment.epochs,
            };
            let result = cosegment(&prior, dataset, coseg_config, &options, &mut |_| {})?;
            if let Some(why) = &result.stopped {
                return Err(stage_error(&format!("cosegment {category} batch {i}"), why.clone()));
            }
            let provenance = serde_json::json!({"stage": "cosegment", "batch": i, "shapes": batch_ids, "k": k});
            write_result(&result, &at, &provenance)?;
        } else {
            reused += 1;
        }
        on_event(&JobEvent::Batch { category: category.to_string(), batch: i, batches: plan.batches.len(), skipped });
        batch_labels.push(read_batch(&at, category, &batch_ids)?);
    }

    let stitched = stitch(&plan, &batch_labels, k)?;
    let final_at = root.child(&format!("final/{key_name}"));
    write_stitched(&final_at, shapes, category, &stitched, &plan)?;
    on_event(&JobEvent::Stage { stage: format!("stitch {category}"), skipped: false });

    let has_truth = dataset.read_segmentations(category)?.iter().any(|s| s.kind == SegmentationKind::GroundTruth);
    let ri_error = if has_truth {
        let report = coseg_eval::evaluate(&Dataset::open(&final_at)?, dataset, None)?;
        report.categories.values().next().map(|c| c.ri_error)
    } else {
        None
    };
    Ok(CategorySummary {
        category: category.to_string(),
        shapes: ids.len(),
        batches: plan.batches.len(),
        batches_reused: reused,
        consistency: stitched.consistency,
        low_overlaps: stitched.overlaps.iter().filter(|o| o.low).count(),
        labels_used: {
            let mut used: Vec<i32> = stitched.labels.iter().flatten().copied().collect();
            used.sort_unstable();
            used.dedup();
            used.len()
        },
        ri_error,
    })
}

/// A finished batch's labels, in the batch's shape order.
fn read_batch(at: &Location, category: &str, ids: &[String]) -> Result<BatchLabels, JobError> {
    let ds = Dataset::open(at)?;
    let mut by_id: HashMap<String, Vec<i32>> = ds
        .read_segmentations(category)?
        .into_iter()
        .filter(|s| s.kind == SegmentationKind::Predicted)
        .map(|s| (s.shape_id, s.point_labels))
        .collect();
    let shapes = ids
        .iter()
        .map(|id| {
            by_id.remove(id).ok_or_else(|| stage_error("stitch", format!("{}: no labels for shape '{id}'", at.url())))
        })
        .collect::<Result<_, _>>()?;
    Ok(BatchLabels { shapes })
}

fn write_stitched(
    at: &Location,
    shapes: Vec<ShapeRecord>,
    category: &str,
    stitched: &Stitched,
    plan: &OverlapPlan,
) -> Result<(), JobError> {
    let mut writer = DatasetWriter::create(at)?;
    let count = shapes.len();
    for (shape, labels) in shapes.into_iter().zip(&stitched.labels) {
        writer.add_segmentation(SegmentationRecord {
            category: shape.category.clone(),
            shape_id: shape.shape_id.clone(),
            segmentation_id: "stitched".into(),
            kind: SegmentationKind::Predicted,
            point_labels: labels.clone(),
            element_labels: None,
            label_names: None,
            provenance: None,
        })?;
        writer.add_shape(shape)?;
    }
    let provenance = serde_json::json!({"stage": "stitch", "category": category, "shapes": count});
    writer.commit(Manifest { produced_by: provenance, ..Manifest::default() })?;
    let report = serde_json::json!({"plan": plan, "maps": stitched.maps, "overlaps": stitched.overlaps, "consistency": stitched.consistency});
    let text = serde_json::to_vec_pretty(&report).map_err(|e| stage_error("stitch", e.to_string()))?;
    at.put("stitch.json", text.into())?;
    Ok(())
}
