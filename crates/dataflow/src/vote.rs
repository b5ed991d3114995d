//! Several results over the same shapes voted into one labelling (`coseg vote`, and the vote
//! of `coseg benchmark --seeds`): the runs of a job under other seeds, each with a prior of its
//! own, find the same category's parts with different luck; their medoid (the run the others
//! agree with most, chosen without ground truth) names the labels and every point takes its
//! most likely part given every run's label, or the label most runs give it
//! (`coseg_stitch::ensemble::VoteMethod`).
use std::collections::HashMap;
use std::sync::Arc;

use coseg_stitch::ensemble::VoteMethod;
use coseg_store::{
    CategoryKey, Dataset, DatasetWriter, Location, Manifest, RunLayout, SegmentationKind, SegmentationRecord,
    ShapeRecord, VotedShape,
};

use crate::run::run_once;
use crate::stages::{VoteSummary, summarised, to_json};
use crate::{
    Job, JobError, JobEvent, JobSummary, PriorSource, RunOptions, StageOutcome, VoteRun, VoteStage, VoteStart,
};

/// What a vote of one category did.
#[derive(Debug, Clone, PartialEq)]
pub struct Voted {
    pub category: String,
    pub shapes: usize,
    /// Which result named the labels (an index into the results).
    pub medoid: usize,
    /// Per result, the share of points where it agrees with the vote (its labels matched).
    pub agreement: Vec<f64>,
    /// Per shape (the medoid's order), the share of all results' point labels, matched, that
    /// are the vote's: where the runs disagree, the shapes to check first (over the six
    /// benchmark sets' six-run votes its rank correlation with a shape's 1 − RI was 0.49–0.71
    /// on five, none on the five COSEG tele-aliens).
    pub shape_agreement: Vec<(String, f64)>,
}

/// The merge cost up to which a vote's regions are grown before disputed points are settled
/// over them (`coseg_geometry::oversegment_to_cost`): 7–31 regions per mesh on the benchmark
/// sets (median per set), coarser than a co-segmentation's 64, which already made every
/// run's labels whole. Chosen among three costs with throwaway scripts on the kept votes of
/// eight benchmark sets, on points, all twelve runs as witnesses: 0.0025 / 0.005 / 0.01 gained
/// 0.0068 / 0.0091 / 0.0058 on average; 0.01 lost 0.02 on the COSEG tele-aliens, 0.005 at
/// worst 0.0004 (the Labeled PSB chairs). Counts of 8 / 16 / 32 regions per mesh instead
/// gained 0.0097 / 0.0060 / 0.0051, 8 losing 0.0012 at worst: about the same as this cost,
/// which lets an alien keep 31 regions where an airplane has 7 (bench/README.md, "Disputed
/// points settled by their regions (session 43)").
pub const SETTLING_COST: f64 = 0.005;

/// One result's labels of one category, in the order of the first result's shapes.
struct RunLabels {
    url: String,
    labels: Vec<Vec<i32>>,
    records: Vec<SegmentationRecord>,
    shapes: Vec<ShapeRecord>,
}

fn refused(url: &str, message: String) -> JobError {
    JobError::Job { file: url.to_string(), message }
}

