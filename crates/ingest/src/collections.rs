//! The shape collections coseg ingests: where each one keeps its shapes and labels, how
//! it names its categories, and how one shape of it is loaded.
use std::path::{Path, PathBuf};
use std::sync::Arc;

use coseg_geometry::{Shape, TriangleMesh, oversampling_count};
use coseg_store::SegmentationKind;

use crate::IngestError;
use crate::formats::complementme::{self, ComplementMe};
use crate::formats::{self, extension, labels_txt, points, seg};

/// The collection layouts `coseg ingest --format` and a job's `[input] format` accept (one
/// enum for the command line and job files: the names are the same in both).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Format {
    /// `shapes/<id>.off` + `gt/<id>.seg` (one label per face).
    Coseg,
    /// `<Category>/<id>.off` + `<id>_labels.txt`.
    LabeledPsb,
    /// `off/<id>.off` + `seg/<id>/<id>_<k>.seg`: several human segmentations per mesh.
    Psb,
    /// ShapeNet part v0 or v0_normal, found through `synsetoffset2category.txt`.
    ShapenetPart,
    /// ComplementMe component arrays per synset.
    #[value(name = "complementme")]
    #[serde(rename = "complementme")]
    ComplementMe,
    /// A folder per shape holding one mesh per component.
    Components,
    /// A folder of unlabeled meshes (category = folder name).
    Meshes,
    /// MeshCNN's copies of the COSEG sets: `<set>/{train,test}/<stem>.obj` +
    /// `<set>/seg/<stem>.eseg` (one label per edge; category = set folder).
    Meshcnn,
}

impl Format {
    pub const ALL: [Format; 8] = [
        Format::Coseg,
        Format::LabeledPsb,
        Format::Psb,
        Format::ShapenetPart,
        Format::ComplementMe,
        Format::Components,
        Format::Meshes,
        Format::Meshcnn,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Format::Coseg => "coseg",
            Format::LabeledPsb => "labeled-psb",
            Format::Psb => "psb",
            Format::ShapenetPart => "shapenet-part",
            Format::ComplementMe => "complementme",
            Format::Components => "components",
            Format::Meshes => "meshes",
            Format::Meshcnn => "meshcnn",
        }
    }

    pub fn parse(text: &str) -> Option<Format> {
        Format::ALL.into_iter().find(|f| f.name().eq_ignore_ascii_case(text))
    }
}

/// The Princeton Segmentation Benchmark's categories, 20 consecutive model ids each from 1.
pub const PSB_CATEGORIES: [&str; 20] = [
    "Human",
    "Cup",
    "Glasses",
    "Airplane",
    "Ant",
    "Chair",
    "Octopus",
    "Table",
    "Teddy",
    "Hand",
    "Plier",
    "Fish",
    "Bird",
    "Spring",
    "Armadillo",
    "Bust",
    "Mech",
    "Bearing",
    "Vase",
    "FourLeg",
];

/// The PSB category of a model id (1–20 Human, 21–40 Cup, …, 381–400 FourLeg).
pub fn psb_category(id: u32) -> Option<&'static str> {
    let index = id.checked_sub(1)? / 20;
    PSB_CATEGORIES.get(index as usize).copied()
}

/// A COSEG set's optional names of its labels (`coseg_ingest::formats::seg::read_part_names`).
pub const PART_NAMES_FILE: &str = "part_names.txt";

/// A segmentation as a source gives it: one label per element (face or point).
#[derive(Debug, Clone, PartialEq)]
pub struct ElementSegmentation {
    pub id: String,
    pub kind: SegmentationKind,
    pub labels: Vec<i32>,
    pub names: Option<Vec<String>>,
}

/// A shape read from its files, not yet sampled.
#[derive(Debug, Clone)]
pub struct LoadedShape {
    pub shape: Shape,
    pub segmentations: Vec<ElementSegmentation>,
}

#[derive(Debug, Clone)]
enum LabelFile {
    Seg {
        file: PathBuf,
        id: String,
        kind: SegmentationKind,
        /// The names in the set's `part_names.txt`, where it has one (read once per set).
        names: Option<Vec<String>>,
    },
    LabelsTxt {
        file: PathBuf,
    },
    /// MeshCNN's labels per edge, turned into labels per face.
    Eseg {
        file: PathBuf,
    },
}

