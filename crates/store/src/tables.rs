//! The two tables and their Arrow form. The README documents the same schema for users of
//! pyarrow and DuckDB; `shapes_to_batch`/`segmentations_to_batch` are its single source.

use std::sync::Arc;

use arrow::array::{
    Array, ArrayRef, AsArray, FixedSizeListBuilder, Float32Builder, Float64Builder, Int32Builder, ListBuilder,
    RecordBatch, StringBuilder, UInt32Builder,
};
use arrow::datatypes::{Float32Type, Float64Type, Int32Type, UInt32Type};

/// One sampled shape: a row of the `shapes` table.
#[derive(Debug, Clone, PartialEq)]
pub struct ShapeRecord {
    pub category: String,
    pub shape_id: String,
    /// Where the shape was read from (a URL or path), for tracing results back.
    pub source_uri: String,
    /// `"face"` when `source_index` addresses mesh faces, `"point"` for input points.
    pub source_element: String,
    /// Faces of the source mesh, or points of the source cloud.
    pub element_count: u32,
    /// Normalised points (unit ball).
    pub points: Vec<[f32; 3]>,
    pub normals: Option<Vec<[f32; 3]>>,
    /// Per point, the face (or input point) it was sampled from.
    pub source_index: Vec<u32>,
    /// `original = point * scale + center`.
    pub center: [f64; 3],
    pub scale: f64,
    /// How the points were made, e.g. `area+fps n=2048 seed=0`.
    pub sampling: String,
    /// The benchmark split (`train`, `val`, `test`), where the collection defines one.
    pub split: Option<String>,
}

impl ShapeRecord {
    /// A two-point shape for examples and tests.
    pub fn example(category: &str, shape_id: &str) -> Self {
        Self {
            category: category.into(),
            shape_id: shape_id.into(),
            source_uri: format!("example://{shape_id}"),
            source_element: "point".into(),
            element_count: 2,
            points: vec![[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]],
            normals: None,
            source_index: vec![0, 1],
            center: [0.0; 3],
            scale: 1.0,
            sampling: "example".into(),
            split: None,
        }
    }
}

/// Where a segmentation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SegmentationKind {
    /// Consistent labels across a category (COSEG, Labeled PSB, ShapeNet part).
    GroundTruth,
    /// One person's segmentation of one shape, not consistent across shapes (PSB).
    Human,
    /// The components a shape was modelled from (ComplementMe, per-component meshes).
    Component,
    /// coseg's own output.
    Predicted,
    /// Regions cut where a mesh's surface folds inwards (`coseg ingest --geometric-parts`):
    /// no person and no labels made them, so any shape's may train a prior.
    Geometric,
}

impl SegmentationKind {
    pub fn as_str(self) -> &'static str {
        match self {
            Self::GroundTruth => "ground_truth",
            Self::Human => "human",
            Self::Component => "component",
            Self::Predicted => "predicted",
            Self::Geometric => "geometric",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        [Self::GroundTruth, Self::Human, Self::Component, Self::Predicted, Self::Geometric]
            .into_iter()
            .find(|k| k.as_str() == text)
    }

    /// Whether labels agree across shapes (only then can they be co-segmentation truth).
    pub fn is_consistent(self) -> bool {
        matches!(self, Self::GroundTruth | Self::Predicted)
    }
}

/// What a vote says of one shape's labels (in [`SegmentationRecord::vote_provenance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VotedShape {
    /// The share of the results' point labels of the shape, matched, that are the vote's.
    pub agreement: f64,
    /// The mean confidence of the models that labelled the shape, where a model did in every
    /// result (a sampled job's shapes outside its batches).
    pub model_confidence: Option<f64>,
}

/// One segmentation of one shape: a row of the `segmentations` table.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentationRecord {
    pub category: String,
    pub shape_id: String,
    /// Unique per shape: `gt`, `human-3`, `components`, `predicted`…
    pub segmentation_id: String,
    pub kind: SegmentationKind,
    /// One label per sampled point (aligned with `ShapeRecord::points`).
    pub point_labels: Vec<i32>,
    /// One label per source element (mesh face or input point), when known.
    pub element_labels: Option<Vec<i32>>,
    /// `label_names[l]` names label `l`, when the source names its parts.
    pub label_names: Option<Vec<String>>,
    /// JSON describing how the segmentation was made (config, seed) for predictions.
    pub provenance: Option<String>,
}

impl SegmentationRecord {
    /// The provenance of labels a category model gave: `{"labelled_by": "model", "confidence": c}`.
    pub fn model_provenance(confidence: f64) -> String {
        serde_json::json!({"labelled_by": "model", "confidence": confidence}).to_string()
    }