fn read_run(at: &Location, category: &str, order: Option<&[String]>) -> Result<RunLabels, JobError> {
    let url = at.url().to_string();
    let data = Dataset::open(at)?;
    let name = data
        .category(category)
        .map_err(|_| refused(&url, format!("no category '{category}' to vote on")))?
        .name
        .clone();
    let mut shapes = data.read_shapes(&name)?;
    let mut predicted: HashMap<String, SegmentationRecord> = HashMap::new();
    for record in data.read_segmentations(&name)?.into_iter().filter(|r| r.kind == SegmentationKind::Predicted) {
        if let Some(first) = predicted.get(&record.shape_id) {
            return Err(refused(
                &url,
                format!(
                    "shape '{}' has two predicted segmentations ('{}', '{}'); vote on results with one each",
                    record.shape_id, first.segmentation_id, record.segmentation_id
                ),
            ));
        }
        predicted.insert(record.shape_id.clone(), record);
    }
    if let Some(order) = order {
        let mut by_id: HashMap<String, ShapeRecord> = shapes.into_iter().map(|s| (s.shape_id.clone(), s)).collect();
        shapes = order
            .iter()
            .map(|id| {
                by_id.remove(id).ok_or_else(|| refused(&url, format!("no shape '{id}', which the first result has")))
            })
            .collect::<Result<_, _>>()?;
        if let Some(extra) = by_id.keys().min() {
            return Err(refused(
                &url,
                format!("shape '{extra}' is not in the first result: vote on results over the same shapes"),
            ));
        }
    }
    let mut labels = Vec::with_capacity(shapes.len());
    let mut records = Vec::with_capacity(shapes.len());
    for shape in &shapes {
        let mut record = predicted
            .remove(&shape.shape_id)
            .ok_or_else(|| refused(&url, format!("shape '{}' has no predicted segmentation", shape.shape_id)))?;
        if record.point_labels.len() != shape.points.len() {
            return Err(refused(
                &url,
                format!(
                    "shape '{}' has {} labels for {} points",
                    shape.shape_id,
                    record.point_labels.len(),
                    shape.points.len()
                ),
            ));
        }
        // The labels move out: the written records get the vote's.
        labels.push(std::mem::take(&mut record.point_labels));
        records.push(record);
    }
    Ok(RunLabels { url, labels, records, shapes })
}

/// The labels of `category` in each of `results` (at least one), in the first's order of
/// shapes, each over the first's points, and K (one more than the highest label).
fn read_runs(results: &[Location], category: &str) -> Result<(Vec<RunLabels>, usize), JobError> {
    let mut runs: Vec<RunLabels> = Vec::with_capacity(results.len());
    let mut order: Option<Vec<String>> = None;
    for at in results {
        let run = read_run(at, category, order.as_deref())?;
        order.get_or_insert_with(|| run.shapes.iter().map(|s| s.shape_id.clone()).collect());
        if let Some(a) = runs
            .first()
            .and_then(|first| first.shapes.iter().zip(&run.shapes).find(|(a, b)| a.points != b.points).map(|(a, _)| a))
        {
            return Err(refused(
                &run.url,
                format!(
                    "shape '{}' has other points than in {}: the results were not made from one dataset",
                    a.shape_id, runs[0].url
                ),
            ));
        }
        runs.push(run);
    }
    let k = runs.iter().flat_map(|r| r.labels.iter().flatten()).copied().max().unwrap_or(0).max(0) as usize + 1;
    Ok((runs, k))
}

