//! A trained category model: stored and loaded as a folder, and labelling shapes.
use coseg_cosegment::{CLASSIFIER_FILE, PartClassifier, PointRegions};
use coseg_nn::WeightMismatch;
use coseg_nn::tch::{Kind, nn};
use coseg_prior::{GroupingPlan, PlanBatch, same_category};
use coseg_store::{CategoryKey, Location, SegmentationKind, SegmentationRecord, ShapeRecord};
use serde::{Deserialize, Serialize};

use crate::ModelError;
use crate::distil::ModelPresets;
use crate::file::ModelFile;

/// Shapes per forward pass when labelling (memory, not results, depends on it: eval mode
/// labels every shape on its own).
const LABEL_MINIBATCH: usize = 8;

/// One shape labelled by a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShapeLabels {
    pub shape_id: String,
    /// Per point, in the category's label space.
    pub labels: Vec<i32>,
    /// The mean over points of the model's probability of the label it gives (1: certain;
    /// 1/K: no idea).
    pub confidence: f64,
}

/// The segmentation id of labels a category model gave.
pub const MODEL_SEGMENTATION: &str = "model";

impl ShapeLabels {
    /// The labels as a `predicted` segmentation of `category`, the model and its confidence
    /// in its provenance (`{"labelled_by": "model", "confidence": …}`).
    pub fn segmentation(&self, category: &str) -> SegmentationRecord {
        SegmentationRecord {
            category: category.to_string(),
            shape_id: self.shape_id.clone(),
            segmentation_id: MODEL_SEGMENTATION.into(),
            kind: SegmentationKind::Predicted,
            point_labels: self.labels.clone(),
            element_labels: None,
            label_names: None,
            provenance: Some(SegmentationRecord::model_provenance(self.confidence)),
        }
    }
}

/// A category model, ready to label shapes.
pub struct CategoryModel {
    pub file: ModelFile,
    presets: ModelPresets,
    vs: nn::VarStore,
    classifier: PartClassifier,
}

impl std::fmt::Debug for CategoryModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CategoryModel").field("file", &self.file).finish_non_exhaustive()
    }
}

impl CategoryModel {
    pub(crate) fn from_parts(
        file: ModelFile,
        vs: nn::VarStore,
        classifier: PartClassifier,
        presets: ModelPresets,
    ) -> Self {
        Self { file, presets, vs, classifier }
    }

    /// Writes the model into the folder `at`: its weights, then `model.json` (last: a folder
    /// with it holds a whole model).
    pub fn save(&self, at: &Location) -> Result<(), ModelError> {
        let mut weights = Vec::new();
        self.vs.save_to_stream(&mut weights)?;
        at.put(CLASSIFIER_FILE, weights.into())?;
        self.file.write(at)
    }

    /// The model stored in the folder `at` (as [`CategoryModel::save`] wrote it).
    pub fn load(at: &Location) -> Result<Self, ModelError> {
        let model = at.url().to_string();
        let not_a_model = |message: String| ModelError::NotAModel { model: model.clone(), message };
        let file = ModelFile::read(at)?.ok_or_else(|| not_a_model(format!("no {}", crate::MODEL_FILE)))?;
        let presets = ModelPresets::from_texts(
            &file.prior_preset_text,
            &format!("{model} (its prior preset)"),
            &file.classifier_preset_text,
            &format!("{model} (its classifier preset)"),
            Some(file.k),
        )?;
        let weights = at.get(CLASSIFIER_FILE)?.ok_or_else(|| not_a_model(format!("no {CLASSIFIER_FILE}")))?;
        let mut vs = nn::VarStore::new(coseg_nn::tch::Device::Cpu);
        let classifier = PartClassifier::new(&vs.root(), &presets.prior, &presets.coseg);
        coseg_nn::load_archive_exact(&vs, &weights).map_err(|mismatch| match mismatch {
            WeightMismatch::Torch(e) => ModelError::Torch(e),
            other => not_a_model(format!(
                "{CLASSIFIER_FILE} does not fit the model its {} describes: {other}",
                crate::MODEL_FILE
            )),
        })?;
        vs.freeze();
        Ok(Self { file, presets, vs, classifier })
    }

