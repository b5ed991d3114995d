//! Scoring a predicted dataset against a ground-truth dataset, shape by shape, then per
//! category: `1 − RI` on sampled points or on the source's faces, and, where the truth is
//! consistent across shapes, the category-wide accuracy and mIoU.
use std::collections::{BTreeMap, BTreeSet, HashMap};

use coseg_store::{Dataset, SegmentationKind, SegmentationRecord, ShapeRecord};
use serde::Serialize;

use crate::mapping::{LabelMapping, PartIou, PooledCounts};
use crate::transfer::{element_labels, element_weights};
use crate::{Contingency, EvalError};

/// What the labels are compared on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Elements {
    /// The sampled points both datasets label.
    #[default]
    Points,
    /// The source's elements after carrying the point labels back (mesh faces, or every
    /// point of an original cloud): the COSEG and PSB protocol.
    Faces,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvalOptions {
    /// The predicted segmentation to score, when shapes have several.
    pub segmentation: Option<String>,
    pub elements: Elements,
    /// Weight faces by their area (only with `Elements::Faces`).
    pub area_weighted: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeScore {
    pub shape_id: String,
    /// `1 − RI`, averaged over the shape's truths where it has several (PSB).
    pub ri_error: f64,
    /// Elements scored (points or faces).
    pub points: usize,
    /// Truth segmentations averaged over.
    pub truths: usize,
    /// Distinct predicted labels on the shape.
    pub parts: usize,
}

/// Accuracy and mIoU under the many-to-one majority vote (BAE-NET, DAE-Net).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MajorityScore {
    pub accuracy: f64,
    pub miou: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CategoryScore {
    /// Mean `1 − RI` over the evaluated shapes.
    pub ri_error: f64,
    /// Mean Rand Index (`1 − ri_error`).
    pub ri: f64,
    pub elements: Elements,
    pub area_weighted: bool,
    /// `ground-truth` (one consistent labelling per shape) or `psb-humans` (every human
    /// segmentation of a mesh, averaged per mesh, then over meshes: the PSB protocol).
    pub protocol: String,
    /// Fraction of the elements right under one label map for the whole category (Hungarian
    /// against the ground truth): 1 only when labels are consistent across shapes. Absent
    /// against human segmentations, which are not consistent.
    pub accuracy: Option<f64>,
    /// Mean over the true parts of their IoU under that map.
    pub miou: Option<f64>,
    pub per_part: Vec<PartIou>,
    pub majority: Option<MajorityScore>,
    /// Distinct predicted labels over the category, and their mean count per shape.
    pub labels_used: usize,
    pub parts_per_shape: f64,
    /// Shapes evaluated.
    pub shapes: usize,
    /// Ground-truth shapes of the category.
    pub truth_shapes: usize,
    /// Ground-truth shapes without a prediction: reported, not averaged away.
    pub missing: Vec<String>,
    pub per_shape: Vec<ShapeScore>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalReport {
    pub categories: BTreeMap<String, CategoryScore>,
}

/// The segmentations of `kind` per shape (only the one named `id`, where given).
fn by_shape(
    data: &Dataset,
    category: &str,
    kind: SegmentationKind,
    id: Option<&str>,
) -> Result<BTreeMap<String, Vec<SegmentationRecord>>, EvalError> {
    let mut out: BTreeMap<String, Vec<SegmentationRecord>> = BTreeMap::new();
    for s in data.read_segmentations(category)? {
        if s.kind == kind && id.is_none_or(|id| s.segmentation_id == id) {
            out.entry(s.shape_id.clone()).or_default().push(s);
        }
    }
    Ok(out)
}

/// Exactly one segmentation per shape, or an error naming the shape that has several.
fn one_per_shape(
    data: &Dataset,
    kind: SegmentationKind,
    segs: BTreeMap<String, Vec<SegmentationRecord>>,
) -> Result<BTreeMap<String, SegmentationRecord>, EvalError> {
    segs.into_iter()
        .map(|(shape, mut list)| {
            if list.len() > 1 {
                return Err(EvalError::Ambiguous {
                    data: data.location().url().to_string(),
                    shape,
                    count: list.len(),
                    kind: kind.as_str().to_string(),
                });
            }
            Ok((shape, list.remove(0)))
        })
        .collect()
}

/// Ground truth named per part (Labeled PSB numbers a mesh's parts in the order its file
/// lists them, so `2` is the back of one chair and the arms of the next): every shape's
/// labels are renumbered into one category-wide order of names. Returns the names.
fn consistent_by_name(truths: &mut BTreeMap<String, Vec<SegmentationRecord>>) -> BTreeMap<i32, String> {
    let all_named = truths.values().flatten().all(|s| s.label_names.is_some());
    if !all_named || truths.is_empty() {
        return BTreeMap::new();
    }
    let names: BTreeSet<String> =
        truths.values().flatten().flat_map(|s| s.label_names.iter().flatten().cloned()).collect();
    let order: Vec<String> = names.into_iter().collect();
    for seg in truths.values_mut().flatten() {
        let Some(local) = seg.label_names.clone() else { continue };
        let to_category = |l: i32| -> i32 {
            usize::try_from(l)
                .ok()
                .and_then(|l| local.get(l))
                .and_then(|name| order.iter().position(|n| n == name))
                .map_or(l, |i| i as i32)
        };
        seg.point_labels.iter_mut().for_each(|l| *l = to_category(*l));
        if let Some(e) = seg.element_labels.as_mut() {
            e.iter_mut().for_each(|l| *l = to_category(*l));
        }
        seg.label_names = Some(order.clone());
    }
    order.into_iter().enumerate().map(|(i, n)| (i as i32, n)).collect()
}

/// The labels one shape is scored on, with their weights.
struct Scored {
    pred: Vec<i32>,
    truths: Vec<Vec<i32>>,
    weights: Option<Vec<f64>>,
}

fn scored_shape(
    id: &str,
    category: &str,
    pred: &SegmentationRecord,
    truths: &[SegmentationRecord],
    shape: Option<&ShapeRecord>,
    options: &EvalOptions,
) -> Result<Scored, EvalError> {
    match options.elements {
        Elements::Points => {
            for t in truths {
                if pred.point_labels.len() != t.point_labels.len() {
                    return Err(EvalError::PointCount {
                        category: category.to_string(),
                        shape: id.to_string(),
                        predicted: pred.point_labels.len(),
                        truth: t.point_labels.len(),
                    });
                }
            }
            Ok(Scored {
                pred: pred.point_labels.clone(),
                truths: truths.iter().map(|t| t.point_labels.clone()).collect(),
                weights: None,
            })
        }
        Elements::Faces => {
            let shape = shape.ok_or_else(|| EvalError::NoShape { category: category.to_string(), shape: id.into() })?;
            let geometry = coseg_ingest::read_source_geometry(&shape.source_uri).map_err(|e| EvalError::Geometry {
                shape: id.to_string(),
                uri: shape.source_uri.clone(),
                message: e.to_string(),
            })?;
            let faces = element_labels(shape, &geometry, &pred.point_labels)?;
            let mut out = Vec::with_capacity(truths.len());
            for t in truths {
                let labels = t
                    .element_labels
                    .clone()
                    .ok_or_else(|| EvalError::NoElementLabels { category: category.to_string(), shape: id.into() })?;
                if labels.len() != faces.len() {
                    return Err(EvalError::PointCount {
                        category: category.to_string(),
                        shape: id.to_string(),
                        predicted: faces.len(),
                        truth: labels.len(),
                    });
                }
                out.push(labels);
            }
            let weights = options.area_weighted.then(|| element_weights(&geometry));
            Ok(Scored { pred: faces, truths: out, weights })
        }
    }
}

/// `1 − RI` of every predicted shape against its truth, for every category both datasets
/// hold. The truth is each shape's ground truth, or, for a category with only human
/// segmentations (PSB), all of them.
pub fn evaluate(pred: &Dataset, truth: &Dataset, options: &EvalOptions) -> Result<EvalReport, EvalError> {
    let mut categories = BTreeMap::new();
    for category in pred.categories() {
        let Ok(truth_category) = truth.category(&category) else { continue };
        let truth_name = truth_category.name.clone();
        let predicted = by_shape(pred, &category, SegmentationKind::Predicted, options.segmentation.as_deref())?;
        let predicted = one_per_shape(pred, SegmentationKind::Predicted, predicted)?;
        if predicted.is_empty() {
            return Err(EvalError::NoSegmentations {
                data: pred.location().url().to_string(),
                category,
                kind: SegmentationKind::Predicted.as_str().to_string(),
            });
        }
        let mut protocol = "ground-truth";
        let mut truths = by_shape(truth, &truth_name, SegmentationKind::GroundTruth, None)?;
        if truths.is_empty() {
            truths = by_shape(truth, &truth_name, SegmentationKind::Human, None)?;
            protocol = "psb-humans";
        } else {
            one_per_shape(truth, SegmentationKind::GroundTruth, truths.clone())?;
        }
        if truths.is_empty() {
            return Err(EvalError::NoSegmentations {
                data: truth.location().url().to_string(),
                category: truth_name,
                kind: format!("{} or {}", SegmentationKind::GroundTruth.as_str(), SegmentationKind::Human.as_str()),
            });
        }
        let unknown: Vec<String> = predicted.keys().filter(|k| !truths.contains_key(*k)).cloned().collect();
        if !unknown.is_empty() {
            return Err(EvalError::UnknownShapes {
                data: pred.location().url().to_string(),
                category,
                shapes: unknown,
            });
        }
        let names = if protocol == "ground-truth" { consistent_by_name(&mut truths) } else { BTreeMap::new() };
        let shapes: HashMap<String, ShapeRecord> = match options.elements {
            Elements::Points => HashMap::new(),
            Elements::Faces => pred.read_shapes(&category)?.into_iter().map(|s| (s.shape_id.clone(), s)).collect(),
        };
        let mut per_shape = Vec::new();
        let mut missing = Vec::new();
        let mut pooled = PooledCounts::default();
        let mut used = BTreeSet::new();
        for (id, truth_segs) in &truths {
            let Some(p) = predicted.get(id) else {
                missing.push(id.clone());
                continue;
            };
            let scored = scored_shape(id, &category, p, truth_segs, shapes.get(id), options)?;
            let mut sum = 0.0;
            for t in &scored.truths {
                let table = match &scored.weights {
                    Some(w) => Contingency::weighted(&scored.pred, t, w)?,
                    None => Contingency::new(&scored.pred, t)?,
                };
                sum += 1.0 - table.rand_index();
            }
            if protocol == "ground-truth" {
                pooled.add(&scored.pred, &scored.truths[0]);
            }
            let parts: BTreeSet<i32> = scored.pred.iter().copied().collect();
            used.extend(parts.iter().copied());
            per_shape.push(ShapeScore {
                shape_id: id.clone(),
                ri_error: sum / scored.truths.len() as f64,
                points: scored.pred.len(),
                truths: scored.truths.len(),
                parts: parts.len(),
            });
        }
        let count = per_shape.len().max(1) as f64;
        let ri_error = per_shape.iter().map(|s| s.ri_error).sum::<f64>() / count;
        let consistent = protocol == "ground-truth" && !per_shape.is_empty();
        let hungarian = consistent.then(|| pooled.score(LabelMapping::Hungarian, &names));
        let majority = consistent.then(|| pooled.score(LabelMapping::MajorityVote, &names));
        categories.insert(
            truth_name,
            CategoryScore {
                ri_error,
                ri: 1.0 - ri_error,
                elements: options.elements,
                area_weighted: options.area_weighted && options.elements == Elements::Faces,
                protocol: protocol.to_string(),
                accuracy: hungarian.as_ref().map(|h| h.accuracy),
                miou: hungarian.as_ref().map(|h| h.miou),
                per_part: hungarian.map(|h| h.per_part).unwrap_or_default(),
                majority: majority.map(|m| MajorityScore { accuracy: m.accuracy, miou: m.miou }),
                labels_used: used.len(),
                parts_per_shape: per_shape.iter().map(|s| s.parts as f64).sum::<f64>() / count,
                shapes: per_shape.len(),
                truth_shapes: truths.len(),
                missing,
                per_shape,
            },
        );
    }
    if categories.is_empty() {
        return Err(EvalError::NoCommonCategory {
            pred: pred.location().url().to_string(),
            truth: truth.location().url().to_string(),
        });
    }
    Ok(EvalReport { categories })
}
