//! Label transfer: a co-segmentation's point labels carried back to the shapes the user gave
//! (every face of a mesh, every point of a cloud) and written in the user's own formats.
//!
//! - `.seg` per face, one label per line: COSEG's layout (labels from 1) or PSB's (from 0);
//! - `.seg` per point of the original cloud: ShapeNet part's layout (labels from 1);
//! - a coloured PLY of the original geometry, with each label's name as a header comment;
//! - `labels.json`: label id → name and the number of elements, per category.
//!
//! ```
//! use coseg_export::LabelNames;
//!
//! // Names given on the command line, in label order...
//! let names = LabelNames::from_list("back,seat,legs");
//! assert_eq!(names.name(1), Some("seat"));
//! // ...or as a file of `id name` lines.
//! let from_file = LabelNames::parse("0 back\n2 legs\n", "names.txt")?;
//! assert_eq!((from_file.name(0), from_file.name(1)), (Some("back"), None));
//! # Ok::<(), coseg_export::ExportError>(())
//! ```
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use coseg_geometry::Shape;
use coseg_ingest::formats::{ply::label_colour, seg::write_seg, write_atomically};
use coseg_store::{Dataset, SegmentationKind};
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("{data}: no predicted segmentation in category '{category}'")]
    NoPredictions { data: String, category: String },
    #[error("{data}: shape '{shape}' has {count} predicted segmentations; choose one with --segmentation")]
    Ambiguous { data: String, shape: String, count: usize },
    #[error(transparent)]
    Eval(#[from] coseg_eval::EvalError),
    #[error(transparent)]
    Ingest(#[from] coseg_ingest::IngestError),
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
}

/// Names for label ids, where the user gives them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LabelNames(BTreeMap<i32, String>);

impl LabelNames {
    /// `back,seat,legs`: label 0 is `back`, 1 `seat`, …
    pub fn from_list(list: &str) -> Self {
        Self(list.split(',').map(str::trim).enumerate().map(|(i, n)| (i as i32, n.to_string())).collect())
    }

    /// A file of `id name` lines (`#` starts a comment); `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<Self, ExportError> {
        Ok(Self(coseg_ingest::formats::seg::parse_label_names(text, Path::new(file), i32::MIN..=i32::MAX)?))
    }

    pub fn name(&self, label: i32) -> Option<&str> {
        self.0.get(&label).map(String::as_str)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

/// The file layout labels are written in (`coseg export --layout`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Layout {
    /// Per face, labels from 1 (`<category>/<id>.seg`).
    Coseg,
    /// Per face, labels from 0.
    Psb,
    /// Per point of the original cloud, labels from 1.
    ShapenetPart,
}

impl Layout {
    fn first_label(self) -> i32 {
        match self {
            Layout::Psb => 0,
            Layout::Coseg | Layout::ShapenetPart => 1,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// `None`: COSEG-style for meshes, ShapeNet-style for clouds.
    pub layout: Option<Layout>,
    pub names: LabelNames,
    /// The predicted segmentation to export, when shapes have several.
    pub segmentation: Option<String>,
    pub ply: bool,
    /// How faces without a sampled point get their label.
    pub transfer: coseg_eval::FaceTransfer,
    /// A dataset whose ground truth names its parts (a job's `dataset/` of Labeled PSB or
    /// synthetic shapes): where `names` gives none, each label is named after the true part it
    /// matches ([`coseg_eval::matched_part_names`]), marked as matched.
    pub truth: Option<String>,
}

impl Default for ExportOptions {
    fn default() -> Self {
        Self {
            layout: None,
            names: LabelNames::default(),
            segmentation: None,
            ply: true,
            transfer: Default::default(),
            truth: None,
        }
    }
}

/// One label of an exported category.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportedLabel {
    /// The id in the written files (the result's label plus the layout's first label).
    pub id: i32,
    pub name: Option<String>,
    /// The name is the true part the label matches in `ExportOptions::truth`, not a name the
    /// user gave.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub name_matched: bool,
    pub elements: usize,
    pub shapes: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportedCategory {
    pub category: String,
    pub shapes: usize,
    pub files: Vec<PathBuf>,
    pub labels: Vec<ExportedLabel>,
    /// Shapes whose labels a category model gave (not a batch), with its confidence in them.
    pub labelled_by_model: BTreeMap<String, f64>,
    /// Shapes whose labels a vote of several runs gave, with the share of the runs' labels
    /// that are the vote's (lower: the runs disagree; the shapes to check first).
    pub vote_agreement: BTreeMap<String, f64>,
}

/// Writes every predicted shape of `data` (all categories) under `out/<category key>/` (`coseg_store::CategoryKey`).
pub fn export(data: &Dataset, out: &Path, options: &ExportOptions) -> Result<Vec<ExportedCategory>, ExportError> {
    let mut done = Vec::new();
    for category in data.categories() {
        done.push(export_category(data, &category, out, options)?);
    }
    Ok(done)
}

fn export_category(
    data: &Dataset,
    category: &str,
    out: &Path,
    options: &ExportOptions,
) -> Result<ExportedCategory, ExportError> {
    let mut found: BTreeMap<String, Vec<Vec<i32>>> = BTreeMap::new();
    let mut labelled_by_model = BTreeMap::new();
    let mut vote_agreement = BTreeMap::new();
    for s in data.read_segmentations(category)? {
        if s.kind == SegmentationKind::Predicted
            && options.segmentation.as_ref().is_none_or(|id| *id == s.segmentation_id)
        {
            if let Some(confidence) = s.model_confidence() {
                labelled_by_model.insert(s.shape_id.clone(), confidence);
            }
            if let Some(agreement) = s.vote_agreement() {
                vote_agreement.insert(s.shape_id.clone(), agreement);
            }
            found.entry(s.shape_id).or_default().push(s.point_labels);
        }
    }
    if let Some((shape, list)) = found.iter().find(|(_, list)| list.len() > 1) {
        let (data, shape, count) = (data.location().url().to_string(), shape.clone(), list.len());
        return Err(ExportError::Ambiguous { data, shape, count });
    }
    let predictions: BTreeMap<String, Vec<i32>> =
        found.into_iter().filter_map(|(shape, mut list)| list.pop().map(|l| (shape, l))).collect();
    if predictions.is_empty() {
        return Err(ExportError::NoPredictions { data: data.location().url().to_string(), category: category.into() });
    }
    // Names the user gave, else the true parts the labels match (result labels, from 0).
    let matched = match (&options.truth, options.names.is_empty()) {
        (Some(truth), true) => {
            let truth = Dataset::open(&coseg_store::Location::existing(truth)?)?;
            coseg_eval::matched_part_names(data, &truth, category, options.segmentation.as_deref())?
        }
        _ => BTreeMap::new(),
    };
    let name_of = |label: i32| -> Option<(String, bool)> {
        match options.names.name(label) {
            Some(name) => Some((name.to_string(), false)),
            None => matched.get(&label).map(|name| (name.clone(), true)),
        }
    };
    let name = data.category(category)?.name.clone();
    // The category's key, as everywhere a category is filed: a name may hold spaces or `/`.
    let dir = out.join(coseg_store::CategoryKey::of(&name).as_str());
    let mut files = Vec::new();
    let mut stats: BTreeMap<i32, (usize, usize)> = BTreeMap::new();
    for shape in data.read_shapes(category)? {
        let Some(labels) = predictions.get(&shape.shape_id) else { continue };
        let geometry = coseg_ingest::read_source_geometry(&shape.source_uri)?;
        let elements = coseg_eval::element_labels(&shape, &geometry, labels, options.transfer)?;
        let layout = options.layout.unwrap_or(match geometry {
            Shape::Mesh(_) => Layout::Coseg,
            Shape::Cloud(_) => Layout::ShapenetPart,
        });
        let written: Vec<i32> = elements.iter().map(|l| l + layout.first_label()).collect();
        let seg = dir.join(format!("{}.seg", shape.shape_id));
        write_seg(&seg, &written)?;
        files.push(seg);
        let mut seen: BTreeMap<i32, usize> = BTreeMap::new();
        for &l in &written {
            *seen.entry(l).or_default() += 1;
        }
        for (l, n) in seen {
            let entry = stats.entry(l).or_default();
            entry.0 += n;
            entry.1 += 1;
        }
        if options.ply {
            let ply = dir.join(format!("{}.ply", shape.shape_id));
            let names = |l: i32| name_of(l - layout.first_label()).map(|(name, matched)| shown_name(&name, matched));
            write_atomically(&ply, coloured_ply(&geometry, &written, &names).as_bytes())?;
            files.push(ply);
        }
    }
    let labels: Vec<ExportedLabel> = stats
        .into_iter()
        .map(|(id, (elements, shapes))| {
            let named = name_of(id - options.layout.map_or(1, Layout::first_label));
            ExportedLabel {
                id,
                name_matched: named.as_ref().is_some_and(|(_, matched)| *matched),
                name: named.map(|(name, _)| name),
                elements,
                shapes,
            }
        })
        .collect();
    let shapes = files.len() / if options.ply { 2 } else { 1 };
    let summary = ExportedCategory { category: name, shapes, files, labels, labelled_by_model, vote_agreement };
    let json = serde_json::to_vec_pretty(&summary).unwrap_or_default();
    write_atomically(&dir.join("labels.json"), &json)?;
    Ok(summary)
}

/// A label's name as the PLY header and `coseg export`'s table show it: one matched to the
/// ground truth says so.
pub fn shown_name(name: &str, matched: bool) -> String {
    if matched { format!("{name} (matched to the ground truth)") } else { name.to_string() }
}

/// An ASCII PLY of the original geometry, coloured by element label: a mesh's triangles
/// carry their face's colour and label, a cloud's points theirs. Label names go in comments.
pub fn coloured_ply(geometry: &Shape, labels: &[i32], name: &dyn Fn(i32) -> Option<String>) -> String {
    let mut used: Vec<i32> = labels.to_vec();
    used.sort_unstable();
    used.dedup();
    let mut header = String::from("ply\nformat ascii 1.0\ncomment coseg label transfer\n");
    for l in &used {
        let [r, g, b] = label_colour(*l);
        let _ = writeln!(header, "comment label {l} {} rgb {r} {g} {b}", name(*l).unwrap_or_default());
    }
    let mut out = header;
    match geometry {
        Shape::Mesh(mesh) => {
            let _ = write!(
                out,
                "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
                 element face {}\nproperty list uchar int vertex_indices\nproperty uchar red\nproperty uchar green\n\
                 property uchar blue\nproperty int label\nend_header\n",
                mesh.vertices().len(),
                mesh.triangles().len()
            );
            for v in mesh.vertices() {
                let _ = writeln!(out, "{} {} {}", v[0], v[1], v[2]);
            }
            for (t, &face) in mesh.triangles().iter().zip(mesh.triangle_face()) {
                let l = labels.get(face as usize).copied().unwrap_or(0);
                let [r, g, b] = label_colour(l);
                let _ = writeln!(out, "3 {} {} {} {r} {g} {b} {l}", t[0], t[1], t[2]);
            }
        }
        Shape::Cloud(cloud) => {
            // The same file `coseg cosegment` writes for its sampled points, with our header lines.
            let points = coseg_ingest::formats::ply::coloured_points_ply(&cloud.points, labels);
            let body = points.strip_prefix("ply\nformat ascii 1.0\n").unwrap_or(&points);
            out.push_str(body);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_files_are_checked_line_by_line() {
        let names = LabelNames::parse("# parts\n0 back rest\n3 legs\n", "n.txt").unwrap();
        assert_eq!((names.name(0), names.name(3)), (Some("back rest"), Some("legs")));
        let err = LabelNames::parse("0 back\nx seat\n", "n.txt").unwrap_err().to_string();
        assert_eq!(err, "n.txt:2: 'x' is not a label id");
        let err = LabelNames::parse("0 back\n0 seat\n", "n.txt").unwrap_err().to_string();
        assert_eq!(err, "n.txt:2: label 0 is named twice");
        assert!(LabelNames::parse("7\n", "n.txt").is_err());
    }

    #[test]
    fn labels_are_named_after_the_true_parts_they_match_unless_the_user_names_them() {
        use coseg_store::{DatasetWriter, Location, Manifest, SegmentationRecord, ShapeRecord};
        // A strip of four triangles: the lower two the seat, the upper two the back; two
        // sampled points per face.
        let dir = tempfile::tempdir().unwrap();
        let off = dir.path().join("1.off");
        std::fs::write(
            &off,
            "OFF\n6 4 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n0 2 0\n1 2 0\n3 0 1 2\n3 1 3 2\n3 2 3 4\n3 3 5 4\n",
        )
        .unwrap();
        let mut shape = ShapeRecord::example("Chair", "1");
        shape.source_uri = off.display().to_string();
        shape.source_element = "face".into();
        shape.element_count = 4;
        shape.points = [0.3f32, 0.6, 0.8, 1.1, 1.3, 1.6, 1.8, 1.9].iter().map(|&y| [0.5, y, 0.0]).collect();
        shape.source_index = vec![0, 0, 1, 1, 2, 2, 3, 3];
        let segmentation = |kind, labels: Vec<i32>, names: Option<Vec<String>>| SegmentationRecord {
            category: "Chair".into(),
            shape_id: "1".into(),
            segmentation_id: "s".into(),
            kind,
            point_labels: labels,
            element_labels: None,
            label_names: names,
            provenance: None,
        };
        let write = |url: &str, record: SegmentationRecord| {
            let at = Location::parse(url).unwrap();
            let mut w = DatasetWriter::create(&at).unwrap();
            w.add_shape(shape.clone()).unwrap();
            w.add_segmentation(record).unwrap();
            w.commit(Manifest::default()).unwrap();
            Dataset::open(&at).unwrap()
        };
        let names = Some(vec!["seat".to_string(), "back".to_string()]);
        write(
            "memory://export/named-truth",
            segmentation(SegmentationKind::GroundTruth, vec![0, 0, 0, 0, 1, 1, 1, 1], names),
        );
        // The prediction calls the seat 1 and the back 0.
        let pred = write(
            "memory://export/named-pred",
            segmentation(SegmentationKind::Predicted, vec![1, 1, 1, 1, 0, 0, 0, 0], None),
        );
        let out = dir.path().join("out");
        let options = ExportOptions { truth: Some("memory://export/named-truth".into()), ..ExportOptions::default() };
        let done = export(&pred, &out, &options).unwrap();
        // COSEG's layout counts from 1: written 1 is label 0, the back.
        let named: Vec<(i32, Option<&str>, bool)> =
            done[0].labels.iter().map(|l| (l.id, l.name.as_deref(), l.name_matched)).collect();
        assert_eq!(named, vec![(1, Some("back"), true), (2, Some("seat"), true)]);
        let ply = std::fs::read_to_string(out.join("chair/1.ply")).unwrap();
        assert!(ply.contains("comment label 2 seat (matched to the ground truth) rgb "), "{ply}");
        let json: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("chair/labels.json")).unwrap()).unwrap();
        assert_eq!(json["labels"][0]["name_matched"], true, "{json}");
        // Names the user gives win, and are not marked.
        let given = ExportOptions { names: LabelNames::from_list("top,bottom"), ..options.clone() };
        let done = export(&pred, &out, &given).unwrap();
        let named: Vec<(Option<&str>, bool)> =
            done[0].labels.iter().map(|l| (l.name.as_deref(), l.name_matched)).collect();
        assert_eq!(named, vec![(Some("top"), false), (Some("bottom"), false)]);
        // A truth without names (the prediction itself has none) names nothing.
        let unnamed = ExportOptions { truth: Some("memory://export/named-pred".into()), ..ExportOptions::default() };
        assert!(export(&pred, &out, &unnamed).unwrap()[0].labels.iter().all(|l| l.name.is_none()));
    }

    #[test]
    fn several_predictions_of_one_shape_need_a_choice() {
        use coseg_store::{DatasetWriter, Location, Manifest, SegmentationRecord, ShapeRecord};
        let at = Location::parse("memory://export/ambiguous").unwrap();
        let mut w = DatasetWriter::create(&at).unwrap();
        w.add_shape(ShapeRecord::example("Chair", "1")).unwrap();
        for id in ["a", "b", "c"] {
            w.add_segmentation(SegmentationRecord {
                category: "Chair".into(),
                shape_id: "1".into(),
                segmentation_id: id.into(),
                kind: SegmentationKind::Predicted,
                point_labels: vec![0, 1],
                element_labels: None,
                label_names: None,
                provenance: None,
            })
            .unwrap();
        }
        w.commit(Manifest::default()).unwrap();
        let data = Dataset::open(&at).unwrap();
        let out = tempfile::tempdir().unwrap();
        let err = export(&data, out.path(), &ExportOptions::default()).unwrap_err().to_string();
        assert!(err.contains("shape '1' has 3 predicted segmentations"), "{err}");
        // Choosing one gets past the check (the example shape's source cannot be read).
        let one = ExportOptions { segmentation: Some("b".into()), ..ExportOptions::default() };
        let err = export(&data, out.path(), &one).unwrap_err().to_string();
        assert!(err.contains("example://1"), "{err}");
    }
}