    /// Refuses, by name, to label shapes of another category.
    pub fn check_category(&self, model: &str, category: &str) -> Result<(), ModelError> {
        if same_category(&self.file.category, category) {
            return Ok(());
        }
        Err(ModelError::Mismatch {
            model: model.to_string(),
            message: format!(
                "a model of category '{}' (key {}), not of '{category}' (key {})",
                self.file.category,
                CategoryKey::of(&self.file.category),
                CategoryKey::of(category)
            ),
        })
    }

    /// Refuses, by name, to serve a job of another category, K or prior preset.
    pub fn check_fits(&self, model: &str, category: &str, k: usize, prior_preset: &str) -> Result<(), ModelError> {
        self.check_category(model, category)?;
        let refuse = |message: String| Err(ModelError::Mismatch { model: model.to_string(), message });
        if self.file.k != k {
            return refuse(format!("a model of K = {}, not K = {k}", self.file.k));
        }
        if self.file.prior_preset != prior_preset {
            return refuse(format!("a model on prior preset '{}', not '{prior_preset}'", self.file.prior_preset));
        }
        Ok(())
    }

    /// The prior preset whose points and grouping the model needs.
    pub fn points(&self) -> usize {
        self.presets.prior.points
    }

    /// Labels `shapes` (each of the prior preset's point count), with a confidence each.
    /// Where the model's co-segmentation preset makes labels whole over each mesh's regions
    /// (`regions = N`), its labels are made whole as the co-segmentation's are, so that a
    /// shape the model labels reads like one a batch labelled; the confidence stays the
    /// classifier's own, of its labels before.
    pub fn label(&self, shapes: &[ShapeRecord]) -> Result<Vec<ShapeLabels>, ModelError> {
        let regions = PointRegions::read(shapes, self.presets.coseg.regions)?;
        let plans = coseg_prior::grouping_plans(shapes, &self.presets.prior, &self.file.category)?;
        let mut labelled = self.label_with_plans(shapes, &plans)?;
        let raw = labelled.iter_mut().map(|shape| std::mem::take(&mut shape.labels)).collect();
        for (shape, whole) in labelled.iter_mut().zip(regions.make_whole(shapes, raw)?) {
            shape.labels = whole;
        }
        Ok(labelled)
    }

    pub(crate) fn label_with_plans(
        &self,
        shapes: &[ShapeRecord],
        plans: &[GroupingPlan],
    ) -> Result<Vec<ShapeLabels>, ModelError> {
        let device = self.vs.device();
        let rows: Vec<usize> = (0..shapes.len()).collect();
        let mut out = Vec::with_capacity(shapes.len());
        for chunk in rows.chunks(LABEL_MINIBATCH) {
            let batch = PlanBatch::for_shapes(shapes, plans, chunk, device);
            let probabilities =
                coseg_nn::tch::no_grad(|| self.classifier.forward_t(&batch, false))?.softmax(1, Kind::Float);
            let (best, label) = probabilities.max_dim(1, false); // [B, N] each
            let confidence: Vec<f64> = Vec::try_from(best.mean_dim(&[1i64][..], false, Kind::Double))?;
            let labels: Vec<i64> = Vec::try_from(label.flatten(0, -1))?;
            let n = batch.points as usize;
            for ((&row, labels), confidence) in chunk.iter().zip(labels.chunks(n)).zip(confidence) {
                out.push(ShapeLabels {
                    shape_id: shapes[row].shape_id.clone(),
                    labels: labels.iter().map(|&l| l as i32).collect(),
                    confidence,
                });
            }
        }
        Ok(out)
    }
}

/// Shapes a summary names as the model's least confident.
pub const LEAST_CONFIDENT_LISTED: usize = 5;

/// The [`LEAST_CONFIDENT_LISTED`] least confident of `(shape, confidence)`, lowest first
/// (ties by shape id, so the list does not depend on the order labelling finished in).
pub fn least_confident(mut confidences: Vec<(String, f64)>) -> Vec<(String, f64)> {
    confidences.sort_by(|a, b| a.1.total_cmp(&b.1).then_with(|| a.0.cmp(&b.0)));
    confidences.truncate(LEAST_CONFIDENT_LISTED);
    confidences
}

/// `shape (0.123), shape (0.456)` for a run's or a command's output.
pub fn describe_confidences(list: &[(String, f64)]) -> String {
    list.iter().map(|(id, c)| format!("{id} ({c:.3})")).collect::<Vec<_>>().join(", ")
}