#[derive(Debug, Clone)]
enum Loader {
    Mesh {
        file: PathBuf,
        labels: Vec<LabelFile>,
    },
    ShapenetV0 {
        pts: PathBuf,
        seg: Option<PathBuf>,
    },
    ShapenetNormal {
        txt: PathBuf,
    },
    ComplementMe {
        data: Arc<ComplementMe>,
        md5: String,
    },
    Components {
        files: Vec<PathBuf>,
    },
    /// Found, but unusable; loading reports why (so `--on-error skip` can go on).
    Invalid {
        path: PathBuf,
        reason: String,
    },
}

/// One shape of a collection, found but not yet read.
#[derive(Debug, Clone)]
pub struct SourceShape {
    pub category: String,
    pub shape_id: String,
    /// The shape's main file.
    pub uri: String,
    /// The benchmark split (`train`, `val`, `test`) where the collection defines one.
    pub split: Option<String>,
    loader: Loader,
    /// Files of the collection that discovery read for this shape's records (a set's part
    /// names, ShapeNet's index and splits), beside the ones its loader reads.
    collection_files: Vec<PathBuf>,
}

fn list_dir(dir: &Path) -> Result<Vec<PathBuf>, IngestError> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| IngestError::io(dir, e))?
        .map(|e| e.map(|e| e.path()).map_err(|err| IngestError::io(dir, err)))
        .collect::<Result<_, _>>()?;
    entries.sort();
    Ok(entries)
}

fn stem(path: &Path) -> String {
    path.file_stem().and_then(|s| s.to_str()).unwrap_or("").to_string()
}

fn folder_name(path: &Path) -> String {
    let absolute = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    absolute.file_name().and_then(|s| s.to_str()).unwrap_or("shapes").to_string()
}

/// Numeric ids sort as numbers (2 before 10), others as text.
fn id_order(a: &SourceShape, b: &SourceShape) -> std::cmp::Ordering {
    let key = |s: &SourceShape| (s.category.to_lowercase(), s.shape_id.parse::<u64>().ok(), s.shape_id.clone());
    key(a).cmp(&key(b))
}

/// Finds every shape of a collection. Cheap: lists folders, reads no shape.
pub fn discover(format: Format, input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    if !input.is_dir() {
        return Err(IngestError::layout(input, "not a folder"));
    }
    let mut shapes = match format {
        Format::Coseg => discover_coseg(input)?,
        Format::LabeledPsb => discover_labeled_psb(input)?,
        Format::Psb => discover_psb(input)?,
        Format::ShapenetPart => discover_shapenet(input)?,
        Format::ComplementMe => discover_complementme(input)?,
        Format::Components => discover_components(input)?,
        Format::Meshes => discover_meshes(input)?,
        Format::Meshcnn => discover_meshcnn(input)?,
    };
    shapes.sort_by(id_order);
    Ok(shapes)
}

/// The collection's set folders: `input` itself when it is one, else the folders in it that
/// are; none is an error saying what was expected.
fn set_folders(input: &Path, is_set: impl Fn(&Path) -> bool, expected: &str) -> Result<Vec<PathBuf>, IngestError> {
    let sets: Vec<PathBuf> = if is_set(input) {
        vec![input.to_path_buf()]
    } else {
        list_dir(input)?.into_iter().filter(|d| is_set(d)).collect()
    };
    if sets.is_empty() {
        return Err(IngestError::layout(input, expected));
    }
    Ok(sets)
}

fn discover_coseg(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let sets = set_folders(
        input,
        |d| d.join("shapes").is_dir(),
        "no COSEG set here (expected shapes/ and gt/, or folders holding them)",
    )?;
    let mut out = Vec::new();
    for set in sets {
        let category = folder_name(&set);
        let names_file = set.join(PART_NAMES_FILE);
        let names = if names_file.is_file() { Some(seg::read_part_names(&names_file)?) } else { None };
        for file in list_dir(&set.join("shapes"))? {
            if !formats::is_shape_file(&file) {
                continue;
            }
            let gt = set.join("gt").join(format!("{}.seg", stem(&file)));
            let label = LabelFile::Seg {
                file: gt.clone(),
                id: "gt".into(),
                kind: SegmentationKind::GroundTruth,
                names: names.clone(),
            };
            let mut shape = SourceShape::labelled_mesh(&category, file, gt, label, "ground-truth file is missing");
            if names.is_some() {
                shape.collection_files.push(names_file.clone());
            }
            out.push(shape);
        }
    }
    Ok(out)
}