    /// The provenance of a vote of several results (`coseg vote`, `[vote]`): how, of which
    /// results, in whose label space; for one shape's labels (`shape`; the voted dataset's
    /// manifest has none) the share of the results' point labels of the shape (matched into
    /// the vote's) that are the vote's, and, where every result's labels of the shape came
    /// from a category model, `"labelled_by": "model"` with their mean confidence, as
    /// [`SegmentationRecord::model_provenance`] says it of one model's labels.
    pub fn vote_provenance(
        method: &str,
        results: &[String],
        medoid: &str,
        shape: Option<VotedShape>,
    ) -> serde_json::Value {
        let mut provenance =
            serde_json::json!({"stage": "vote", "method": method, "results": results, "medoid": medoid});
        if let (Some(shape), Some(fields)) = (shape, provenance.as_object_mut()) {
            fields.insert("agreement".into(), shape.agreement.into());
            if let Some(confidence) = shape.model_confidence {
                fields.insert("labelled_by".into(), "model".into());
                fields.insert("confidence".into(), confidence.into());
            }
        }
        provenance
    }

    /// How far the voted results agreed on these labels (`None`: no vote made them).
    pub fn vote_agreement(&self) -> Option<f64> {
        let provenance: serde_json::Value = serde_json::from_str(self.provenance.as_deref()?).ok()?;
        (provenance.get("stage")?.as_str()? == "vote").then_some(())?;
        provenance.get("agreement")?.as_f64()
    }

    /// The confidence of the category model that gave these labels (`None`: no model did).
    pub fn model_confidence(&self) -> Option<f64> {
        let provenance: serde_json::Value = serde_json::from_str(self.provenance.as_deref()?).ok()?;
        (provenance.get("labelled_by")?.as_str()? == "model").then_some(())?;
        provenance.get("confidence")?.as_f64()
    }
}

type PointListBuilder = ListBuilder<FixedSizeListBuilder<Float32Builder>>;

fn point_list_builder() -> PointListBuilder {
    ListBuilder::new(FixedSizeListBuilder::new(Float32Builder::new(), 3))
}

fn append_points(builder: &mut PointListBuilder, points: &[[f32; 3]]) {
    let inner = builder.values();
    for p in points {
        inner.values().append_slice(p);
        inner.append(true);
    }
    builder.append(true);
}

/// Builds a batch with fixed nullability (the optional columns are exactly the ones listed),
/// so that every part of a table has the same schema whatever its rows hold.
fn batch(columns: Vec<(&str, ArrayRef)>, optional: &[&str], url: &str) -> Result<RecordBatch, crate::StoreError> {
    RecordBatch::try_from_iter_with_nullable(
        columns.into_iter().map(|(name, array)| (name, array, optional.contains(&name))),
    )
    .map_err(|source| crate::StoreError::Arrow { url: url.to_string(), source })
}

/// The `shapes` table as one Arrow batch.
pub fn shapes_to_batch(rows: &[ShapeRecord]) -> Result<RecordBatch, crate::StoreError> {
    let mut category = StringBuilder::new();
    let mut shape_id = StringBuilder::new();
    let mut source_uri = StringBuilder::new();
    let mut source_element = StringBuilder::new();
    let mut element_count = UInt32Builder::new();
    let mut num_points = UInt32Builder::new();
    let mut points = point_list_builder();
    let mut normals = point_list_builder();
    let mut source_index = ListBuilder::new(UInt32Builder::new());
    let mut center = FixedSizeListBuilder::new(Float64Builder::new(), 3);
    let mut scale = Float64Builder::new();
    let mut sampling = StringBuilder::new();
    let mut split = StringBuilder::new();
    for r in rows {
        category.append_value(&r.category);
        shape_id.append_value(&r.shape_id);
        source_uri.append_value(&r.source_uri);
        source_element.append_value(&r.source_element);
        element_count.append_value(r.element_count);
        num_points.append_value(r.points.len() as u32);
        append_points(&mut points, &r.points);
        match &r.normals {
            Some(n) => append_points(&mut normals, n),
            None => normals.append(false),
        }
        source_index.values().append_slice(&r.source_index);
        source_index.append(true);
        center.values().append_slice(&r.center);
        center.append(true);
        scale.append_value(r.scale);
        sampling.append_value(&r.sampling);
        split.append_option(r.split.as_deref());
    }
    batch(
        vec![
            ("category", Arc::new(category.finish()) as ArrayRef),
            ("shape_id", Arc::new(shape_id.finish())),
            ("source_uri", Arc::new(source_uri.finish())),
            ("source_element", Arc::new(source_element.finish())),
            ("element_count", Arc::new(element_count.finish())),
            ("num_points", Arc::new(num_points.finish())),
            ("points", Arc::new(points.finish())),
            ("normals", Arc::new(normals.finish())),
            ("source_index", Arc::new(source_index.finish())),
            ("center", Arc::new(center.finish())),
            ("scale", Arc::new(scale.finish())),
            ("sampling", Arc::new(sampling.finish())),
            ("split", Arc::new(split.finish())),
        ],
        &["normals", "split"],
        "shapes",
    )
}

