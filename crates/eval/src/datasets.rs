//! Scoring a predicted dataset against a ground-truth dataset, shape by shape.
use std::collections::{BTreeMap, HashMap};

use coseg_store::{Dataset, SegmentationKind, SegmentationRecord};
use serde::Serialize;

use crate::{EvalError, label_map_accuracy, rand_index};

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ShapeScore {
    pub shape_id: String,
    pub ri_error: f64,
    pub points: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CategoryScore {
    /// Mean `1 − RI` over the evaluated shapes.
    pub ri_error: f64,
    /// Fraction of the points right under one label map for the whole category (Hungarian
    /// against the ground truth): 1 only when labels are consistent across shapes.
    pub accuracy: f64,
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

/// The one segmentation of `kind` per shape (or the one named `id`).
fn by_shape(
    data: &Dataset,
    category: &str,
    kind: SegmentationKind,
    id: Option<&str>,
) -> Result<HashMap<String, SegmentationRecord>, EvalError> {
    let mut out: HashMap<String, Vec<SegmentationRecord>> = HashMap::new();
    for s in data.read_segmentations(category)? {
        if s.kind == kind && id.is_none_or(|id| s.segmentation_id == id) {
            out.entry(s.shape_id.clone()).or_default().push(s);
        }
    }
    out.into_iter()
        .map(|(shape, mut segs)| {
            if segs.len() > 1 {
                return Err(EvalError::Ambiguous {
                    data: data.location().url().to_string(),
                    shape,
                    count: segs.len(),
                    kind: kind.as_str().to_string(),
                });
            }
            let seg = segs.remove(0);
            Ok((shape, seg))
        })
        .collect()
}

/// `1 − RI` of every predicted shape against its ground truth, for every category both
/// datasets hold. `segmentation` picks one predicted segmentation id when shapes have several.
pub fn evaluate(pred: &Dataset, truth: &Dataset, segmentation: Option<&str>) -> Result<EvalReport, EvalError> {
    let mut categories = BTreeMap::new();
    for category in pred.categories() {
        let Ok(truth_category) = truth.category(&category) else { continue };
        let truth_name = truth_category.name.clone();
        let predicted = by_shape(pred, &category, SegmentationKind::Predicted, segmentation)?;
        if predicted.is_empty() {
            return Err(EvalError::NoSegmentations {
                data: pred.location().url().to_string(),
                category,
                kind: SegmentationKind::Predicted.as_str().to_string(),
            });
        }
        let truths = by_shape(truth, &truth_name, SegmentationKind::GroundTruth, None)?;
        if truths.is_empty() {
            return Err(EvalError::NoSegmentations {
                data: truth.location().url().to_string(),
                category: truth_name,
                kind: SegmentationKind::GroundTruth.as_str().to_string(),
            });
        }
        let mut unknown: Vec<String> = predicted.keys().filter(|k| !truths.contains_key(*k)).cloned().collect();
        if !unknown.is_empty() {
            unknown.sort();
            return Err(EvalError::UnknownShapes {
                data: pred.location().url().to_string(),
                category,
                shapes: unknown,
            });
        }
        let mut ids: Vec<&String> = truths.keys().collect();
        ids.sort();
        let mut per_shape = Vec::new();
        let mut missing = Vec::new();
        let mut scored: Vec<(&[i32], &[i32])> = Vec::new();
        for id in ids {
            let Some(p) = predicted.get(id) else {
                missing.push(id.clone());
                continue;
            };
            let t = &truths[id];
            if p.point_labels.len() != t.point_labels.len() {
                return Err(EvalError::PointCount {
                    category: category.clone(),
                    shape: id.clone(),
                    predicted: p.point_labels.len(),
                    truth: t.point_labels.len(),
                });
            }
            let ri = rand_index(&p.point_labels, &t.point_labels)?;
            scored.push((&p.point_labels, &t.point_labels));
            per_shape.push(ShapeScore { shape_id: id.clone(), ri_error: 1.0 - ri, points: t.point_labels.len() });
        }
        let ri_error = per_shape.iter().map(|s| s.ri_error).sum::<f64>() / per_shape.len().max(1) as f64;
        let accuracy = label_map_accuracy(scored);
        categories.insert(
            truth_name,
            CategoryScore {
                ri_error,
                accuracy,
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