/// Votes the labels of `category` in `results` (datasets of predicted labels over the same
/// shapes and points, such as a job's `final/<category>`) into a dataset at `out`: the medoid's
/// shapes and records, each point's label the vote's by `method`, in the medoid's label space.
pub fn vote_results(
    results: &[Location],
    category: &str,
    out: &Location,
    method: VoteMethod,
) -> Result<Voted, JobError> {
    if results.is_empty() {
        return Err(refused(out.url(), "a vote needs results".into()));
    }
    let (mut runs, k) = read_runs(results, category)?;
    let order: Vec<String> = runs[0].shapes.iter().map(|s| s.shape_id.clone()).collect();
    let labellings: Vec<&[Vec<i32>]> = runs.iter().map(|r| r.labels.as_slice()).collect();
    let medoid = coseg_stitch::ensemble::medoid(&labellings, k)?;
    let mut ordered = vec![labellings[medoid]];
    ordered.extend(labellings.iter().enumerate().filter(|&(i, _)| i != medoid).map(|(_, l)| *l));
    let voted = coseg_stitch::ensemble::vote(&ordered, k, method)?;
    let points: usize = voted.iter().map(Vec::len).sum();
    let mut agreement = Vec::with_capacity(labellings.len());
    let mut agreeing_per_shape = vec![0usize; voted.len()];
    for (i, l) in labellings.iter().enumerate() {
        let (agrees, agreeing) = agreeing_points(&voted, l, k, i)?;
        agreement.push(agreeing as f64 / points.max(1) as f64);
        for (count, agrees) in agreeing_per_shape.iter_mut().zip(&agrees) {
            *count += agrees.iter().filter(|&&a| a).count();
        }
    }
    let shape_agreement: Vec<(String, f64)> = order
        .iter()
        .zip(&agreeing_per_shape)
        .zip(&voted)
        .map(|((id, &count), labels)| (id.clone(), count as f64 / (labels.len() * labellings.len()).max(1) as f64))
        .collect();
    // A shape every run left to its category model (a sampled job's) keeps saying so.
    let model_confidences: Vec<Option<f64>> = (0..order.len())
        .map(|s| {
            let each: Option<Vec<f64>> = runs.iter().map(|r| r.records[s].model_confidence()).collect();
            each.map(|c| c.iter().sum::<f64>() / c.len().max(1) as f64)
        })
        .collect();
    let urls: Vec<String> = runs.iter().map(|r| r.url.clone()).collect();
    let provenance = |shape| SegmentationRecord::vote_provenance(method.name(), &urls, &urls[medoid], shape);
    let medoid_run = runs.swap_remove(medoid);
    let mut writer = DatasetWriter::create(out)?;
    for ((((shape, mut record), labels), (_, agreed)), model_confidence) in
        medoid_run.shapes.into_iter().zip(medoid_run.records).zip(voted).zip(&shape_agreement).zip(model_confidences)
    {
        record.point_labels = labels;
        // Face labels are carried from the points again by whoever reads them.
        record.element_labels = None;
        record.provenance = Some(provenance(Some(VotedShape { agreement: *agreed, model_confidence })).to_string());
        writer.add_segmentation(record)?;
        writer.add_shape(shape)?;
    }
    writer.commit(Manifest { produced_by: provenance(None), ..Manifest::default() })?;
    Ok(Voted { category: category.to_string(), shapes: order.len(), medoid, agreement, shape_agreement })
}

/// The labels of `category` at `final_at` (a vote's, merged or not) with the points fewer
/// than half of `witnesses` agree on settled: each takes the majority label of its
/// valley-bounded region's undisputed points ([`SETTLING_COST`],
/// `coseg_cosegment::PointRegions::settle`). The witnesses are results over the same shapes
/// and points (the voted runs, or all of a job's runs where one start's are voted), each
/// matched to the vote over the whole category. Rewrites `final_at` where a label changed;
/// returns every shape's labels and how many points changed. Only the meshes of shapes with a
/// disputed point are read.
pub fn settle_voted(final_at: &Location, witnesses: &[Location], category: &str) -> Result<Settled, JobError> {
    let results: Vec<Location> = std::iter::once(final_at.clone()).chain(witnesses.iter().cloned()).collect();
    let (mut runs, k) = read_runs(&results, category)?;
    let vote = runs.remove(0);
    let order: Vec<String> = vote.shapes.iter().map(|s| s.shape_id.clone()).collect();
    let mut agreeing: Vec<Vec<usize>> = vote.labels.iter().map(|l| vec![0; l.len()]).collect();
    for (i, witness) in runs.iter().enumerate() {
        let (agrees, _) = agreeing_points(&vote.labels, &witness.labels, k, i + 1)?;
        for (counts, agrees) in agreeing.iter_mut().zip(agrees) {
            for (count, agrees) in counts.iter_mut().zip(agrees) {
                *count += usize::from(agrees);
            }
        }
    }
    let disputed: Vec<Vec<bool>> =
        agreeing.iter().map(|counts| counts.iter().map(|&c| 2 * c < witnesses.len()).collect()).collect();
    let at: Vec<usize> = (0..vote.shapes.len()).filter(|&s| disputed[s].contains(&true)).collect();
    let some: Vec<ShapeRecord> = at.iter().map(|&s| vote.shapes[s].clone()).collect();
    let regions = coseg_cosegment::PointRegions::read_to_cost(&some, SETTLING_COST)?;
    let settled = regions.settle(
        &some,
        at.iter().map(|&s| vote.labels[s].clone()).collect(),
        &at.iter().map(|&s| disputed[s].clone()).collect::<Vec<_>>(),
    )?;
    let mut labels = vote.labels;
    let mut changed = 0;
    for (&s, settled) in at.iter().zip(settled) {
        changed += settled.iter().zip(&labels[s]).filter(|(a, b)| a != b).count();
        labels[s] = settled;
    }
    let labels: Vec<(String, Vec<i32>)> = order.into_iter().zip(labels).collect();
    if changed > 0 {
        rewrite_labels(final_at, category, &labels)?;
    }
    Ok(Settled { labels, changed })
}