/// A MeshCNN set folder, or a folder of them; the splits `train` and `test` where present.
fn discover_meshcnn(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let sets = set_folders(
        input,
        |d| d.join("seg").is_dir() && MESHCNN_SPLITS.iter().any(|s| d.join(s).is_dir()),
        "no MeshCNN set here (expected seg/ and train/ or test/, or folders holding them)",
    )?;
    let mut out = Vec::new();
    for set in sets {
        let category = folder_name(&set);
        for split in MESHCNN_SPLITS {
            let dir = set.join(split);
            if !dir.is_dir() {
                continue;
            }
            for file in list_dir(&dir)?.into_iter().filter(|f| extension(f) == "obj") {
                let eseg = formats::eseg::eseg_path(&file).unwrap_or_else(|| set.join("seg"));
                let label = LabelFile::Eseg { file: eseg.clone() };
                let mut shape = SourceShape::labelled_mesh(&category, file, eseg, label, "edge label file is missing");
                shape.split = Some(split.to_string());
                out.push(shape);
            }
        }
    }
    Ok(out)
}

/// The split folders of a MeshCNN set.
const MESHCNN_SPLITS: [&str; 2] = ["train", "test"];

fn discover_labeled_psb(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let has_off = |d: &Path| list_dir(d).map(|e| e.iter().any(|f| extension(f) == "off")).unwrap_or(false);
    let dirs: Vec<PathBuf> = if has_off(input) {
        vec![input.to_path_buf()]
    } else {
        list_dir(input)?.into_iter().filter(|d| d.is_dir() && has_off(d)).collect()
    };
    if dirs.is_empty() {
        return Err(IngestError::layout(input, "no Labeled PSB category here (expected <id>.off and <id>_labels.txt)"));
    }
    let mut out = Vec::new();
    for dir in dirs {
        let category = folder_name(&dir);
        for file in list_dir(&dir)?.into_iter().filter(|f| extension(f) == "off") {
            let labels = dir.join(format!("{}_labels.txt", stem(&file)));
            let label = LabelFile::LabelsTxt { file: labels.clone() };
            out.push(SourceShape::labelled_mesh(&category, file, labels, label, "labels file is missing"));
        }
    }
    Ok(out)
}

fn discover_psb(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let off_dir = input.join("off");
    if !off_dir.is_dir() {
        return Err(IngestError::layout(input, "no PSB collection here (expected off/ and seg/)"));
    }
    let mut out = Vec::new();
    for file in list_dir(&off_dir)?.into_iter().filter(|f| extension(f) == "off") {
        let id = stem(&file);
        let category = id.parse::<u32>().ok().and_then(psb_category);
        let seg_dir = input.join("seg").join(&id);
        let loader = match category {
            None => Loader::Invalid { path: file.clone(), reason: format!("'{id}' is not a PSB model id (1–400)") },
            Some(_) if !seg_dir.is_dir() => {
                Loader::Invalid { path: seg_dir.clone(), reason: "no segmentations".into() }
            }
            Some(_) => {
                let mut segs: Vec<(u64, PathBuf)> = list_dir(&seg_dir)?
                    .into_iter()
                    .filter(|f| extension(f) == "seg")
                    .map(|f| {
                        let k = stem(&f).rsplit('_').next().and_then(|k| k.parse().ok()).unwrap_or(u64::MAX);
                        (k, f)
                    })
                    .collect();
                segs.sort();
                let labels = segs
                    .into_iter()
                    .map(|(k, file)| LabelFile::Seg {
                        file,
                        id: format!("human-{k}"),
                        kind: SegmentationKind::Human,
                        names: None,
                    })
                    .collect();
                Loader::Mesh { file: file.clone(), labels }
            }
        };
        out.push(SourceShape::new(category.unwrap_or("unknown"), id, file.display().to_string(), loader));
    }
    Ok(out)
}

