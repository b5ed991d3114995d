//! Co-segmenting a set of shapes: the optimisation loop, the final labels, and the output
//! (a `predicted` segmentation table, per-label statistics, coloured PLYs).
use std::time::Instant;

use coseg_geometry::{SeededRng, derive_seed};
use coseg_nn::tch::{Kind, Reduction, Tensor, nn};
use coseg_nn::{Adam, WeightMismatch, seeded_init};
use coseg_prior::{GroupingPlan, PlanBatch, PriorError, TrainedPrior, same_category};
use coseg_store::{
    Dataset, DatasetWriter, Labelling, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord,
};
use serde::Serialize;

use crate::model::{Forward, FrozenPrior, LossTerms, PartClassifier, forward, refine_and_score};
use crate::{CosegConfig, CosegError, LabelSource, MirroredMerge, RestartChoice, merge_mirrored_labels};

#[derive(Debug, Clone, Default)]
pub struct CosegOptions {
    pub category: String,
    /// Only these shapes (all of the category when empty).
    pub shapes: Vec<String>,
    /// Overrides the preset's K.
    pub k: Option<usize>,
    /// Overrides the preset's epochs.
    pub epochs: Option<usize>,
    /// Overrides the preset's learning rate.
    pub learning_rate: Option<f64>,
    /// A finished co-segmentation (a `write_result` folder) whose trained classifier starts
    /// this one instead of a random one: the new shapes start in its label space. Its K and
    /// its prior's preset must be this run's.
    pub init: Option<Location>,
    /// Labels (shape id → one label in 0..K per point) that a fresh classifier is fitted to
    /// before the co-segmentation loss takes over, instead of the preset's K-means start: a
    /// labelling to improve on (a category model's, another run's). Ignored with `init`.
    pub start_labels: Labelling,
}

/// The trained classifier's weights beside a result (libtorch's tensor archive).
pub const CLASSIFIER_FILE: &str = "classifier.ot";

#[derive(Debug, Clone, PartialEq)]
pub enum CosegEvent {
    Start { shapes: usize, steps: usize },
    Step { epoch: usize, step: usize, terms: LossTerms },
}

#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct LabelStat {
    pub label: i32,
    pub points: usize,
    /// Shapes that have at least one point of the label.
    pub shapes: usize,
}

/// How a fixed labelling of a set scores under a prior and a preset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct LabellingScore {
    /// The co-segmentation loss of the labels.
    pub loss: LossTerms,
    /// Share of the points whose label survives the prior: the labels as one-hot proposals,
    /// refined, recomposed and labelled as final labels are. A prior that does not give a
    /// labelling back cannot make it the optimisation's answer.
    pub kept: f64,
}

/// One restart of a co-segmentation and how its labels scored.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct RestartScore {
    pub seed: u64,
    pub loss: LossTerms,
}

/// Labels for every shape of the set, and how they were found.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct CosegResult {
    pub method: String,
    pub category: String,
    #[serde(skip)]
    pub shapes: Vec<ShapeRecord>,
    #[serde(skip)]
    pub labels: Vec<Vec<i32>>,
    pub shape_ids: Vec<String>,
    /// Non-empty labels, renumbered 0.. in the order of the classifier's outputs.
    pub label_stats: Vec<LabelStat>,
    /// Distinct labels per shape (the part count found).
    pub parts_per_shape: Vec<usize>,
    /// Mean loss terms per epoch.
    pub epoch_losses: Vec<LossTerms>,
    pub k: usize,
    pub seed: u64,
    pub seconds: f64,
    /// Set when the loss became NaN: the labels are those of the last good step.
    pub stopped: Option<String>,
    /// The result whose classifier started this one (`CosegOptions::init`).
    pub init: Option<String>,
    /// Each restart's seed and the co-segmentation loss of its labels (empty with one
    /// restart); `seed` is the one kept, the lowest.
    #[serde(default)]
    pub restarts: Vec<RestartScore>,
    /// The labels are the restarts' vote (`RestartChoice::Vote`), in `seed`'s label space.
    #[serde(default)]
    pub restarts_voted: bool,
    /// Labels made one as mirror images (`CosegConfig::merge_mirrored`), in the classifier's
    /// label numbers (before `label_stats` renumbered them).
    #[serde(default)]
    pub mirrored: Vec<MirroredMerge>,
    /// The trained classifier (empty for the baselines, which have none).
    #[serde(skip)]
    pub classifier: Vec<u8>,
}

/// The dataset's name of `category`, which `prior` must be a prior of.
fn served_category(dataset: &Dataset, prior: &TrainedPrior, category: &str) -> Result<String, CosegError> {
    let name = dataset.category(category)?.name.clone();
    if !same_category(&name, &prior.metadata.category) {
        return Err(PriorError::CategoryMismatch { prior: prior.metadata.category.clone(), data: name }.into());
    }
    Ok(name)
}

/// The shapes of a set: the category's, or the listed ones; errors name what is wrong.
pub(crate) fn select_shapes(
    dataset: &Dataset,
    prior: &TrainedPrior,
    category: &str,
    ids: &[String],
) -> Result<(String, Vec<ShapeRecord>), CosegError> {
    let name = served_category(dataset, prior, category)?;
    let shapes = if ids.is_empty() { dataset.read_shapes(&name)? } else { dataset.read_shapes_of(&name, ids)? };
    if !ids.is_empty() {
        let missing: Vec<String> =
            ids.iter().filter(|id| !shapes.iter().any(|s| &s.shape_id == *id)).cloned().collect();
        if !missing.is_empty() {
            return Err(CosegError::UnknownShapes {
                data: dataset.location().url().to_string(),
                category: name,
                shapes: missing,
            });
        }
    }
    if shapes.len() < 2 {
        return Err(CosegError::TooFewShapes { category: name, shapes: shapes.len() });
    }
    Ok((name, shapes))
}

pub(crate) fn plans(
    shapes: &[ShapeRecord],
    prior: &TrainedPrior,
    dataset: &Dataset,
) -> Result<Vec<GroupingPlan>, CosegError> {
    Ok(coseg_prior::grouping_plans(shapes, &prior.config, dataset.location().url())?)
}

/// The frozen prior's whole-shape features of every shape, `[C, N]` each: they never change
/// during the optimisation, so they are computed once.
pub(crate) fn prior_shape_features(
    prior: &TrainedPrior,
    shapes: &[ShapeRecord],
    plans: &[GroupingPlan],
) -> Result<Vec<Tensor>, CosegError> {
    let features = per_shape(prior, shapes, plans, |batch| Ok(Some(prior.network.shape_features(batch, false)?)))?;
    Ok(features.unwrap_or_default())
}

/// The frozen prior's MSG features of every shape, `[C, N]` each, when its MSG encoder does
/// not see the indicator (`[msg] indicator = false`): then they too are the shape's own, and
/// are computed once instead of once per proposal map and step.
fn prior_msg_features(
    prior: &TrainedPrior,
    shapes: &[ShapeRecord],
    plans: &[GroupingPlan],
) -> Result<Option<Vec<Tensor>>, CosegError> {
    per_shape(prior, shapes, plans, |batch| Ok(prior.network.shape_msg_features(batch, false)))
}