/// The `segmentations` table as one Arrow batch.
pub fn segmentations_to_batch(rows: &[SegmentationRecord]) -> Result<RecordBatch, crate::StoreError> {
    let mut category = StringBuilder::new();
    let mut shape_id = StringBuilder::new();
    let mut segmentation_id = StringBuilder::new();
    let mut kind = StringBuilder::new();
    let mut point_labels = ListBuilder::new(Int32Builder::new());
    let mut element_labels = ListBuilder::new(Int32Builder::new());
    let mut label_names = ListBuilder::new(StringBuilder::new());
    let mut provenance = StringBuilder::new();
    for r in rows {
        category.append_value(&r.category);
        shape_id.append_value(&r.shape_id);
        segmentation_id.append_value(&r.segmentation_id);
        kind.append_value(r.kind.as_str());
        point_labels.values().append_slice(&r.point_labels);
        point_labels.append(true);
        match &r.element_labels {
            Some(l) => {
                element_labels.values().append_slice(l);
                element_labels.append(true);
            }
            None => element_labels.append(false),
        }
        match &r.label_names {
            Some(names) => {
                for n in names {
                    label_names.values().append_value(n);
                }
                label_names.append(true);
            }
            None => label_names.append(false),
        }
        provenance.append_option(r.provenance.as_deref());
    }
    batch(
        vec![
            ("category", Arc::new(category.finish()) as ArrayRef),
            ("shape_id", Arc::new(shape_id.finish())),
            ("segmentation_id", Arc::new(segmentation_id.finish())),
            ("kind", Arc::new(kind.finish())),
            ("point_labels", Arc::new(point_labels.finish())),
            ("element_labels", Arc::new(element_labels.finish())),
            ("label_names", Arc::new(label_names.finish())),
            ("provenance", Arc::new(provenance.finish())),
        ],
        &["element_labels", "label_names", "provenance"],
        "segmentations",
    )
}

/// Reads typed columns out of a batch, turning every mismatch into a `Schema` error.
struct Columns<'a> {
    batch: &'a RecordBatch,
    url: &'a str,
}

impl<'a> Columns<'a> {
    fn err(&self, record: usize, reason: String) -> crate::StoreError {
        crate::StoreError::Schema { url: self.url.to_string(), record, reason }
    }

    fn column(&self, name: &str) -> Result<&'a ArrayRef, crate::StoreError> {
        self.batch.column_by_name(name).ok_or_else(|| self.err(0, format!("missing column '{name}'")))
    }

    fn strings(&self, name: &str) -> Result<Vec<Option<String>>, crate::StoreError> {
        let col = self.column(name)?;
        let arr = col.as_string_opt::<i32>().ok_or_else(|| self.err(0, format!("column '{name}' is not a string")))?;
        Ok((0..arr.len()).map(|i| arr.is_valid(i).then(|| arr.value(i).to_string())).collect())
    }

    fn required_strings(&self, name: &str) -> Result<Vec<String>, crate::StoreError> {
        self.strings(name)?
            .into_iter()
            .enumerate()
            .map(|(i, s)| s.ok_or_else(|| self.err(i, format!("'{name}' is null"))))
            .collect()
    }

    fn u32s(&self, name: &str) -> Result<Vec<u32>, crate::StoreError> {
        let col = self.column(name)?;
        let arr = col
            .as_primitive_opt::<UInt32Type>()
            .ok_or_else(|| self.err(0, format!("column '{name}' is not uint32")))?;
        Ok(arr.values().to_vec())
    }

    fn f64s(&self, name: &str) -> Result<Vec<f64>, crate::StoreError> {
        let col = self.column(name)?;
        let arr = col
            .as_primitive_opt::<Float64Type>()
            .ok_or_else(|| self.err(0, format!("column '{name}' is not float64")))?;
        Ok(arr.values().to_vec())
    }

    fn list_values<T, F>(&self, name: &str, mut convert: F) -> Result<Vec<Option<T>>, crate::StoreError>
    where
        F: FnMut(&ArrayRef, usize) -> Result<T, String>,
    {
        let col = self.column(name)?;
        let list = col.as_list_opt::<i32>().ok_or_else(|| self.err(0, format!("column '{name}' is not a list")))?;
        (0..list.len())
            .map(|i| {
                if list.is_null(i) {
                    return Ok(None);
                }
                convert(&list.value(i), i).map(Some).map_err(|r| self.err(i, format!("'{name}': {r}")))
            })
            .collect()
    }
}