/// Per shape and point, whether `other` (its labels matched into `reference`'s over the
/// whole set, `coseg_stitch::ensemble::matching`) gives the reference's label, and how many
/// points do.
fn agreeing_points(
    reference: &[Vec<i32>],
    other: &[Vec<i32>],
    k: usize,
    index: usize,
) -> Result<(Vec<Vec<bool>>, i64), JobError> {
    let (map, agreeing) = coseg_stitch::ensemble::matching(reference, other, k, index)?;
    // Labels in 0..k: checked by the matching.
    let agrees = other
        .iter()
        .zip(reference)
        .map(|(theirs, ours)| theirs.iter().zip(ours).map(|(&t, &o)| map[t as usize] as i32 == o).collect())
        .collect();
    Ok((agrees, agreeing))
}

/// What [`settle_voted`] did: every shape's labels after it, and how many points changed.
#[derive(Debug, Clone, PartialEq)]
pub struct Settled {
    pub labels: Vec<(String, Vec<i32>)>,
    pub changed: usize,
}

/// A job with `[vote]`: the job run once per seed, each a whole run under `OUT/seeds/<seed>`
/// (keyed, resumed and reused as any run), and once more per seed and `[vote] poolings`
/// under `OUT/seeds/<seed>-<pooling>` with the seed's own run's prior; then every category's
/// final labels voted into `OUT/final/<category>`, the first seed's dataset copied to
/// `OUT/dataset` and the summary written to `OUT/summary.json`, so that `eval`, `export` and
/// `report` read the vote as they read a run. The vote is made again on every run from the
/// runs' labels (it takes under a second on 22 chairs), so it is never older than they are.
/// Process 0 votes; the others return a summary without categories.
pub(crate) fn run_voted(
    job: &Job,
    vote: &VoteStage,
    options: &RunOptions,
    on_event: Arc<dyn Fn(&JobEvent) + Send + Sync>,
) -> Result<JobSummary, JobError> {
    let layout = RunLayout::parse(&options.out.clone().unwrap_or_else(|| job.out.clone()))?;
    let preset = coseg_cosegment::CosegConfig::from_file(&job.cosegment.config)?;
    let own_pooling = job.cosegment.pooling.unwrap_or(preset.loss.pooling);
    let own_kmeans = job.cosegment.kmeans_init_epochs.unwrap_or(preset.schedule.kmeans_init_epochs);
    if vote.kmeans_starts.contains(&own_kmeans) {
        return Err(refused(
            &job.name,
            format!(
                "[vote] kmeans_starts: {own_kmeans} epochs is the K-means start every seed's own run has already ({})",
                job.cosegment.config.display()
            ),
        ));
    }
    if vote.poolings.contains(&own_pooling) {
        return Err(refused(
            &job.name,
            format!(
                "[vote] poolings: '{}' is the pooling every seed's own run co-segments with already ({})",
                own_pooling.name(),
                job.cosegment.config.display()
            ),
        ));
    }
    let run_job = |run: VoteRun| -> Job {
        let mut seeded = job.with_seed(run.seed);
        if run != VoteRun::own(run.seed) {
            seeded.cosegment.pooling = run.pooling.or(seeded.cosegment.pooling);
            seeded.cosegment.kmeans_init_epochs = run.kmeans.or(seeded.cosegment.kmeans_init_epochs);
            // The seed's own run's prior: the runs of a seed differ in co-segmentation only.
            let own = VoteRun::own(run.seed);
            seeded.prior.source =
                PriorSource::Given { path: RunLayout::new(layout.seed_run(&own.folder())).priors_given() };
            // Both are how a prior the job trains is trained; this one is trained already.
            (seeded.prior.seed, seeded.prior.turn) = (None, None);
        }
        seeded
    };
    let run_one = |run: VoteRun, workers: usize| -> Result<JobSummary, JobError> {
        let mut cluster = options.cluster.clone();
        cluster.threads = workers;
        let run_options =
            RunOptions { out: Some(layout.seed_run(&run.folder()).url().to_string()), cluster, ..options.clone() };
        run_once(&run_job(run), &run_options, run_events(run, &on_event))
    };
    // In one process, the runs go side by side, the workers split between them: a
    // category's prior trains on one worker while the others wait for its batches (80% of a
    // COSEG chairs run), so one run at a time leaves cores idle. Labels do not depend on the
    // workers a run has ([compute] threads_per_task); processes of a cluster share one
    // hostfile's ports, so there the runs go one after the other. The runs of other poolings
    // follow the seeds' own, whose priors they take.
    let workers = options.cluster.threads.max(1);
    // Sized here for all the workers, not by the first run with its share of them.
    crate::run::size_rayon_pool(job, workers);
    let side_by_side = if options.cluster.processes > 1 { 1 } else { workers };
    let all_runs = vote.runs();
    let (own_runs, other_runs): (Vec<VoteRun>, Vec<VoteRun>) =
        all_runs.iter().partition(|r| **r == VoteRun::own(r.seed));
    let mut runs = Vec::with_capacity(all_runs.len());
    for wave in own_runs.chunks(side_by_side).chain(other_runs.chunks(side_by_side)) {
        let each = (workers / wave.len()).max(1);
        let results: Vec<Result<JobSummary, String>> = std::thread::scope(|scope| {
            let handles: Vec<_> =
                wave.iter().map(|&run| scope.spawn(move || run_one(run, each).map_err(|e| e.to_string()))).collect();
            handles.into_iter().map(|h| h.join().unwrap_or_else(|_| Err("a run panicked".to_string()))).collect()
        });
        for (run, result) in wave.iter().zip(results) {
            runs.push(result.map_err(|e| JobError::Failed(format!("{run}'s run: {e}")))?);
        }
    }
    let root = layout.root().url().to_string();
    if options.cluster.process != 0 {
        return Ok(JobSummary { layout_version: RunLayout::VERSION, out: root, categories: Vec::new() });
    }
    let run_layouts: Vec<RunLayout> = runs.iter().map(|r| RunLayout::parse(&r.out)).collect::<Result<_, _>>()?;
    // Until the vote's own summary lands, the output says the job has not finished: an earlier
    // vote's would describe final labels this one is replacing.
    layout.root().delete(RunLayout::SUMMARY)?;
    let copied = Dataset::open(&run_layouts[0].dataset())?.copy_to(&layout.dataset())?;
    let outcome = if copied { StageOutcome::Computed(format!("{}'s", all_runs[0])) } else { StageOutcome::Reused };
    on_event(&JobEvent::Stage { stage: "vote: dataset".into(), outcome });
    let dataset = Dataset::open(&layout.dataset())?;
    let mut categories = Vec::with_capacity(runs[0].categories.len());
    for category in &runs[0].categories {
        let name = category.category.as_str();
        let key = CategoryKey::of(name);
        let per_run =
            runs.iter()
                .map(|r| {
                    r.categories.iter().find(|c| c.category == name).ok_or_else(|| {
                        refused(&r.out, format!("no category '{name}', which {}'s run has", all_runs[0]))
                    })
                })
                .collect::<Result<Vec<_>, _>>()?;
        let all_finals: Vec<Location> = run_layouts.iter().map(|l| l.final_labels(&key)).collect();
        // With several starts, the runs of the one whose runs agree most are voted.
        let starts = start_groups(&all_runs, &all_finals, name)?;
        let chosen: Vec<usize> = match starts.iter().find(|s| s.voted) {
            Some(start) => start.runs.iter().filter_map(|r| all_runs.iter().position(|a| a == r)).collect(),
            None => (0..all_runs.len()).collect(),
        };
        let voted_runs: Vec<VoteRun> = chosen.iter().map(|&i| all_runs[i]).collect();
        let per_run: Vec<&crate::CategorySummary> = chosen.iter().map(|&i| per_run[i]).collect();
        let finals: Vec<Location> = chosen.iter().map(|&i| all_finals[i].clone()).collect();
        let final_at = layout.final_labels(&key);
        // A stitch record here is an earlier run's without [vote] into the same folder: it
        // describes no batch of the vote.
        final_at.delete(RunLayout::STITCH)?;
        let voted = vote_results(&finals, name, &final_at, vote.method)?;
        let (written, merges) = if vote.merge {
            let priors: Vec<Location> = vote
                .seeds
                .iter()
                .map(|&seed| own_prior(job, &RunLayout::new(layout.seed_run(&VoteRun::own(seed).folder())), &key))
                .collect::<Result<_, _>>()?;
            let merged = merge_voted(job, &priors, name, &dataset, &final_at)?;
            (merged.labels, merged.merges)
        } else {
            let written: Vec<(String, Vec<i32>)> = Dataset::open(&final_at)?
                .read_segmentations(name)?
                .into_iter()
                .map(|s| (s.shape_id, s.point_labels))
                .collect();
            (written, Vec::new())
        };
        // After the merge: a merged label's points are disputed by the runs that keep it apart.
        let (written, settled) = if vote.settle {
            let settled = settle_voted(&final_at, &all_finals, name)?;
            (settled.labels, settled.changed)
        } else {
            (written, 0)
        };
        let medoid = per_run[voted.medoid];
        let summary = crate::CategorySummary {
            batches: medoid.batches,
            batches_reused: medoid.batches_reused,
            consistency: medoid.consistency,
            low_overlaps: medoid.low_overlaps,
            model: medoid.model.clone(),
            mirrored_batches: medoid.mirrored_batches,
            merges,
            vote: Some(VoteSummary {
                method: vote.method,
                runs: voted_runs.clone(),
                medoid: voted_runs[voted.medoid],
                agreement: voted.agreement.clone(),
                ri_errors: per_run.iter().map(|c| c.ri_error).collect(),
                least_agreed: coseg_model::least_confident(voted.shape_agreement.clone()),
                starts,
                settled,
            }),
            ..summarised(name, &final_at, &dataset, &written)?
        };
        let outcome = StageOutcome::Computed(format!(
            "{}'s labels, {} runs, {} disputed points settled",
            voted_runs[voted.medoid],
            voted_runs.len(),
            settled
        ));
        on_event(&JobEvent::Stage { stage: format!("vote {name}"), outcome });
        categories.push(summary);
    }
    let summary = JobSummary { layout_version: RunLayout::VERSION, out: root, categories };
    layout.root().put(RunLayout::SUMMARY, to_json("vote", &summary)?.into())?;
    Ok(summary)
}