/// `synsetoffset2category.txt`: `Name<TAB>synset` per line.
pub fn read_synset_names(file: &Path) -> Result<Vec<(String, String)>, IngestError> {
    let text = crate::text::read_text(file)?;
    let mut out = Vec::new();
    for (line, content) in crate::text::content_lines(&text) {
        let tokens: Vec<&str> = content.split_whitespace().collect();
        if tokens.len() != 2 {
            return Err(IngestError::parse(file, Some(line), "expected 'Category<TAB>synset'"));
        }
        out.push((tokens[0].to_string(), tokens[1].to_string()));
    }
    Ok(out)
}

fn discover_shapenet(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let index = input.join("synsetoffset2category.txt");
    if !index.is_file() {
        return Err(IngestError::layout(input, "no ShapeNet part collection here (no synsetoffset2category.txt)"));
    }
    let (splits, split_files) = read_shapenet_splits(&input.join("train_test_split"))?;
    let collection_files: Vec<PathBuf> = std::iter::once(index.clone()).chain(split_files).collect();
    let mut out = Vec::new();
    for (name, synset) in read_synset_names(&index)? {
        let dir = input.join(&synset);
        if !dir.is_dir() {
            continue; // The index lists all 16 categories; a copy may hold only some.
        }
        if dir.join("points").is_dir() {
            for pts in list_dir(&dir.join("points"))?.into_iter().filter(|f| extension(f) == "pts") {
                let id = stem(&pts);
                let seg = dir.join("points_label").join(format!("{id}.seg"));
                let loader = Loader::ShapenetV0 { pts: pts.clone(), seg: seg.is_file().then_some(seg) };
                out.push(SourceShape::new(&name, id, pts.display().to_string(), loader));
            }
        } else {
            for txt in list_dir(&dir)?.into_iter().filter(|f| extension(f) == "txt") {
                let loader = Loader::ShapenetNormal { txt: txt.clone() };
                out.push(SourceShape::new(&name, stem(&txt), txt.display().to_string(), loader));
            }
        }
        for shape in out.iter_mut().filter(|s| s.category == name) {
            shape.split = splits.get(&(synset.clone(), shape.shape_id.clone())).cloned();
            shape.collection_files = collection_files.clone();
        }
    }
    Ok(out)
}

/// `train_test_split/shuffled_<split>_file_list.json`: JSON lists of
/// `"shape_data/<synset>/<id>"`. Returns (synset, id) → split, empty when there is no folder,
/// and the files read.
pub fn read_shapenet_splits(dir: &Path) -> Result<(ShapenetSplits, Vec<PathBuf>), IngestError> {
    let mut splits = ShapenetSplits::new();
    let mut read = Vec::new();
    if !dir.is_dir() {
        return Ok((splits, read));
    }
    for file in list_dir(dir)?.into_iter().filter(|f| extension(f) == "json") {
        let name = stem(&file);
        let Some(split) = name.strip_prefix("shuffled_").and_then(|n| n.strip_suffix("_file_list")) else {
            continue;
        };
        read.push(file.clone());
        let text = crate::text::read_text(&file)?;
        let entries: Vec<String> = serde_json::from_str(&text).map_err(|e| {
            IngestError::parse(
                &file,
                Some(e.line()),
                format!("expected a JSON list of \"shape_data/<synset>/<id>\": {e}"),
            )
        })?;
        for entry in entries {
            let mut parts = entry.rsplit('/');
            if let (Some(id), Some(synset)) = (parts.next(), parts.next()) {
                splits.insert((synset.to_string(), id.to_string()), split.to_string());
            }
        }
    }
    Ok((splits, read))
}

/// ShapeNet part's split of each shape: (synset, id) → `train`, `val` or `test`.
pub type ShapenetSplits = std::collections::HashMap<(String, String), String>;

fn discover_complementme(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let dirs = set_folders(
        input,
        |d| d.join(complementme::POINT_CLOUDS).is_file(),
        &format!("no ComplementMe components here (no {})", complementme::POINT_CLOUDS),
    )?;
    let mut out = Vec::new();
    for dir in dirs {
        let data = Arc::new(ComplementMe::open(&dir)?);
        let category = folder_name(&dir);
        for md5 in data.shape_ids() {
            out.push(SourceShape::new(
                &category,
                md5.to_string(),
                format!("{}#{md5}", dir.join(complementme::POINT_CLOUDS).display()),
                Loader::ComplementMe { data: data.clone(), md5: md5.to_string() },
            ));
        }
    }
    Ok(out)
}