/// `features` of every shape, in batches of 8, one `[C, N]` tensor per shape; `None` when
/// `features` gives none.
fn per_shape(
    prior: &TrainedPrior,
    shapes: &[ShapeRecord],
    plans: &[GroupingPlan],
    features: impl Fn(&PlanBatch) -> Result<Option<Tensor>, coseg_prior::PriorError>,
) -> Result<Option<Vec<Tensor>>, CosegError> {
    let device = prior.vs.device();
    let rows: Vec<usize> = (0..shapes.len()).collect();
    let mut all = Vec::with_capacity(shapes.len());
    for chunk in rows.chunks(8) {
        let batch = PlanBatch::for_shapes(shapes, plans, chunk, device);
        let Some(batch_features) = coseg_nn::tch::no_grad(|| features(&batch))? else {
            return Ok(None);
        };
        all.extend((0..chunk.len() as i64).map(|i| batch_features.get(i)));
    }
    Ok(Some(all))
}

/// Renumbers the labels that occur to 0.. (in label order) and counts them.
pub(crate) fn compact(labels: &mut [Vec<i32>], k: usize) -> (Vec<LabelStat>, Vec<usize>) {
    let mut points = vec![0usize; k];
    let mut shapes = vec![0usize; k];
    for row in labels.iter() {
        let mut seen = vec![false; k];
        for &l in row {
            points[l as usize] += 1;
            seen[l as usize] = true;
        }
        for (s, seen) in shapes.iter_mut().zip(seen) {
            *s += usize::from(seen);
        }
    }
    let mut map = vec![-1i32; k];
    let mut stats = Vec::new();
    for l in 0..k {
        if points[l] > 0 {
            map[l] = stats.len() as i32;
            stats.push(LabelStat { label: map[l], points: points[l], shapes: shapes[l] });
        }
    }
    let mut per_shape = Vec::with_capacity(labels.len());
    for row in labels.iter_mut() {
        for l in row.iter_mut() {
            *l = map[*l as usize];
        }
        let mut distinct: Vec<i32> = row.clone();
        distinct.sort_unstable();
        distinct.dedup();
        per_shape.push(distinct.len());
    }
    (stats, per_shape)
}

fn snapshot(vs: &nn::VarStore) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs.variables().into_iter().map(|(n, t)| (n, t.detach().copy())).collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn restore(vs: &nn::VarStore, saved: &[(String, Tensor)]) {
    let variables = vs.variables();
    coseg_nn::tch::no_grad(|| {
        for (name, t) in saved {
            if let Some(var) = variables.get(name) {
                var.shallow_clone().copy_(t);
            }
        }
    });
}

/// Recomputes the classifier's batch-norm running statistics on the set with its final
/// weights: the mean of the statistics of the set's minibatches in training mode, one
/// forward each (`coseg_nn::recompute_batch_norm_statistics`). The statistics the
/// optimisation leaves trail its weights: over a few dozen steps at the preset's learning
/// rate the weights move faster than a momentum of 0.1 follows, and labelling in eval mode
/// with those stale statistics collapsed shapes that training mode split (the demo's 8 first
/// chairs, after a K-means start: 1 − RI 0.6497, one part per shape, against 0.3134
/// recalibrated).
pub fn recalibrate_batch_norm(
    vs: &nn::VarStore,
    classifier: &PartClassifier,
    shapes: &[ShapeRecord],
    plans: &[GroupingPlan],
    minibatch: usize,
    device: coseg_nn::tch::Device,
) -> Result<(), CosegError> {
    let all: Vec<usize> = (0..shapes.len()).collect();
    let chunks: Vec<&[usize]> = all.chunks(minibatch.max(1)).collect();
    coseg_nn::recompute_batch_norm_statistics(vs, chunks.len(), |i| {
        let batch = PlanBatch::for_shapes(shapes, plans, chunks[i], device);
        // Only the running statistics this pass updates are wanted, not its output.
        let _features = coseg_nn::tch::no_grad(|| classifier.forward_t(&batch, true))?;
        Ok(chunks[i].len() as f64)
    })
}

/// The set's shapes in epoch `epoch`'s order, shuffled by a seed of its own for each phase.
pub fn epoch_order(seed: u64, phase: &str, epoch: usize, shapes: usize) -> Vec<usize> {
    let mut rng = SeededRng::new(derive_seed(seed, &format!("{phase}-{epoch}")));
    let mut order: Vec<usize> = (0..shapes).collect();
    rng.shuffle(&mut order);
    order
}

/// Given labels of the set's shapes, in its order: every shape needs a row of its point
/// count, in 0..K.
fn labels_in_set_order(
    shapes: &[ShapeRecord],
    given: &[(String, Vec<i32>)],
    k: usize,
) -> Result<Vec<Vec<i32>>, CosegError> {
    shapes
        .iter()
        .map(|shape| {
            let bad = |message: String| CosegError::BadLabels { shape: shape.shape_id.clone(), message };
            let (_, row) = given
                .iter()
                .find(|(id, _)| *id == shape.shape_id)
                .ok_or_else(|| bad("no labels given for it".into()))?;
            if row.len() != shape.points.len() {
                return Err(bad(format!("{} labels for {} points", row.len(), shape.points.len())));
            }
            if let Some(l) = row.iter().find(|&&l| l < 0 || l as usize >= k) {
                return Err(bad(format!("label {l} is outside 0..{k}")));
            }
            Ok(row.clone())
        })
        .collect()
}

/// Optimisation steps of fitting a fresh classifier to given start labels, whatever the
/// set's size: 15 epochs of a set of 6 (15 steps) left the classifier at the commonest
/// label's share of agreement (0.415 against 0.410, the tiny prior's chairs), and on the
/// demo's 16 chairs (45 steps) at 1 − RI 0.3073 against the labels it was fitted to.
const START_FIT_STEPS: usize = 150;

/// Fits the classifier to fixed per-point targets (one K-means clustering of the set, or
/// given start labels) with cross-entropy over the schedule's minibatches.
fn fit_to_labels(
    classifier: &PartClassifier,
    adam: &mut Adam,
    set: &SetInputs<'_>,
    targets: &[Vec<i32>],
    epochs: usize,
    config: &CosegConfig,
) -> Result<(), CosegError> {
    let (shapes, device) = (set.shapes, set.device());
    let seed = config.schedule.seed;
    let minibatch = config.schedule.minibatch.min(shapes.len()).max(1);
    for epoch in 0..epochs {
        let order = epoch_order(seed, "kmeans-init-epoch", epoch, shapes.len());
        let mut total = 0.0;
        for chunk in order.chunks(minibatch) {
            let batch = set.batch(chunk);
            let flat: Vec<i64> = chunk.iter().flat_map(|&s| targets[s].iter().map(|&l| i64::from(l))).collect();
            let target = Tensor::from_slice(&flat).view([batch.batch, batch.points]).to_device(device);
            let logits = classifier.forward_t(&batch, true)?;
            let loss = logits.log_softmax(1, Kind::Float).nll_loss_nd::<Tensor>(&target, None, Reduction::Mean, -100);
            total += loss.double_value(&[]);
            adam.zero_grad();
            loss.backward();
            adam.step();
        }
        tracing::info!(epoch, loss = total / order.len().div_ceil(minibatch) as f64, "start-label fit epoch");
    }
    Ok(())
}