/// With `[vote] kmeans_starts`, the runs grouped by their start (the preset's first), each
/// group's `coseg_stitch::ensemble::shape_agreement` over its final labels of `category`,
/// and the group that agrees most marked voted (ties to the earlier); empty with one start.
fn start_groups(runs: &[VoteRun], finals: &[Location], category: &str) -> Result<Vec<VoteStart>, JobError> {
    let mut starts: Vec<VoteStart> = Vec::new();
    for run in runs {
        match starts.iter_mut().find(|s| s.kmeans == run.kmeans) {
            Some(start) => start.runs.push(*run),
            None => starts.push(VoteStart { kmeans: run.kmeans, runs: vec![*run], shape_agreement: 0.0, voted: false }),
        }
    }
    if starts.len() < 2 {
        return Ok(Vec::new());
    }
    for start in &mut starts {
        let of_start: Vec<Location> =
            runs.iter().zip(finals).filter(|(r, _)| r.kmeans == start.kmeans).map(|(_, at)| at.clone()).collect();
        let (of_start, k) = read_runs(&of_start, category)?;
        let labellings: Vec<&[Vec<i32>]> = of_start.iter().map(|r| r.labels.as_slice()).collect();
        start.shape_agreement = coseg_stitch::ensemble::shape_agreement(&labellings, k)?;
    }
    let best = (0..starts.len())
        .fold(0, |best, s| if starts[s].shape_agreement > starts[best].shape_agreement { s } else { best });
    starts[best].voted = true;
    Ok(starts)
}