/// The component meshes of one shape folder, in the order ingest reads them.
fn component_files(dir: &Path) -> Result<Vec<PathBuf>, IngestError> {
    Ok(list_dir(dir)?.into_iter().filter(|f| formats::is_shape_file(f)).collect())
}

/// Component meshes merged into one mesh, with each face's component index.
fn merge_components(files: &[PathBuf]) -> Result<(TriangleMesh, Vec<u32>), IngestError> {
    let mut parts: Vec<TriangleMesh> = Vec::with_capacity(files.len());
    for file in files {
        match formats::read_shape(file)? {
            Shape::Mesh(m) => parts.push(m),
            Shape::Cloud(_) => {
                return Err(IngestError::parse(file, None, "a component must be a mesh, this is a point cloud"));
            }
        }
    }
    Ok(TriangleMesh::merge(&parts))
}

/// A component folder's merged mesh, as ingest built it.
pub(crate) fn component_mesh(dir: &Path) -> Result<(TriangleMesh, Vec<u32>), IngestError> {
    merge_components(&component_files(dir)?)
}

fn discover_components(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let category = folder_name(input);
    let mut out = Vec::new();
    for dir in list_dir(input)?.into_iter().filter(|d| d.is_dir()) {
        let files = component_files(&dir)?;
        if files.is_empty() {
            continue;
        }
        out.push(SourceShape::new(
            &category,
            folder_name(&dir),
            dir.display().to_string(),
            Loader::Components { files },
        ));
    }
    if out.is_empty() {
        return Err(IngestError::layout(input, "no component folders here (expected <shape>/<component>.off|obj|ply)"));
    }
    Ok(out)
}

fn discover_meshes(input: &Path) -> Result<Vec<SourceShape>, IngestError> {
    let mut out = Vec::new();
    let mut add_folder = |dir: &Path| -> Result<(), IngestError> {
        let category = folder_name(dir);
        for file in list_dir(dir)?.into_iter().filter(|f| f.is_file() && formats::is_shape_file(f)) {
            out.push(SourceShape::new(
                &category,
                stem(&file),
                file.display().to_string(),
                Loader::Mesh { file, labels: Vec::new() },
            ));
        }
        Ok(())
    };
    add_folder(input)?;
    for dir in list_dir(input)?.into_iter().filter(|d| d.is_dir()) {
        add_folder(&dir)?;
    }
    if out.is_empty() {
        return Err(IngestError::layout(input, "no .off, .obj or .ply files here or one folder down"));
    }
    Ok(out)
}

impl SourceShape {
    fn new(category: &str, shape_id: String, uri: String, loader: Loader) -> Self {
        Self { category: category.to_string(), shape_id, uri, split: None, loader, collection_files: Vec::new() }
    }

    /// Every file this shape's records are made from: its mesh or cloud, its label files and
    /// the collection's files read for it, so that a job can tell whether its dataset is
    /// still what its inputs make (a file of another category's shapes is not among them).
    /// An invalid shape names the file it lacks or cannot use.
    pub fn files(&self) -> Vec<PathBuf> {
        let mut files = match &self.loader {
            Loader::Invalid { path, .. } => vec![path.clone()],
            Loader::Mesh { file, labels } => std::iter::once(file.clone())
                .chain(labels.iter().map(|l| match l {
                    LabelFile::Seg { file, .. } | LabelFile::LabelsTxt { file } | LabelFile::Eseg { file } => {
                        file.clone()
                    }
                }))
                .collect(),
            Loader::ShapenetV0 { pts, seg } => std::iter::once(pts.clone()).chain(seg.clone()).collect(),
            Loader::ShapenetNormal { txt } => vec![txt.clone()],
            Loader::ComplementMe { data, .. } => data.files(),
            Loader::Components { files } => files.clone(),
        };
        files.extend(self.collection_files.iter().cloned());
        files
    }