/// Optimises a fresh K-way classifier on the set until its parts are consistent, and labels
/// every point. Deterministic for a fixed seed.
pub fn cosegment(
    prior: &TrainedPrior,
    dataset: &Dataset,
    config: &CosegConfig,
    options: &CosegOptions,
    on_event: &mut dyn FnMut(&CosegEvent),
) -> Result<CosegResult, CosegError> {
    let started = Instant::now();
    let mut config = config.clone();
    if let Some(k) = options.k {
        if k < 2 {
            return Err(CosegError::BadK { k });
        }
        config.k = k;
    }
    let epochs = options.epochs.unwrap_or(config.schedule.epochs);
    let (category, shapes) = select_shapes(dataset, prior, &options.category, &options.shapes)?;
    let regions = PointRegions::read(&shapes, config.regions)?;
    let pass = PriorPass::of(prior, &shapes, dataset)?;
    let set = pass.set();

    let restarts = config.schedule.restarts.max(1);
    let steps = minibatches(&(0..shapes.len()).collect::<Vec<_>>(), config.schedule.minibatch.min(shapes.len())).len();
    on_event(&CosegEvent::Start { shapes: shapes.len(), steps: restarts * epochs * steps });
    let mut attempts = Vec::with_capacity(restarts);
    for restart in 0..restarts {
        let mut attempt_config = config.clone();
        attempt_config.schedule.seed = restart_seed(config.schedule.seed, restart);
        let attempt = optimise(prior, &set, &attempt_config, options, epochs, on_event)?;
        // One attempt needs no score: nothing is chosen.
        let loss = if restarts > 1 { Some(score_labels(&set, &attempt.labels, &config)?.loss) } else { None };
        if let Some(loss) = loss {
            tracing::info!(restart, seed = attempt_config.schedule.seed, loss = loss.total, "co-segmentation restart");
        }
        attempts.push((attempt_config.schedule.seed, loss, attempt));
    }
    let chosen = attempts
        .iter()
        .enumerate()
        .min_by(|a, b| {
            let total = |x: &Option<LossTerms>| {
                x.map_or(f64::INFINITY, |t| if t.total.is_nan() { f64::INFINITY } else { t.total })
            };
            total(&a.1.1).total_cmp(&total(&b.1.1))
        })
        .map_or(0, |(i, _)| i);
    let restart_scores: Vec<RestartScore> =
        attempts.iter().filter_map(|(seed, loss, _)| loss.map(|loss| RestartScore { seed: *seed, loss })).collect();
    let voted = match config.schedule.restart_choice {
        RestartChoice::Vote if attempts.len() > 1 => {
            let chosen_first = std::iter::once(chosen).chain((0..attempts.len()).filter(|&i| i != chosen));
            let labellings: Vec<&[Vec<i32>]> = chosen_first.map(|i| attempts[i].2.labels.as_slice()).collect();
            Some(vote(&labellings, config.k)?)
        }
        _ => None,
    };
    let (seed, _, attempt) = attempts.swap_remove(chosen);
    let Attempt { labels, epoch_losses, stopped, classifier } = attempt;
    let voted_any = voted.is_some();
    let labels = regions.make_whole(&shapes, voted.unwrap_or(labels))?;
    let (labels, mirrored) =
        if config.merge_mirrored { merge_mirrored_labels(&shapes, labels, config.k) } else { (labels, Vec::new()) };
    for merge in &mirrored {
        tracing::info!(into = merge.into, from = merge.from, share = merge.share, "mirror-image labels made one");
    }
    let mut result = CosegResult::from_labels(&config.name, category, shapes, labels, config.k, seed, started);
    result.mirrored = mirrored;
    result.epoch_losses = epoch_losses;
    result.stopped = stopped;
    result.restarts = restart_scores;
    result.restarts_voted = voted_any;
    result.init = options.init.as_ref().map(|l| l.url().to_string());
    result.classifier = classifier;
    Ok(result)
}

/// Per shape, each point's region among its mesh's `regions` valley-bounded regions
/// ([`crate::CosegConfig::regions`]), and the labels made whole over them: each point takes
/// its region's majority. On the COSEG chairs (session 32, bench/README.md) the label of a
/// part often stopped halfway along it (the upper half of a stool's legs labelled as its
/// seat): with 64 regions every one of six runs scored 0.01–0.02 lower, the truth itself
/// losing 0.013. The co-segmentation and the category model's labels (`coseg_model`) both
/// make their final labels whole through it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PointRegions {
    /// Per shape, per point; `None` where the preset asks for none (`regions = 0`).
    per_shape: Option<Vec<Vec<u32>>>,
}

impl PointRegions {
    /// Reads and cuts every shape's source mesh into `regions` regions (none for 0), a
    /// cloud's points each a region of their own. The co-segmentation reads them before its
    /// optimisation, so that a mesh that cannot be read stops the run before its work, not
    /// after.
    pub fn read(shapes: &[ShapeRecord], regions: usize) -> Result<Self, CosegError> {
        if regions == 0 {
            return Ok(Self { per_shape: None });
        }
        Self::read_cut(shapes, |mesh, adjacency| {
            coseg_geometry::oversegment(mesh, adjacency, &[regions]).swap_remove(0)
        })
    }

    /// Reads and cuts every shape's source mesh into the regions it has where merging them
    /// would first cost more than `max_cost` (`coseg_geometry::oversegment_to_cost`): as many
    /// regions as its valleys make, a cloud's points each a region of their own.
    pub fn read_to_cost(shapes: &[ShapeRecord], max_cost: f64) -> Result<Self, CosegError> {
        Self::read_cut(shapes, |mesh, adjacency| coseg_geometry::oversegment_to_cost(mesh, adjacency, max_cost))
    }

    fn read_cut(
        shapes: &[ShapeRecord],
        cut: impl Fn(&coseg_geometry::TriangleMesh, &coseg_geometry::FaceAdjacency) -> Vec<u32>,
    ) -> Result<Self, CosegError> {
        let each = shapes.iter().map(|shape| {
            let failed = |message: String| CosegError::Regions {
                shape: shape.shape_id.clone(),
                uri: shape.source_uri.clone(),
                message,
            };
            let geometry = coseg_ingest::read_source_geometry(&shape.source_uri).map_err(|e| failed(e.to_string()))?;
            let coseg_geometry::Shape::Mesh(mesh) = geometry else {
                return Ok((0..shape.points.len() as u32).collect());
            };
            let adjacency = coseg_geometry::FaceAdjacency::of(&mesh);
            let face_regions = coseg_geometry::whole_valley_free_pieces(&adjacency, &cut(&mesh, &adjacency));
            shape
                .source_index
                .iter()
                .map(|&f| {
                    face_regions.get(f as usize).copied().ok_or_else(|| {
                        failed(format!("a point on face {f}, the mesh has {} faces", face_regions.len()))
                    })
                })
                .collect()
        });
        Ok(Self { per_shape: Some(each.collect::<Result<Vec<Vec<u32>>, CosegError>>()?) })
    }

    /// Per shape (in the order read), each point's region; `None` for `regions = 0`.
    pub fn per_shape(&self) -> Option<&[Vec<u32>]> {
        self.per_shape.as_deref()
    }

    /// `labels` (per shape, in the order read, one per point) made whole: each point takes
    /// its region's majority, a tie the smaller label. Unchanged for `regions = 0`.
    pub fn make_whole(&self, shapes: &[ShapeRecord], labels: Vec<Vec<i32>>) -> Result<Vec<Vec<i32>>, CosegError> {
        let Some(regions) = &self.per_shape else { return Ok(labels) };
        if regions.len() != labels.len() {
            return Err(CosegError::Internal(format!(
                "labels of {} shapes, regions of {}",
                labels.len(),
                regions.len()
            )));
        }
        shapes
            .iter()
            .zip(labels)
            .zip(regions)
            .map(|((shape, labels), regions)| {
                // The store checks one face per point on reading, and the classifier labels
                // every point: a mismatch here is coseg's own.
                coseg_geometry::majority_per_region(&labels, regions)
                    .map_err(|message| CosegError::Internal(format!("shape '{}': {message}", shape.shape_id)))
            })
            .collect()
    }