/// `coseg vote --job`: the runs voted (run folders of `job`, e.g. `coseg benchmark --seeds`'
/// `DIR/seed-S/run` or a voted job's `seeds/<run>`) and the priors that merge their vote of
/// one category as the job's `[vote] merge` does: those of the runs that have their own, and
/// for a voted job's other poolings and starts, which took their seed's, the prior of the
/// seed's own run beside them (`seeds/<seed>`; one prior counts once). Found before anything
/// is voted, so runs that are not the job's are refused with nothing written.
#[derive(Debug, Clone)]
pub struct RunsOfJob {
    priors: Vec<Location>,
    dataset: Location,
}

impl RunsOfJob {
    pub fn find(job: &Job, runs: &[String], category: &str) -> Result<Self, JobError> {
        let key = CategoryKey::of(category);
        let mut priors: Vec<Location> = Vec::new();
        let mut dataset = None;
        for run in runs {
            let layout = RunLayout::parse(run)?;
            if !layout.dataset().exists(coseg_store::MANIFEST)? {
                return Err(refused(
                    run,
                    "not a run folder of the job (no dataset/ in it): `coseg vote --job` takes the runs, not their final labels"
                        .into(),
                ));
            }
            let mut at = own_prior(job, &layout, &key)?;
            let mut trained = at.exists(coseg_prior::CHECKPOINT_FILE)?;
            if !trained && let Some(own) = seed_run_beside(run) {
                at = own_prior(job, &RunLayout::parse(&own)?, &key)?;
                trained = at.exists(coseg_prior::CHECKPOINT_FILE)?;
            }
            if trained && !priors.iter().any(|p| p.url() == at.url()) {
                priors.push(at);
            }
            dataset.get_or_insert_with(|| layout.dataset());
        }
        let (Some(dataset), false) = (dataset, priors.is_empty()) else {
            return Err(refused(&runs.join(", "), format!("no run has a prior of its own for category '{category}'")));
        };
        Ok(Self { priors, dataset })
    }