    /// A mesh whose one label file sits beside it; a missing label file makes the shape
    /// invalid (reported when it is loaded), not the whole collection.
    fn labelled_mesh(category: &str, file: PathBuf, label_path: PathBuf, label: LabelFile, missing: &str) -> Self {
        let loader = if label_path.is_file() {
            Loader::Mesh { file: file.clone(), labels: vec![label] }
        } else {
            Loader::Invalid { path: label_path, reason: missing.to_string() }
        };
        Self::new(category, stem(&file), file.display().to_string(), loader)
    }

    /// Reads the shape and its segmentations, checking every label count.
    pub fn load(&self, points_hint: usize) -> Result<LoadedShape, IngestError> {
        match &self.loader {
            Loader::Invalid { path, reason } => Err(IngestError::layout(path, reason.clone())),
            Loader::Mesh { file, labels } => {
                let shape = formats::read_shape(file)?;
                let count = shape.element_count();
                let what = if matches!(shape, Shape::Mesh(_)) { "faces" } else { "points" };
                let segmentations = labels
                    .iter()
                    .map(|l| match l {
                        LabelFile::Seg { file, id, kind, names } => Ok(ElementSegmentation {
                            id: id.clone(),
                            kind: *kind,
                            labels: seg::read_seg(file, count, what)?,
                            names: names.clone(),
                        }),
                        LabelFile::Eseg { file: eseg } => {
                            let Shape::Mesh(mesh) = &shape else {
                                return Err(IngestError::parse(file, None, "MeshCNN edge labels need a mesh"));
                            };
                            let edges = formats::eseg::meshcnn_edges(file, mesh)?;
                            let edge_labels = formats::eseg::read_eseg(eseg, &edges)?;
                            Ok(ElementSegmentation {
                                id: "gt".into(),
                                kind: SegmentationKind::GroundTruth,
                                labels: formats::eseg::face_labels_from_edges(&edges, &edge_labels, count),
                                names: None,
                            })
                        }
                        LabelFile::LabelsTxt { file } => {
                            let (labels, names) = labels_txt::read_labels_txt(file, count)?;
                            Ok(ElementSegmentation {
                                id: "gt".into(),
                                kind: SegmentationKind::GroundTruth,
                                labels,
                                names: Some(names),
                            })
                        }
                    })
                    .collect::<Result<_, IngestError>>()?;
                Ok(LoadedShape { shape, segmentations })
            }
            Loader::ShapenetV0 { pts, seg: seg_file } => {
                let cloud = points::read_pts(pts)?;
                let segmentations = match seg_file {
                    Some(f) => vec![ElementSegmentation {
                        id: "gt".into(),
                        kind: SegmentationKind::GroundTruth,
                        labels: seg::read_seg(f, cloud.points.len(), "points")?,
                        names: None,
                    }],
                    None => Vec::new(),
                };
                Ok(LoadedShape { shape: Shape::Cloud(cloud), segmentations })
            }
            Loader::ShapenetNormal { txt } => {
                let (cloud, labels) = points::read_normal_txt(txt)?;
                Ok(LoadedShape {
                    shape: Shape::Cloud(cloud),
                    segmentations: vec![ElementSegmentation {
                        id: "gt".into(),
                        kind: SegmentationKind::GroundTruth,
                        labels,
                        names: None,
                    }],
                })
            }
            Loader::ComplementMe { data, md5 } => {
                let (cloud, labels) = data.shape_cloud(md5, oversampling_count(points_hint))?;
                Ok(LoadedShape {
                    shape: Shape::Cloud(cloud),
                    segmentations: vec![ElementSegmentation {
                        id: "components".into(),
                        kind: SegmentationKind::Component,
                        labels,
                        names: None,
                    }],
                })
            }
            Loader::Components { files } => {
                let (mesh, face_part) = merge_components(files)?;
                let names = files.iter().map(|f| stem(f)).collect();
                Ok(LoadedShape {
                    shape: Shape::Mesh(mesh),
                    segmentations: vec![ElementSegmentation {
                        id: "components".into(),
                        kind: SegmentationKind::Component,
                        labels: face_part.into_iter().map(|p| p as i32).collect(),
                        names: Some(names),
                    }],
                })
            }
        }
    }
}