    /// `labels` (per shape, in the order read) with each `disputed` point's label its
    /// region's undisputed majority (`coseg_geometry::settle_disputed`). Unchanged for
    /// `regions = 0`.
    pub fn settle(
        &self,
        shapes: &[ShapeRecord],
        labels: Vec<Vec<i32>>,
        disputed: &[Vec<bool>],
    ) -> Result<Vec<Vec<i32>>, CosegError> {
        let Some(regions) = &self.per_shape else { return Ok(labels) };
        if regions.len() != labels.len() || disputed.len() != labels.len() {
            return Err(CosegError::Internal(format!(
                "labels of {} shapes, regions of {}, disputes of {}",
                labels.len(),
                regions.len(),
                disputed.len()
            )));
        }
        shapes
            .iter()
            .zip(labels)
            .zip(regions.iter().zip(disputed))
            .map(|((shape, labels), (regions, disputed))| {
                coseg_geometry::settle_disputed(&labels, regions, disputed)
                    .map_err(|message| CosegError::Internal(format!("shape '{}': {message}", shape.shape_id)))
            })
            .collect()
    }
}

/// The co-segmentation loss of fixed labels of shapes of `dataset` (one label in 0..K per
/// sampled point, K the preset's): each shape's labels as one-hot proposals through the frozen
/// prior, recomposed and scored as the optimisation scores its classifier's maps, averaged
/// over the minibatches of fixed orders of the set. How the truth, a run's labels and other
/// labellings of one set compare under a prior; restarts are chosen by the same score.
pub fn labeling_loss(
    prior: &TrainedPrior,
    dataset: &Dataset,
    config: &CosegConfig,
    category: &str,
    labelled: &[(String, Vec<i32>)],
) -> Result<LabellingScore, CosegError> {
    with_labelled_set(prior, dataset, config, category, labelled, |set, labels| score_labels(set, &labels, config))
}

/// `body` of the set of the `labelled` shapes of `dataset` under the frozen `prior`, and of
/// their labels in the set's order (each checked to be in `0..config.k`): what scoring fixed
/// labels starts from.
pub(crate) fn with_labelled_set<T>(
    prior: &TrainedPrior,
    dataset: &Dataset,
    config: &CosegConfig,
    category: &str,
    labelled: &[(String, Vec<i32>)],
    body: impl FnOnce(&SetInputs<'_>, Vec<Vec<i32>>) -> Result<T, CosegError>,
) -> Result<T, CosegError> {
    let (shapes, labels) = labelled_shapes(dataset, prior, config, category, labelled)?;
    let pass = PriorPass::of(prior, &shapes, dataset)?;
    body(&pass.set(), labels)
}

/// The `labelled` shapes of `dataset`'s `category` as `prior` selects them, and their labels
/// in that order (each checked to be in `0..config.k`), before any prior computes anything.
fn labelled_shapes(
    dataset: &Dataset,
    prior: &TrainedPrior,
    config: &CosegConfig,
    category: &str,
    labelled: &[(String, Vec<i32>)],
) -> Result<(Vec<ShapeRecord>, Vec<Vec<i32>>), CosegError> {
    let ids: Vec<String> = labelled.iter().map(|(id, _)| id.clone()).collect();
    let (_, shapes) = select_shapes(dataset, prior, category, &ids)?;
    let labels = labels_in_set_order(&shapes, labelled, config.k)?;
    Ok((shapes, labels))
}

/// A category's labels after [`merge_labels`], shape by shape, and the merges made.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedLabels {
    pub labels: Vec<(String, Vec<i32>)>,
    pub merges: Vec<LabelMerge>,
}

/// Two labels of a category made one by [`merge_labels`]: `from`'s points are `into`'s now.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, serde::Deserialize)]
pub struct LabelMerge {
    pub into: usize,
    pub from: usize,
    /// The share of the category's points no refined part claims, before and after (the mean
    /// over the priors).
    pub unclaimed_before: f64,
    pub unclaimed_after: f64,
}

/// "label F into I", as the job's output, `benchmark.md` and the report name a merge.
impl std::fmt::Display for LabelMerge {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "label {} into {}", self.from, self.into)
    }
}

/// K is an upper bound, and a co-segmentation given more labels than a category has parts
/// spends them on pieces of a part (the Labeled PSB airplanes at K = 5: every airplane in
/// five parts, its body in two). A prior tells: each label's points, as a one-hot map, go
/// through it, and where two labels are halves of one part it gives neither half back whole,
/// leaving points no refined part claims, while it gives their union back. One prior's verdict
/// is noisy where it describes the category poorly (the COSEG tele-aliens' priors, trained on
/// cuts of their meshes, each chose another pair, and merging each run by its own prior cost
/// the aliens' vote 0.08), so `priors` are several, trained independently (a vote's seeds),
/// and two labels are merged only where every one of them leaves fewer points unclaimed with
/// the two as one: of those pairs, the one of the lowest mean share; again from there, while
/// more than two labels remain (`from` keeps its number, unused). Nothing is set per category.
/// On the sets measured (bench/README.md, "Labels the priors say are one part (session 29)")
/// it merged the Labeled PSB airplanes' two body labels and nothing elsewhere. `labelled` is
/// the category's labels in `0..config.k`; the result is in the dataset's shape order.
pub fn merge_labels(
    priors: &[&TrainedPrior],
    dataset: &Dataset,
    config: &CosegConfig,
    category: &str,
    labelled: &[(String, Vec<i32>)],
) -> Result<MergedLabels, CosegError> {
    let Some(first) = priors.first() else {
        return Err(CosegError::Internal("merge_labels needs a prior".into()));
    };
    let (shapes, labels) = labelled_shapes(dataset, first, config, category, labelled)?;
    let mut passes = Vec::with_capacity(priors.len());
    for prior in priors {
        served_category(dataset, prior, category)?;
        passes.push(PriorPass::of(prior, &shapes, dataset)?);
    }
    let sets: Vec<SetInputs<'_>> = passes.iter().map(PriorPass::set).collect();
    let (labels, merges) = merged_while_fewer_unclaimed(labels, |l| {
        sets.iter().map(|set| unclaimed_share(set, l, config)).collect::<Result<Vec<f64>, _>>()
    })?;
    Ok(MergedLabels { labels: shapes.iter().map(|s| s.shape_id.clone()).zip(labels).collect(), merges })
}