fn points_of(values: &ArrayRef, _row: usize) -> Result<Vec<[f32; 3]>, String> {
    let fsl = values.as_fixed_size_list_opt().ok_or("not a list of fixed-size lists")?;
    if fsl.value_length() != 3 {
        return Err(format!("points have {} coordinates, not 3", fsl.value_length()));
    }
    let coords = fsl.values().as_primitive_opt::<Float32Type>().ok_or("coordinates are not float32")?;
    let start = fsl.offset() * 3;
    Ok(coords.values()[start..start + fsl.len() * 3].chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect())
}

fn u32_list(values: &ArrayRef, _row: usize) -> Result<Vec<u32>, String> {
    Ok(values.as_primitive_opt::<UInt32Type>().ok_or("not uint32")?.values().to_vec())
}

fn i32_list(values: &ArrayRef, _row: usize) -> Result<Vec<i32>, String> {
    Ok(values.as_primitive_opt::<Int32Type>().ok_or("not int32")?.values().to_vec())
}

fn string_list(values: &ArrayRef, _row: usize) -> Result<Vec<String>, String> {
    let arr = values.as_string_opt::<i32>().ok_or("not strings")?;
    Ok((0..arr.len()).map(|i| arr.value(i).to_string()).collect())
}

pub(crate) fn shapes_from_batch(batch: &RecordBatch, url: &str) -> Result<Vec<ShapeRecord>, crate::StoreError> {
    let c = Columns { batch, url };
    let category = c.required_strings("category")?;
    let shape_id = c.required_strings("shape_id")?;
    let source_uri = c.required_strings("source_uri")?;
    let source_element = c.required_strings("source_element")?;
    let element_count = c.u32s("element_count")?;
    let points = c.list_values("points", points_of)?;
    let normals = c.list_values("normals", points_of)?;
    let source_index = c.list_values("source_index", u32_list)?;
    let scale = c.f64s("scale")?;
    let sampling = c.required_strings("sampling")?;
    let split = c.strings("split")?;
    let center_col = c.column("center")?;
    let center_fsl =
        center_col.as_fixed_size_list_opt().ok_or_else(|| c.err(0, "'center' is not a fixed-size list".into()))?;
    let center_values = center_fsl
        .values()
        .as_primitive_opt::<Float64Type>()
        .ok_or_else(|| c.err(0, "'center' is not float64".into()))?;
    let mut rows = Vec::with_capacity(batch.num_rows());
    for i in 0..batch.num_rows() {
        let points = points[i].clone().ok_or_else(|| c.err(i, "'points' is null".into()))?;
        let source_index = source_index[i].clone().ok_or_else(|| c.err(i, "'source_index' is null".into()))?;
        if source_index.len() != points.len() {
            return Err(c.err(i, format!("{} points but {} source indices", points.len(), source_index.len())));
        }
        let base = (center_fsl.offset() + i) * 3;
        let cv = center_values.values();
        rows.push(ShapeRecord {
            category: category[i].clone(),
            shape_id: shape_id[i].clone(),
            source_uri: source_uri[i].clone(),
            source_element: source_element[i].clone(),
            element_count: element_count[i],
            points,
            normals: normals[i].clone(),
            source_index,
            center: [cv[base], cv[base + 1], cv[base + 2]],
            scale: scale[i],
            sampling: sampling[i].clone(),
            split: split[i].clone(),
        });
    }
    Ok(rows)
}

pub(crate) fn segmentations_from_batch(
    batch: &RecordBatch,
    url: &str,
) -> Result<Vec<SegmentationRecord>, crate::StoreError> {
    let c = Columns { batch, url };
    let category = c.required_strings("category")?;
    let shape_id = c.required_strings("shape_id")?;
    let segmentation_id = c.required_strings("segmentation_id")?;
    let kind = c.required_strings("kind")?;
    let point_labels = c.list_values("point_labels", i32_list)?;
    let element_labels = c.list_values("element_labels", i32_list)?;
    let label_names = c.list_values("label_names", string_list)?;
    let provenance = c.strings("provenance")?;
    (0..batch.num_rows())
        .map(|i| {
            Ok(SegmentationRecord {
                category: category[i].clone(),
                shape_id: shape_id[i].clone(),
                segmentation_id: segmentation_id[i].clone(),
                kind: SegmentationKind::parse(&kind[i])
                    .ok_or_else(|| c.err(i, format!("unknown segmentation kind '{}'", kind[i])))?,
                point_labels: point_labels[i].clone().ok_or_else(|| c.err(i, "'point_labels' is null".into()))?,
                element_labels: element_labels[i].clone(),
                label_names: label_names[i].clone(),
                provenance: provenance[i].clone(),
            })
        })
        .collect()
}
