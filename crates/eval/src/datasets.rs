//! Scoring a predicted dataset against a ground-truth dataset, shape by shape, then per
//! category: `1 − RI` on sampled points or on the source's faces, and, where the truth is
//! consistent across shapes, the category-wide accuracy and mIoU.
use std::collections::{BTreeMap, BTreeSet, HashMap};

use coseg_store::{Dataset, SegmentationKind, SegmentationRecord, ShapeRecord};
use serde::{Deserialize, Serialize};

use crate::mapping::{LabelMapping, PartIou, PooledCounts};
use crate::transfer::{FaceTransfer, edge_labels, element_labels, element_weights};
use crate::{Contingency, EvalError};

/// What the labels are compared on (`coseg eval --on`, a benchmark job's `[evaluate] on`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Elements {
    /// The sampled points both datasets label.
    #[default]
    Points,
    /// The source's elements after carrying the point labels back (mesh faces, or every
    /// point of an original cloud): the COSEG and PSB protocol.
    Faces,
    /// The source mesh's edges, against MeshCNN's labels per edge (`.eseg`): each edge takes
    /// its faces' label, as MeshCNN scores its sets.
    Edges,
}

impl Elements {
    /// What a score was computed on, in words.
    pub fn describe(self, area_weighted: bool) -> &'static str {
        match (self, area_weighted) {
            (Elements::Points, _) => "sampled points",
            (Elements::Faces, false) => "mesh faces",
            (Elements::Faces, true) => "mesh faces, area-weighted",
            (Elements::Edges, _) => "mesh edges (MeshCNN)",
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct EvalOptions {
    /// The predicted segmentation to score, when shapes have several.
    pub segmentation: Option<String>,
    pub elements: Elements,
    /// Weight faces by their area (only with `Elements::Faces`).
    pub area_weighted: bool,
    /// How faces without a sampled point get a label (faces and edges).
    pub transfer: FaceTransfer,
    /// Only this category of the predictions (by its key, so any spelling of it); every one
    /// when `None`.
    pub category: Option<String>,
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

impl CategoryScore {
    /// Each predicted label named after the true part the category-wide Hungarian map matches
    /// it to, where the ground truth names its parts (Labeled PSB, the synthetic data):
    /// a name matched against the truth, not one the co-segmentation knows. Labels matched to
    /// no part, or to an unnamed one, are absent.
    pub fn matched_names(&self) -> BTreeMap<i32, String> {
        self.per_part
            .iter()
            .filter_map(|part| part.name.as_ref().map(|name| (part, name)))
            .flat_map(|(part, name)| part.matched.iter().map(move |&label| (label, name.clone())))
            .collect()
    }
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

/// An error naming the first shape with several segmentations, where one is expected.
fn check_one_per_shape(
    data: &Dataset,
    kind: SegmentationKind,
    segs: &BTreeMap<String, Vec<SegmentationRecord>>,
) -> Result<(), EvalError> {
    match segs.iter().find(|(_, list)| list.len() > 1) {
        Some((shape, list)) => Err(EvalError::Ambiguous {
            data: data.location().url().to_string(),
            shape: shape.clone(),
            count: list.len(),
            kind: kind.as_str().to_string(),
        }),
        None => Ok(()),
    }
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
        Elements::Faces | Elements::Edges => {
            let shape = shape.ok_or_else(|| EvalError::NoShape { category: category.to_string(), shape: id.into() })?;
            let geometry = coseg_ingest::read_source_geometry(&shape.source_uri).map_err(|e| EvalError::Geometry {
                shape: id.to_string(),
                uri: shape.source_uri.clone(),
                message: e.to_string(),
            })?;
            let faces = element_labels(shape, &geometry, &pred.point_labels, options.transfer)?;
            if options.elements == Elements::Edges {
                let geometry_error = |message: String| EvalError::Geometry {
                    shape: id.to_string(),
                    uri: shape.source_uri.clone(),
                    message,
                };
                let coseg_geometry::Shape::Mesh(mesh) = &geometry else {
                    return Err(geometry_error("edges are scored on meshes, this is a point cloud".into()));
                };
                let (edges, truth) = coseg_ingest::read_source_edge_labels(&shape.source_uri, mesh)
                    .map_err(|e| geometry_error(e.to_string()))?;
                return Ok(Scored { pred: edge_labels(mesh, &edges, &faces), truths: vec![truth], weights: None });
            }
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
    let scored = match &options.category {
        Some(only) => vec![pred.category(only)?.name.clone()],
        None => pred.categories(),
    };
    for category in scored {
        let Ok(truth_category) = truth.category(&category) else { continue };
        let truth_name = truth_category.name.clone();
        let predicted = by_shape(pred, &category, SegmentationKind::Predicted, options.segmentation.as_deref())?;
        check_one_per_shape(pred, SegmentationKind::Predicted, &predicted)?;
        let predicted: BTreeMap<String, SegmentationRecord> =
            predicted.into_iter().filter_map(|(shape, mut list)| list.pop().map(|s| (shape, s))).collect();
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
            check_one_per_shape(truth, SegmentationKind::GroundTruth, &truths)?;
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
            Elements::Faces | Elements::Edges => {
                pred.read_shapes(&category)?.into_iter().map(|s| (s.shape_id.clone(), s)).collect()
            }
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
        let hungarian = consistent.then(|| pooled.score(LabelMapping::Hungarian, &names)).transpose()?;
        let majority = consistent.then(|| pooled.score(LabelMapping::MajorityVote, &names)).transpose()?;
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

/// The names `coseg export` and the benchmarks give `pred`'s labels of `category`: each label
/// after the true part of `truth` the category-wide Hungarian map matches it to
/// ([`CategoryScore::matched_names`], on the sampled points). Empty where `truth` has no
/// ground truth of the category that names its parts.
pub fn matched_part_names(
    pred: &Dataset,
    truth: &Dataset,
    category: &str,
    segmentation: Option<&str>,
) -> Result<BTreeMap<i32, String>, EvalError> {
    let Ok(truth_category) = truth.category(category) else { return Ok(BTreeMap::new()) };
    let name = truth_category.name.clone();
    let named = truth
        .read_segmentations(&name)?
        .iter()
        .any(|s| s.kind == SegmentationKind::GroundTruth && s.label_names.is_some());
    if !named {
        return Ok(BTreeMap::new());
    }
    let options = EvalOptions {
        segmentation: segmentation.map(str::to_string),
        category: Some(category.to_string()),
        ..EvalOptions::default()
    };
    let report = evaluate(pred, truth, &options)?;
    Ok(report.categories.get(&name).map(CategoryScore::matched_names).unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_store::{DatasetWriter, Location, Manifest};

    fn seg(
        shape: &str,
        id: &str,
        kind: SegmentationKind,
        labels: Vec<i32>,
        names: Option<&[&str]>,
    ) -> SegmentationRecord {
        SegmentationRecord {
            category: "Chair".into(),
            shape_id: shape.into(),
            segmentation_id: id.into(),
            kind,
            point_labels: labels,
            element_labels: None,
            label_names: names.map(|n| n.iter().map(|s| s.to_string()).collect()),
            provenance: None,
        }
    }

    fn dataset(url: &str, shapes: &[&str], segs: Vec<SegmentationRecord>) -> Dataset {
        let at = Location::parse(url).unwrap();
        let mut w = DatasetWriter::create(&at).unwrap();
        for s in shapes {
            let mut shape = ShapeRecord::example("Chair", s);
            shape.points = vec![[0.0; 3]; 4];
            shape.source_index = vec![0, 1, 2, 3];
            shape.element_count = 4;
            w.add_shape(shape).unwrap();
        }
        for s in segs {
            w.add_segmentation(s).unwrap();
        }
        w.commit(Manifest::default()).unwrap();
        Dataset::open(&at).unwrap()
    }

    const GT: SegmentationKind = SegmentationKind::GroundTruth;
    const PRED: SegmentationKind = SegmentationKind::Predicted;

    #[test]
    fn named_parts_are_one_label_space_and_partial_coverage_is_reported() {
        // Labeled PSB style: the same parts, numbered per mesh in file order.
        let truth = dataset(
            "memory://eval-ds/names-truth",
            &["a", "b", "c"],
            vec![
                seg("a", "gt", GT, vec![0, 0, 1, 1], Some(&["seat", "back"])),
                seg("b", "gt", GT, vec![1, 1, 0, 0], Some(&["back", "seat"])),
                seg("c", "gt", GT, vec![0, 0, 0, 0], Some(&["seat"])),
            ],
        );
        // A consistent prediction: 5 = seat, 6 = back on both shapes.
        let pred = dataset(
            "memory://eval-ds/names-pred",
            &["a", "b"],
            vec![seg("a", "p", PRED, vec![5, 5, 6, 6], None), seg("b", "p", PRED, vec![5, 5, 6, 6], None)],
        );
        let report = evaluate(&pred, &truth, &EvalOptions::default()).unwrap();
        let chair = &report.categories["Chair"];
        // Without renumbering by name, shape b's ids would be swapped and accuracy 0.5.
        assert_eq!((chair.accuracy, chair.miou), (Some(1.0), Some(1.0)));
        let names: Vec<_> = chair.per_part.iter().map(|p| p.name.clone().unwrap()).collect();
        assert_eq!(names, ["back", "seat"]);
        // Each predicted label named after the part it matches.
        let matched: Vec<(i32, String)> = chair.matched_names().into_iter().collect();
        assert_eq!(matched, vec![(5, "seat".to_string()), (6, "back".to_string())]);
        assert_eq!(matched_part_names(&pred, &truth, "chair", None).unwrap(), chair.matched_names());
        // A truth without part names names nothing.
        assert!(matched_part_names(&pred, &pred, "chair", None).unwrap().is_empty());
        assert_eq!((chair.shapes, chair.truth_shapes, chair.missing.clone()), (2, 3, vec!["c".to_string()]));
        assert_eq!((chair.labels_used, chair.parts_per_shape, chair.ri_error), (2, 2.0, 0.0));
    }

    #[test]
    fn one_category_is_scored_alone_by_any_spelling_of_its_key() {
        // Two categories in one dataset: a Chair and a Table shape.
        let two = |url: &str, kind: SegmentationKind| {
            let at = Location::parse(url).unwrap();
            let mut w = DatasetWriter::create(&at).unwrap();
            for category in ["Chair", "Table"] {
                let mut shape = ShapeRecord::example(category, category);
                shape.points = vec![[0.0; 3]; 4];
                shape.source_index = vec![0, 1, 2, 3];
                shape.element_count = 4;
                w.add_shape(shape).unwrap();
                let mut s = seg(category, "s", kind, vec![0, 0, 1, 1], None);
                s.category = category.into();
                w.add_segmentation(s).unwrap();
            }
            w.commit(Manifest::default()).unwrap();
            Dataset::open(&at).unwrap()
        };
        let (truth, pred) = (two("memory://eval-ds/two-truth", GT), two("memory://eval-ds/two-pred-cats", PRED));
        let all = evaluate(&pred, &truth, &EvalOptions::default()).unwrap();
        assert_eq!(all.categories.keys().collect::<Vec<_>>(), ["Chair", "Table"]);
        let table = EvalOptions { category: Some("TABLE".into()), ..EvalOptions::default() };
        let one = evaluate(&pred, &truth, &table).unwrap();
        assert_eq!(one.categories.keys().collect::<Vec<_>>(), ["Table"]);
        assert_eq!(one.categories["Table"], all.categories["Table"]);
        let lamp = EvalOptions { category: Some("lamp".into()), ..EvalOptions::default() };
        let err = evaluate(&pred, &truth, &lamp).unwrap_err().to_string();
        assert!(err.contains("'lamp'") && err.contains("Chair, Table"), "{err}");
    }

    #[test]
    fn psb_protocol_averages_over_every_human_segmentation() {
        let human = SegmentationKind::Human;
        let truth = dataset(
            "memory://eval-ds/psb-truth",
            &["1"],
            vec![seg("1", "h0", human, vec![0, 0, 1, 1], None), seg("1", "h1", human, vec![0, 0, 0, 0], None)],
        );
        let pred = dataset("memory://eval-ds/psb-pred", &["1"], vec![seg("1", "p", PRED, vec![3, 3, 4, 4], None)]);
        let chair = &evaluate(&pred, &truth, &EvalOptions::default()).unwrap().categories["Chair"];
        // Against h0: 0; against h1: 4 of 6 pairs differ. Mean 1/3.
        assert!((chair.ri_error - (0.0 + 4.0 / 6.0) / 2.0).abs() < 1e-12);
        assert_eq!((chair.protocol.as_str(), chair.per_shape[0].truths), ("psb-humans", 2));
        assert_eq!(chair.accuracy, None, "human segmentations are not consistent: no category-wide map");
    }

    #[test]
    fn mismatches_name_the_shapes() {
        let truth = dataset("memory://eval-ds/bad-truth", &["a"], vec![seg("a", "gt", GT, vec![0, 0, 1, 1], None)]);
        let pred = dataset(
            "memory://eval-ds/bad-pred",
            &["a", "zz"],
            vec![seg("a", "p", PRED, vec![0, 0, 1, 1], None), seg("zz", "p", PRED, vec![0, 0, 1, 1], None)],
        );
        let err = evaluate(&pred, &truth, &EvalOptions::default()).unwrap_err().to_string();
        assert!(err.contains("[\"zz\"]") && err.contains("not in the ground truth"), "{err}");
        let short = dataset("memory://eval-ds/short-pred", &["a"], vec![seg("a", "p", PRED, vec![0, 0, 1], None)]);
        let err = evaluate(&short, &truth, &EvalOptions::default()).unwrap_err().to_string();
        assert_eq!(err, "shape 'a' (Chair): the prediction has 3 points, the ground truth 4");
        // Faces need per-face truth (and a readable source).
        let faces = EvalOptions { elements: Elements::Faces, ..EvalOptions::default() };
        let ok_pred = dataset("memory://eval-ds/ok-pred", &["a"], vec![seg("a", "p", PRED, vec![0, 0, 1, 1], None)]);
        let err = evaluate(&ok_pred, &truth, &faces).unwrap_err().to_string();
        assert!(err.contains("shape 'a'") && err.contains("example://a"), "{err}");
        let two = dataset(
            "memory://eval-ds/two-pred",
            &["a"],
            vec![seg("a", "p", PRED, vec![0, 0, 1, 1], None), seg("a", "q", PRED, vec![0, 1, 1, 1], None)],
        );
        let err = evaluate(&two, &truth, &EvalOptions::default()).unwrap_err().to_string();
        assert!(err.contains("shape 'a' has 2 segmentations of kind 'predicted'"), "{err}");
        let q = EvalOptions { segmentation: Some("q".into()), ..EvalOptions::default() };
        assert!((evaluate(&two, &truth, &q).unwrap().categories["Chair"].ri_error - 0.5).abs() < 1e-12);
        let empty = dataset("memory://eval-ds/empty-pred", &["a"], vec![]);
        let err = evaluate(&empty, &truth, &EvalOptions::default()).unwrap_err().to_string();
        assert!(err.contains("no segmentation of kind 'predicted'"), "{err}");
    }
}