/// [`merge_labels`]' search, `unclaimed` the share of points a labelling leaves unclaimed
/// under each prior: of the pairs whose merge lowers every prior's share, the one of the
/// lowest mean, while more than two labels remain.
fn merged_while_fewer_unclaimed(
    mut labels: Vec<Vec<i32>>,
    mut unclaimed: impl FnMut(&[Vec<i32>]) -> Result<Vec<f64>, CosegError>,
) -> Result<(Vec<Vec<i32>>, Vec<LabelMerge>), CosegError> {
    let mean = |shares: &[f64]| shares.iter().sum::<f64>() / shares.len().max(1) as f64;
    let mut merges = Vec::new();
    let mut current = unclaimed(&labels)?;
    loop {
        let mut used: Vec<i32> = labels.iter().flatten().copied().collect();
        used.sort_unstable();
        used.dedup();
        if used.len() <= 2 {
            break;
        }
        // (every prior's share, into, from, the labels merged)
        type Candidate = (Vec<f64>, i32, i32, Vec<Vec<i32>>);
        let mut best: Option<Candidate> = None;
        for (i, &into) in used.iter().enumerate() {
            for &from in &used[i + 1..] {
                let merged: Vec<Vec<i32>> =
                    labels.iter().map(|row| row.iter().map(|&l| if l == from { into } else { l }).collect()).collect();
                let shares = unclaimed(&merged)?;
                let every_prior_lower =
                    shares.len() == current.len() && shares.iter().zip(&current).all(|(s, c)| s < c);
                if every_prior_lower && best.as_ref().is_none_or(|(b, ..)| mean(&shares) < mean(b)) {
                    best = Some((shares, into, from, merged));
                }
            }
        }
        let Some((shares, into, from, merged)) = best else { break };
        merges.push(LabelMerge {
            into: into as usize,
            from: from as usize,
            unclaimed_before: mean(&current),
            unclaimed_after: mean(&shares),
        });
        labels = merged;
        current = shares;
    }
    Ok((labels, merges))
}

/// The share of the set's points that no refined part claims when its shapes carry `labels`
/// (one-hot maps through the frozen prior): each shape's own, so one pass in the set's order,
/// weighted by shapes.
fn unclaimed_share(set: &SetInputs<'_>, labels: &[Vec<i32>], config: &CosegConfig) -> Result<f64, CosegError> {
    let order: Vec<usize> = (0..set.shapes.len()).collect();
    let mut sum = 0.0;
    for chunk in minibatches(&order, config.schedule.minibatch.max(2)) {
        let (_, out) = set.score_fixed(labels, &chunk, config);
        sum += out.unclaimed.sum(Kind::Double).double_value(&[]);
    }
    Ok(sum / set.shapes.len().max(1) as f64)
}

/// The restarts' labellings as one, in the first's (the lowest loss's) label space
/// (`coseg_stitch::ensemble::vote`). They label one set, so a mismatch is a bug here. By the
/// majority, as measured in session 14: Dawid and Skene's estimate was measured on votes of
/// whole runs (bench/README.md), not of restarts.
fn vote(labellings: &[&[Vec<i32>]], k: usize) -> Result<Vec<Vec<i32>>, CosegError> {
    coseg_stitch::ensemble::vote(labellings, k, coseg_stitch::ensemble::VoteMethod::Majority)
        .map_err(|e| CosegError::Internal(format!("voting the restarts: {e}")))
}

/// Restart `r`'s seed: the preset's for the first, so one restart is the run it always was.
fn restart_seed(seed: u64, restart: usize) -> u64 {
    if restart == 0 { seed } else { derive_seed(seed, &format!("restart-{restart}")) }
}

/// What a frozen prior computes of a set's shapes before anything is scored: their grouping
/// plans, their whole-shape features and, for a prior whose MSG encoder sees the points
/// alone, their MSG features. The co-segmentation, scoring fixed labels and the merge of
/// labels start from it.
pub(crate) struct PriorPass<'a> {
    prior: &'a TrainedPrior,
    shapes: &'a [ShapeRecord],
    plans: Vec<GroupingPlan>,
    shape_features: Vec<Tensor>,
    msg_features: Option<Vec<Tensor>>,
}

impl<'a> PriorPass<'a> {
    pub(crate) fn of(
        prior: &'a TrainedPrior,
        shapes: &'a [ShapeRecord],
        dataset: &Dataset,
    ) -> Result<Self, CosegError> {
        let plans = plans(shapes, prior, dataset)?;
        let shape_features = prior_shape_features(prior, shapes, &plans)?;
        let msg_features = prior_msg_features(prior, shapes, &plans)?;
        Ok(Self { prior, shapes, plans, shape_features, msg_features })
    }

    /// The set of the pass's shapes under its frozen prior.
    pub(crate) fn set(&self) -> SetInputs<'_> {
        SetInputs {
            shapes: self.shapes,
            plans: &self.plans,
            frozen: FrozenPrior {
                network: &self.prior.network,
                shape_features: &self.shape_features,
                msg_features: self.msg_features.as_deref(),
            },
        }
    }
}

/// A set being co-segmented: its shapes, their grouping plans, and the frozen prior with the
/// shapes' whole-shape features.
pub(crate) struct SetInputs<'a> {
    pub(crate) shapes: &'a [ShapeRecord],
    pub(crate) plans: &'a [GroupingPlan],
    pub(crate) frozen: FrozenPrior<'a>,
}

impl SetInputs<'_> {
    fn device(&self) -> coseg_nn::tch::Device {
        self.frozen.shape_features.first().map_or(coseg_nn::tch::Device::Cpu, Tensor::device)
    }

    /// The plans of the shapes `chunk` (indices into the set).
    fn batch(&self, chunk: &[usize]) -> PlanBatch {
        PlanBatch::for_shapes(self.shapes, self.plans, chunk, self.device())
    }

    /// The points of the shapes `chunk` (`[B, 3, N]`).
    fn points(&self, chunk: &[usize]) -> Tensor {
        PlanBatch::points_of(self.shapes, chunk, self.device())
    }

    /// The labels of the shapes `chunk` (`[B, N]`) and as one-hot maps (`[B, K, N]`): fixed
    /// labels as proposals, as the prior refines a classifier's.
    fn one_hot(&self, labels: &[Vec<i32>], chunk: &[usize], k: usize) -> (Tensor, Tensor) {
        let flat: Vec<i64> = chunk.iter().flat_map(|&s| labels[s].iter().map(|&l| i64::from(l))).collect();
        let given = Tensor::from_slice(&flat).view([chunk.len() as i64, -1]).to_device(self.device());
        let one_hot = given.one_hot(k as i64).permute([0, 2, 1]).to_kind(Kind::Float);
        (given, one_hot)
    }

    /// Fixed `labels` of the shapes `chunk` as one-hot proposals through the frozen prior,
    /// recomposed and scored (no gradients): the given labels (`[B, N]`) and the pass.
    pub(crate) fn score_fixed(&self, labels: &[Vec<i32>], chunk: &[usize], config: &CosegConfig) -> (Tensor, Forward) {
        let (given, one_hot) = self.one_hot(labels, chunk, config.k);
        let out = coseg_nn::tch::no_grad(|| {
            refine_and_score(
                &self.frozen,
                &one_hot,
                &self.points(chunk),
                &|| self.repeated(chunk, config.k),
                chunk,
                config,
            )
        });
        (given, out)
    }

    /// The plans of the shapes `chunk` with every shape repeated `k` times (rows `b·K + k`):
    /// what the frozen prior refines the K maps of a minibatch in.
    fn repeated(&self, chunk: &[usize], k: usize) -> PlanBatch {
        let rows: Vec<usize> = chunk.iter().flat_map(|&s| std::iter::repeat_n(s, k)).collect();
        self.batch(&rows)
    }
}

/// What one optimisation from one seed gives.
struct Attempt {
    labels: Vec<Vec<i32>>,
    epoch_losses: Vec<LossTerms>,
    stopped: Option<String>,
    /// The trained classifier (libtorch's tensor archive).
    classifier: Vec<u8>,
}