    /// The vote in `final_at` merged (rewritten when any labels are).
    pub fn merge_vote(
        &self,
        job: &Job,
        category: &str,
        final_at: &Location,
    ) -> Result<coseg_cosegment::MergedLabels, JobError> {
        merge_voted(job, &self.priors, category, &Dataset::open(&self.dataset)?, final_at)
    }
}

/// For a voted job's run folder that took its seed's prior (`OUT/seeds/4-kmeans15`), the
/// seed's own run beside it (`OUT/seeds/4`).
fn seed_run_beside(run: &str) -> Option<String> {
    let (parent, folder) = run.trim_end_matches('/').rsplit_once('/')?;
    VoteRun::own_folder_of(folder).map(|own| format!("{parent}/{own}"))
}

/// Where `run`'s prior for `key` is: the one the job gives it, or the one it trained.
pub(crate) fn own_prior(job: &Job, run: &RunLayout, key: &CategoryKey) -> Result<Location, JobError> {
    Ok(match &job.prior.source {
        PriorSource::Given { path } => Location::existing(&job.expand(path, run.root().url(), key.as_str()))?,
        PriorSource::Train { .. } => run.prior(key),
    })
}

/// The vote's labels of `category` in `final_at` with the labels merged that every one of
/// `priors` (the seeds' own) says are one part (`coseg_cosegment::merge_labels`); `final_at`
/// rewritten when any are.
pub(crate) fn merge_voted(
    job: &Job,
    priors: &[Location],
    category: &str,
    dataset: &Dataset,
    final_at: &Location,
) -> Result<coseg_cosegment::MergedLabels, JobError> {
    let priors = priors
        .iter()
        .map(|at| {
            let mut prior = coseg_prior::TrainedPrior::load(at, coseg_nn::tch::Device::Cpu)?;
            // A cross-category prior serves this category, as in the runs (`[prior] category`).
            prior.metadata.category = category.to_string();
            Ok(prior)
        })
        .collect::<Result<Vec<_>, JobError>>()?;
    let presets = crate::stages::Presets::read(job)?;
    let config = coseg_cosegment::CosegConfig { k: presets.k(category)?, ..presets.coseg.clone() };
    let voted = Dataset::open(final_at)?;
    let records = voted.read_segmentations(category)?;
    let written: Vec<(String, Vec<i32>)> =
        records.iter().map(|r| (r.shape_id.clone(), r.point_labels.clone())).collect();
    let refs: Vec<&coseg_prior::TrainedPrior> = priors.iter().collect();
    let merged = coseg_cosegment::merge_labels(&refs, dataset, &config, category, &written)?;
    if merged.merges.is_empty() {
        return Ok(merged);
    }
    drop(voted);
    rewrite_labels(final_at, category, &merged.labels)?;
    Ok(merged)
}