/// The set's minibatches in `order`: a lone last shape says nothing about consistency, so it
/// joins the one before.
fn minibatches(order: &[usize], minibatch: usize) -> Vec<Vec<usize>> {
    let mut chunks: Vec<Vec<usize>> = order.chunks(minibatch.max(1)).map(<[usize]>::to_vec).collect();
    if chunks.len() > 1 && chunks.last().is_some_and(|c| c.len() < 2) {
        let last = chunks.pop().unwrap_or_default();
        if let Some(prev) = chunks.last_mut() {
            prev.extend(last);
        }
    }
    chunks
}

/// Orders of the set whose minibatches score a labelling: the group loss of a minibatch
/// depends on which shapes it holds, so a score averages several.
const SCORING_ORDERS: usize = 4;

/// The minibatches of each of the [`SCORING_ORDERS`] fixed orders of a set of `shapes`
/// that fixed labels are scored over (the preset's minibatch size, at least 2).
pub(crate) fn scoring_passes(shapes: usize, config: &CosegConfig) -> Vec<Vec<Vec<usize>>> {
    let minibatch = config.schedule.minibatch.min(shapes).max(2);
    (0..SCORING_ORDERS)
        .map(|pass| minibatches(&epoch_order(config.schedule.seed, "scoring", pass, shapes), minibatch))
        .collect()
}

/// The co-segmentation loss of fixed labels (0..K per point): each shape's labels as one-hot
/// proposals through the frozen prior, recomposed and scored as the optimisation scores its
/// classifier's maps, averaged over the minibatches of [`SCORING_ORDERS`] fixed orders of the
/// set (the same for every labelling of it, so two labellings' scores compare). No ground
/// truth is involved: it is what restarts are chosen by, and what tells whether a wrong
/// labelling is the search's fault (the truth scores lower) or the objective's.
fn score_labels(set: &SetInputs<'_>, labels: &[Vec<i32>], config: &CosegConfig) -> Result<LabellingScore, CosegError> {
    let (mut sum, mut count) = (LossTerms::ZERO, 0usize);
    let (mut kept, mut points) = (0usize, 0usize);
    for (pass, chunks) in scoring_passes(set.shapes.len(), config).into_iter().enumerate() {
        for chunk in chunks {
            let (given, out) = set.score_fixed(labels, &chunk, config);
            sum = sum.plus(&out.terms);
            count += 1;
            // What the prior gives back of the labels, labelled as final labels are: each
            // shape is in exactly one minibatch of a pass, and the frozen prior labels every
            // shape alone, so the first pass counts each once.
            if pass == 0 {
                kept += out.parts.argmax(1, false).eq_tensor(&given).sum(Kind::Int64).int64_value(&[]) as usize;
                points += given.numel();
            }
        }
    }
    Ok(LabellingScore { loss: sum.scaled(1.0 / count.max(1) as f64), kept: kept as f64 / points.max(1) as f64 })
}

/// One optimisation of a fresh (or `options.init`'s) classifier with `config`'s seed, and its
/// final labels in 0..K.
fn optimise(
    prior: &TrainedPrior,
    set: &SetInputs<'_>,
    config: &CosegConfig,
    options: &CosegOptions,
    epochs: usize,
    on_event: &mut dyn FnMut(&CosegEvent),
) -> Result<Attempt, CosegError> {
    let (shapes, plans, frozen, shape_features) = (set.shapes, set.plans, &set.frozen, set.frozen.shape_features);
    let device = prior.vs.device();
    let seed = config.schedule.seed;
    let vs = nn::VarStore::new(device);
    let classifier = PartClassifier::new(&vs.root(), &prior.config, config);
    seeded_init(&vs, seed);
    if let Some(init) = &options.init {
        load_classifier(&vs, init)?;
    }
    let mut adam = Adam::new(&vs, options.learning_rate.unwrap_or(config.schedule.learning_rate));
    let k = config.k;
    let minibatch = config.schedule.minibatch.min(shapes.len());

    let start = if options.init.is_some() {
        None
    } else if !options.start_labels.is_empty() {
        let steps_per_epoch = shapes.len().div_ceil(minibatch.max(1));
        let fit_epochs = config.schedule.kmeans_init_epochs.max(START_FIT_STEPS.div_ceil(steps_per_epoch));
        Some((labels_in_set_order(shapes, &options.start_labels, config.k)?, fit_epochs))
    } else if config.schedule.kmeans_init_epochs > 0 {
        Some((crate::kmeans::set_kmeans(shape_features, config.k, seed)?, config.schedule.kmeans_init_epochs))
    } else {
        None
    };
    let fitted = start.is_some();
    if let Some((targets, fit_epochs)) = &start {
        fit_to_labels(&classifier, &mut adam, set, targets, *fit_epochs, config)?;
    }
    let mut epoch_losses = Vec::with_capacity(epochs);
    let mut last_good = snapshot(&vs);
    let mut stopped = None;
    'epochs: for epoch in 0..epochs {
        let order = epoch_order(seed, "coseg-epoch", epoch, shapes.len());
        let chunks = minibatches(&order, minibatch);
        let mut sums: Option<LossTerms> = None;
        for (step, chunk) in chunks.iter().enumerate() {
            let batch = set.batch(chunk);
            let out = forward(&classifier, frozen, &batch, &|| set.repeated(chunk, k), chunk, config, true)?;
            if !out.terms.total.is_finite() {
                restore(&vs, &last_good);
                stopped = Some(format!(
                    "the loss became {} at epoch {} step {}; labels are from the last good step",
                    out.terms.total,
                    epoch + 1,
                    step + 1
                ));
                tracing::error!(epoch, step, "co-segmentation loss is not finite; stopping");
                break 'epochs;
            }
            last_good = snapshot(&vs);
            adam.zero_grad();
            out.loss.backward();
            adam.step();
            on_event(&CosegEvent::Step { epoch, step, terms: out.terms });
            sums = Some(sums.map_or(out.terms, |s| s.plus(&out.terms)));
        }
        if let Some(s) = sums {
            let mean = s.scaled(1.0 / chunks.len() as f64);
            tracing::info!(
                epoch,
                loss = mean.total,
                max_rank = mean.max_rank,
                min_pair_rank = mean.min_pair_rank,
                "co-segmentation epoch"
            );
            epoch_losses.push(mean);
        }
    }

    // Only weights that moved here have stale statistics: a classifier taken as it is from
    // another set (`init`, no epochs) keeps that set's, and so labels as it did there.
    if fitted || !epoch_losses.is_empty() {
        recalibrate_batch_norm(&vs, &classifier, shapes, plans, minibatch.max(2), device)?;
    }
    // Final labels: the argmax of the recomposed part maps (or of the proposals), in eval mode.
    let mut labels: Vec<Vec<i32>> = Vec::with_capacity(shapes.len());
    let all: Vec<usize> = (0..shapes.len()).collect();
    for chunk in all.chunks(minibatch.max(2)) {
        let batch = set.batch(chunk);
        let repeated = || set.repeated(chunk, k);
        let parts = coseg_nn::tch::no_grad(|| match config.labels {
            LabelSource::Refined => {
                forward(&classifier, frozen, &batch, &repeated, chunk, config, false).map(|f| f.parts.argmax(1, false))
            }
            LabelSource::Proposals => classifier.forward_t(&batch, false).map(|p| p.argmax(1, false)),
        })?;
        let flat: Vec<i64> = Vec::<i64>::try_from(parts.to_kind(Kind::Int64).flatten(0, -1))?;
        let n = batch.points as usize;
        labels.extend(flat.chunks(n).map(|row| row.iter().map(|&l| l as i32).collect::<Vec<i32>>()));
    }
    let mut weights = Vec::new();
    vs.save_to_stream(&mut weights)?;
    Ok(Attempt { labels, epoch_losses, stopped, classifier: weights })
}

/// Copies the classifier of the finished result at `init` into `vs`. Every variable must be
/// there with this run's shape: a classifier of another K or another prior preset is refused,
/// not half-loaded.
fn load_classifier(vs: &nn::VarStore, init: &Location) -> Result<(), CosegError> {
    let file = init.child(CLASSIFIER_FILE).url().to_string();
    let refuse = |message: String| CosegError::Init { file: file.clone(), message };
    let bytes = init.get(CLASSIFIER_FILE)?.ok_or_else(|| refuse("no trained classifier there".into()))?;
    coseg_nn::load_archive_exact(vs, &bytes).map_err(|mismatch| match mismatch {
        WeightMismatch::Torch(e) => CosegError::Torch(e),
        WeightMismatch::NotAnArchive(e) => refuse(format!("not a classifier archive: {e}")),
        WeightMismatch::Missing { .. } | WeightMismatch::Extra { .. } => {
            refuse(format!("{mismatch}: made with another prior preset"))
        }
        WeightMismatch::Shape { .. } => refuse(format!("{mismatch} (another K or prior preset)")),
    })
}

impl CosegResult {
    /// A result from raw labels in 0..k: empty labels dropped, the rest renumbered and counted.
    pub(crate) fn from_labels(
        method: &str,
        category: String,
        shapes: Vec<ShapeRecord>,
        mut labels: Vec<Vec<i32>>,
        k: usize,
        seed: u64,
        started: Instant,
    ) -> Self {
        let (label_stats, parts_per_shape) = compact(&mut labels, k);
        Self {
            method: method.to_string(),
            category,
            shape_ids: shapes.iter().map(|s| s.shape_id.clone()).collect(),
            shapes,
            labels,
            label_stats,
            parts_per_shape,
            epoch_losses: Vec::new(),
            k,
            seed,
            seconds: started.elapsed().as_secs_f64(),
            stopped: None,
            init: None,
            restarts: Vec::new(),
            restarts_voted: false,
            mirrored: Vec::new(),
            classifier: Vec::new(),
        }
    }
}

/// Writes a result under `out`: the shapes and their `predicted` segmentations as a dataset,
/// `cosegment.json` (per-label statistics, part counts, loss curve, provenance) and a
/// coloured PLY per shape under `ply/`.
pub fn write_result(result: &CosegResult, out: &Location, provenance: &serde_json::Value) -> Result<(), CosegError> {
    let mut writer = DatasetWriter::create(out)?;
    for (shape, labels) in result.shapes.iter().zip(&result.labels) {
        writer.add_shape(shape.clone())?;
        writer.add_segmentation(SegmentationRecord {
            category: shape.category.clone(),
            shape_id: shape.shape_id.clone(),
            segmentation_id: result.method.clone(),
            kind: SegmentationKind::Predicted,
            point_labels: labels.clone(),
            element_labels: None,
            label_names: None,
            provenance: Some(provenance.to_string()),
        })?;
    }
    let manifest = Manifest { produced_by: provenance.clone(), ..Manifest::default() };
    writer.commit(manifest)?;
    if !result.classifier.is_empty() {
        out.put(CLASSIFIER_FILE, result.classifier.clone().into())?;
    }
    let category_key = coseg_store::CategoryKey::of(&result.category);
    for (shape, labels) in result.shapes.iter().zip(&result.labels) {
        let ply = coseg_ingest::formats::ply::coloured_points_ply(&shape.points, labels);
        out.put(&format!("ply/{category_key}/{}.ply", shape.shape_id), ply.into_bytes().into())?;
    }
    // Written last: its presence says the whole result is there (jobs skip such batches).
    let summary = BatchResultFile {
        layout_version: coseg_store::RunLayout::VERSION,
        result: result.clone(),
        provenance: provenance.clone(),
    };
    let text = serde_json::to_vec_pretty(&summary).map_err(|e| CosegError::Output { message: e.to_string() })?;
    out.put(coseg_store::RunLayout::BATCH_RESULT, text.into())?;
    Ok(())
}

/// `cosegment.json`, written last into a co-segmentation's folder: the result's record (its
/// labels are the folder's dataset) and how it was produced.
#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub struct BatchResultFile {
    #[serde(default)]
    pub layout_version: u32,
    pub result: CosegResult,
    pub provenance: serde_json::Value,
}