/// The dataset at `final_at` written again with each listed shape's point labels replaced.
fn rewrite_labels(final_at: &Location, category: &str, rows: &[(String, Vec<i32>)]) -> Result<(), JobError> {
    let voted = Dataset::open(final_at)?;
    let records = voted.read_segmentations(category)?;
    let labels: HashMap<&str, &Vec<i32>> = rows.iter().map(|(id, l)| (id.as_str(), l)).collect();
    let produced_by = voted.manifest().produced_by.clone();
    let shapes = voted.read_shapes(category)?;
    drop(voted);
    let mut writer = DatasetWriter::create(final_at)?;
    for (shape, mut record) in shapes.into_iter().zip(records) {
        if record.shape_id != shape.shape_id {
            return Err(crate::stages::stage_error(
                "vote",
                format!("{}: shapes and labels out of order", final_at.url()),
            ));
        }
        if let Some(row) = labels.get(record.shape_id.as_str()) {
            record.point_labels = (*row).clone();
        }
        writer.add_segmentation(record)?;
        writer.add_shape(shape)?;
    }
    writer.commit(Manifest { produced_by, ..Manifest::default() })?;
    Ok(())
}

/// A run's events, named by its seed and pooling (runs side by side interleave theirs).
fn run_events(run: VoteRun, on_event: &Arc<dyn Fn(&JobEvent) + Send + Sync>) -> Arc<dyn Fn(&JobEvent) + Send + Sync> {
    let events = on_event.clone();
    Arc::new(move |event: &JobEvent| {
        events(&match event {
            JobEvent::Stage { stage, outcome } => {
                JobEvent::Stage { stage: format!("{run}: {stage}"), outcome: outcome.clone() }
            }
            JobEvent::Batch { category, batch, batches, skipped } => JobEvent::Batch {
                category: format!("{category} ({run})"),
                batch: *batch,
                batches: *batches,
                skipped: *skipped,
            },
        });
    })
}