impl BatchResultFile {
    /// The record under `at`; `None` while the co-segmentation has not finished.
    pub fn read(at: &Location) -> Result<Option<Self>, CosegError> {
        Ok(coseg_store::RunLayout::read_json(at, coseg_store::RunLayout::BATCH_RESULT)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The search merges the pair whose merge leaves the fewest points unclaimed under every
    /// prior, again from there, and stops when no merge lowers every share or two labels are
    /// left.
    #[test]
    fn labels_are_merged_while_a_merge_leaves_fewer_points_unclaimed() {
        let has = |labels: &[Vec<i32>], l: i32| labels.iter().flatten().any(|&x| x == l);
        // Labels 1 and 2 are halves of one part, 0 and 3 two parts: only 2 → 1 helps.
        let halves = |labels: &[Vec<i32>]| -> Result<Vec<f64>, CosegError> {
            let together = !has(labels, 2) && labels[1][1] == 1 && has(labels, 0) && has(labels, 3);
            let as_given = has(labels, 0) && has(labels, 1) && has(labels, 2) && has(labels, 3);
            Ok(vec![if together {
                0.05
            } else if as_given {
                0.10
            } else {
                0.20
            }])
        };
        let start = vec![vec![0, 1, 2, 3], vec![0, 2, 2, 3]];
        let (labels, merges) = merged_while_fewer_unclaimed(start.clone(), halves).unwrap();
        assert_eq!(labels, vec![vec![0, 1, 1, 3], vec![0, 1, 1, 3]]);
        assert_eq!(merges, vec![LabelMerge { into: 1, from: 2, unclaimed_before: 0.10, unclaimed_after: 0.05 }]);
        // Every merge helps: down to two labels, no further.
        let fewer = |labels: &[Vec<i32>]| -> Result<Vec<f64>, CosegError> {
            Ok(vec![labels.iter().flatten().copied().collect::<std::collections::BTreeSet<_>>().len() as f64])
        };
        let (labels, merges) = merged_while_fewer_unclaimed(start.clone(), fewer).unwrap();
        assert_eq!(merges.len(), 2, "{merges:?}");
        assert_eq!(labels.iter().flatten().copied().collect::<std::collections::BTreeSet<_>>().len(), 2);
        // No merge helps: nothing changes.
        let (labels, merges) = merged_while_fewer_unclaimed(start.clone(), |_| Ok(vec![0.1])).unwrap();
        assert_eq!((labels, merges), (start.clone(), Vec::new()));
        // Two priors: the halves' merge lowers one prior's share and not the other's, so
        // nothing is merged; where both agree, it is.
        let split = |agree: bool| {
            move |labels: &[Vec<i32>]| -> Result<Vec<f64>, CosegError> {
                let one = halves(labels)?[0];
                Ok(vec![one, if agree { one } else { 0.10 }])
            }
        };
        assert!(merged_while_fewer_unclaimed(start.clone(), split(false)).unwrap().1.is_empty());
        assert_eq!(merged_while_fewer_unclaimed(start, split(true)).unwrap().1.len(), 1);
    }

    /// A few shapes of random points, with their grouping plans for the tiny prior preset.
    fn tiny_set() -> (coseg_prior::PriorConfig, Vec<ShapeRecord>, Vec<GroupingPlan>) {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let prior = coseg_prior::PriorConfig::from_file(&root.join("crates/prior/tests/fixtures/prior-tiny.toml"))
            .expect("tiny prior preset");
        let mut rng = SeededRng::new(3);
        let shapes: Vec<ShapeRecord> = (0..4)
            .map(|i| {
                let mut shape = ShapeRecord::example("chair", &i.to_string());
                shape.points = (0..prior.points).map(|_| [0, 1, 2].map(|_| rng.range_f64(-1.0, 1.0) as f32)).collect();
                shape.source_index = (0..prior.points as u32).collect();
                shape
            })
            .collect();
        let plans = shapes.iter().map(|s| GroupingPlan::compute(&s.points, &prior).expect("plan")).collect();
        (prior, shapes, plans)
    }

    #[test]
    fn recalibrated_batch_norm_labels_in_eval_mode_as_training_mode_does() {
        let (prior, shapes, plans) = tiny_set();
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let config = CosegConfig::from_file(&root.join("configs/coseg-fast.toml")).unwrap();
        let vs = nn::VarStore::new(coseg_nn::tch::Device::Cpu);
        let classifier = PartClassifier::new(&vs.root(), &prior, &config);
        seeded_init(&vs, 0);
        // Weights moved after the running statistics were last updated, as at the end of an
        // optimisation: scale every weight, no forward pass since.
        coseg_nn::tch::no_grad(|| {
            for (name, mut t) in vs.variables() {
                if name.ends_with("weight") {
                    let _ = t.g_mul_scalar_(3.0);
                }
            }
        });
        let all: Vec<usize> = (0..shapes.len()).collect();
        let batch = PlanBatch::for_shapes(&shapes, &plans, &all, coseg_nn::tch::Device::Cpu);
        let gap = |classifier: &PartClassifier| {
            let train = coseg_nn::tch::no_grad(|| classifier.forward_t(&batch, true)).unwrap();
            let eval = coseg_nn::tch::no_grad(|| classifier.forward_t(&batch, false)).unwrap();
            (train - eval).abs().max().double_value(&[])
        };
        let stale = gap(&classifier);
        recalibrate_batch_norm(&vs, &classifier, &shapes, &plans, shapes.len(), coseg_nn::tch::Device::Cpu).unwrap();
        let fresh = gap(&classifier);
        assert!(stale > 0.1, "stale statistics change the output: {stale}");
        assert!(fresh < stale / 100.0, "recalibrated: {fresh} against {stale}");
    }

    #[test]
    fn the_set_kmeans_is_one_label_space_for_every_shape() {
        // Two shapes whose points point in the same two directions (one scaled): the
        // clustering of normalised features labels both alike, with two labels.
        let a = Tensor::from_slice(&[1.0f32, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]).view([2, 4]);
        let b = &a * 5.0;
        let labels = crate::kmeans::set_kmeans(&[a, b], 2, 0).unwrap();
        assert_eq!(labels[0], labels[1]);
        assert_eq!(labels[0][0], labels[0][1]);
        assert_ne!(labels[0][0], labels[0][2]);
    }

    #[test]
    fn empty_labels_are_dropped_and_the_rest_renumbered() {
        let mut labels = vec![vec![0, 2, 2, 0], vec![2, 2, 2, 2]];
        let (stats, parts) = compact(&mut labels, 4);
        assert_eq!(labels, vec![vec![0, 1, 1, 0], vec![1, 1, 1, 1]]);
        assert_eq!(
            stats,
            vec![LabelStat { label: 0, points: 2, shapes: 1 }, LabelStat { label: 1, points: 6, shapes: 2 }]
        );
        assert_eq!(parts, vec![2, 1]);
    }

    #[test]
    fn the_vote_of_permuted_labellings_is_the_first_and_two_outvote_one() {
        let first = vec![vec![0, 0, 1, 1, 2, 2], vec![2, 1, 0, 0, 1, 2]];
        let permuted = |p: [i32; 3]| -> Vec<Vec<i32>> {
            first.iter().map(|s| s.iter().map(|&l| p[l as usize]).collect()).collect()
        };
        let (a, b) = (permuted([2, 0, 1]), permuted([1, 2, 0]));
        assert_eq!(vote(&[&first, &a, &b], 3).unwrap(), first);
        // Two labellings that move one point outvote the first there.
        let (mut a, mut b) = (a, b);
        a[0][0] = 0; // first's label 1 under [2, 0, 1]
        b[0][0] = 2; // first's label 1 under [1, 2, 0]
        let mut want = first.clone();
        want[0][0] = 1;
        assert_eq!(vote(&[&first, &a, &b], 3).unwrap(), want);
    }

    /// Two boxes side by side, one mesh of two components: at 2 regions each box is one.
    /// Points on each box with mixed labels come out with their box's majority; with
    /// `regions = 0` as given; and a mesh that cannot be read is an error naming it.
    #[test]
    fn labels_are_made_whole_over_each_regions_points() {
        let dir = tempfile::tempdir().unwrap();
        let off = dir.path().join("boxes.off");
        let mut text = String::from("OFF\n16 12 0\n");
        for x0 in [0.0f32, 3.0] {
            for i in 0..8 {
                let (x, y, z) = (x0 + (i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32);
                text.push_str(&format!("{x} {y} {z}\n"));
            }
        }
        for base in [0, 8] {
            for q in [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]] {
                text.push_str(&format!("4 {} {} {} {}\n", q[0] + base, q[1] + base, q[2] + base, q[3] + base));
            }
        }
        std::fs::write(&off, text).unwrap();
        let shape = ShapeRecord {
            source_uri: off.display().to_string(),
            source_element: "face".into(),
            element_count: 12,
            // Faces 0–5 are the first box, 6–11 the second.
            source_index: vec![0, 3, 5, 5, 6, 7, 11],
            points: vec![[0.0; 3]; 7],
            ..ShapeRecord::example("boxes", "a")
        };
        let labels = vec![vec![1, 2, 1, 1, 0, 2, 2]];
        let one = std::slice::from_ref(&shape);
        let regions = PointRegions::read(one, 2).unwrap();
        assert_eq!(regions.per_shape(), Some(&[vec![0, 0, 0, 0, 1, 1, 1]][..]));
        assert_eq!(regions.make_whole(one, labels.clone()).unwrap(), vec![vec![1, 1, 1, 1, 2, 2, 2]]);
        let none = PointRegions::read(one, 0).unwrap();
        assert_eq!(none.per_shape(), None);
        assert_eq!(none.make_whole(one, labels.clone()).unwrap(), labels);
        let missing = ShapeRecord { source_uri: dir.path().join("gone.off").display().to_string(), ..shape };
        let error = PointRegions::read(&[missing], 2).unwrap_err().to_string();
        assert!(error.contains("gone.off") && error.contains("regions = 0"), "{error}");
    }
}
