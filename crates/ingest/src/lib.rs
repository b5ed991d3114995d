//! Ingest: reads shape collections in their own layouts (COSEG, Labeled PSB, PSB, ShapeNet
//! part, ComplementMe, per-component meshes, plain mesh folders), samples every shape to a
//! fixed number of points and writes the shapes and segmentations tables.
//!
//! ```
//! use coseg_ingest::{ingest, Format, IngestOptions};
//! use coseg_store::{Dataset, Location};
//!
//! // A COSEG-layout set with one tetrahedron whose four faces carry labels 1,1,2,2.
//! let dir = tempfile::tempdir()?;
//! let set = dir.path().join("tetra");
//! coseg_ingest::formats::off::write_off(
//!     &set.join("shapes/1.off"),
//!     &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
//!     &[vec![0, 2, 1], vec![0, 1, 3], vec![0, 3, 2], vec![1, 2, 3]],
//! )?;
//! coseg_ingest::formats::seg::write_seg(&set.join("gt/1.seg"), &[1, 1, 2, 2])?;
//!
//! let out = Location::parse("memory://ingest-doc/out")?;
//! let options = IngestOptions { points: 256, ..IngestOptions::default() };
//! let summary = ingest(Format::Coseg, &set, &out, &options, &mut |_| {})?;
//! assert_eq!((summary.shapes, summary.points), (1, 256));
//!
//! let segmentations = Dataset::open(&out)?.read_segmentations("tetra")?;
//! assert!(segmentations[0].point_labels.iter().all(|&l| l == 1 || l == 2));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod collections;
mod error;
pub mod formats;
mod text;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use coseg_geometry::{derive_seed, sample_shape};
use coseg_store::{DatasetWriter, Location, Manifest, SegmentationKind, SegmentationRecord, ShapeRecord, SkippedInput};
use rayon::prelude::*;

pub use collections::{ElementSegmentation, Format, LoadedShape, SourceShape, discover, psb_category};
pub use error::IngestError;
pub use formats::eseg::face_labels_from_edges;

/// What to do with an input that cannot be read (`coseg ingest --on-error`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OnError {
    /// Stop at the first bad input, writing nothing; the output location keeps what it had.
    #[default]
    Fail,
    /// Record each bad input and its reason in the output's manifest, and go on.
    Skip,
}

#[derive(Debug, Clone)]
pub struct IngestOptions {
    /// Points per shape (default 2048).
    pub points: usize,
    /// Seed of the sampling; each shape's own seed derives from it and the shape's name.
    pub seed: u64,
    pub on_error: OnError,
    /// Only these categories (matched case-insensitively); all when empty.
    pub categories: Vec<String>,
    /// Only shapes of this benchmark split (ShapeNet part's `train_test_split`).
    pub split: Option<String>,
    /// Region counts of the label-free over-segmentations added to every mesh
    /// (`coseg_geometry::oversegment`, one segmentation `geometric-<n>` per count): part
    /// prior training data for a category that has meshes but no person's segmentations.
    pub geometric_parts: Vec<usize>,
}

impl Default for IngestOptions {
    fn default() -> Self {
        Self {
            points: 2048,
            seed: 0,
            on_error: OnError::Fail,
            categories: Vec::new(),
            split: None,
            geometric_parts: Vec::new(),
        }
    }
}

/// Progress of an ingest, for a progress bar.
#[derive(Debug, Clone)]
pub enum IngestProgress {
    /// The number of shapes that will be read.
    Found(usize),
    /// One shape done (`ok = false`: skipped).
    Shape { shape_id: String, ok: bool },
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct IngestSummary {
    pub shapes: usize,
    /// Points per shape.
    pub points: usize,
    pub segmentations: usize,
    /// Shapes per category.
    pub categories: BTreeMap<String, usize>,
    pub skipped: Vec<SkippedInput>,
}

/// Shapes processed together: enough to keep both cores busy, few enough that memory
/// stays flat however large the collection is.
const CHUNK: usize = 32;

/// The shapes of a collection that `ingest` reads with these options (its categories and
/// split), in the order it reads them; none is an error saying what the collection has.
pub fn select(format: Format, input: &Path, options: &IngestOptions) -> Result<Vec<SourceShape>, IngestError> {
    select_from(discover(format, input)?, format, input, options)
}

/// [`select`] from the shapes `discover` found in `input` already: a caller that looked at
/// the collection first (the categories it has) does not read it again.
pub fn select_from(
    mut sources: Vec<SourceShape>,
    format: Format,
    input: &Path,
    options: &IngestOptions,
) -> Result<Vec<SourceShape>, IngestError> {
    if !options.categories.is_empty() {
        let available = category_names(&sources);
        sources.retain(|s| options.categories.iter().any(|c| c.eq_ignore_ascii_case(&s.category)));
        if sources.is_empty() {
            return Err(IngestError::layout(
                input,
                format!(
                    "no shapes of {} here (categories found: {})",
                    options.categories.join(", "),
                    available.join(", ")
                ),
            ));
        }
    }
    if let Some(split) = &options.split {
        let before = sources.len();
        sources.retain(|s| s.split.as_deref().is_some_and(|x| x.eq_ignore_ascii_case(split)));
        if sources.is_empty() {
            return Err(IngestError::layout(
                input,
                format!("none of the {before} shapes is in split '{split}' (splits come from train_test_split/)"),
            ));
        }
    }
    if sources.is_empty() {
        return Err(IngestError::layout(input, format!("no {} shapes found", format.name())));
    }
    Ok(sources)
}

/// The categories of `sources` (as `discover` orders them), each once.
pub fn category_names(sources: &[SourceShape]) -> Vec<String> {
    let mut names: Vec<String> = sources.iter().map(|s| s.category.clone()).collect();
    names.dedup();
    names
}

/// Every file the `selected` shapes are made from, sorted: what a job fingerprints to tell
/// whether its dataset is still what its inputs make. Files of categories or splits
/// [`select`] left out are not among them.
pub fn files_of(selected: &[SourceShape]) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = selected.iter().flat_map(SourceShape::files).collect();
    files.sort();
    files.dedup();
    files
}

/// Reads one collection into a dataset at `out` (see `coseg_store::Dataset`).
pub fn ingest(
    format: Format,
    input: &Path,
    out: &Location,
    options: &IngestOptions,
    progress: &mut dyn FnMut(IngestProgress),
) -> Result<IngestSummary, IngestError> {
    ingest_selected(&select(format, input, options)?, format, input, out, options, progress)
}

/// [`ingest`] of the shapes [`select`] chose from `input` with the same `options`.
pub fn ingest_selected(
    sources: &[SourceShape],
    format: Format,
    input: &Path,
    out: &Location,
    options: &IngestOptions,
    progress: &mut dyn FnMut(IngestProgress),
) -> Result<IngestSummary, IngestError> {
    progress(IngestProgress::Found(sources.len()));
    let mut writer = DatasetWriter::create(out)?;
    let mut summary = IngestSummary { points: options.points, ..Default::default() };
    for chunk in sources.chunks(CHUNK) {
        let results: Vec<Result<(ShapeRecord, Vec<SegmentationRecord>), IngestError>> =
            chunk.par_iter().map(|source| sample_source(source, options)).collect();
        for (source, result) in chunk.iter().zip(results) {
            match result {
                Ok((shape, segmentations)) => {
                    *summary.categories.entry(shape.category.clone()).or_default() += 1;
                    summary.shapes += 1;
                    summary.segmentations += segmentations.len();
                    writer.add_shape(shape)?;
                    for s in segmentations {
                        writer.add_segmentation(s)?;
                    }
                    progress(IngestProgress::Shape { shape_id: source.shape_id.clone(), ok: true });
                }
                Err(e) if options.on_error == OnError::Skip => {
                    tracing::warn!("skipping {}: {e}", source.uri);
                    summary.skipped.push(SkippedInput {
                        category: source.category.clone(),
                        input: source.uri.clone(),
                        reason: e.to_string(),
                    });
                    progress(IngestProgress::Shape { shape_id: source.shape_id.clone(), ok: false });
                }
                Err(e) => {
                    writer.abort()?;
                    return Err(e);
                }
            }
        }
    }
    if summary.shapes == 0 {
        writer.abort()?;
        return Err(IngestError::layout(
            input,
            format!("every one of the {} shapes was skipped", summary.skipped.len()),
        ));
    }
    let manifest = Manifest {
        skipped: summary.skipped.clone(),
        produced_by: serde_json::json!({
            "stage": "ingest",
            "format": format.name(),
            "input": input.display().to_string(),
            "points": options.points,
            "seed": options.seed,
            "split": options.split,
            "geometric_parts": options.geometric_parts,
        }),
        ..Default::default()
    };
    writer.commit(manifest)?;
    Ok(summary)
}

/// Reads the geometry a stored shape was sampled from, by its `source_uri`: a mesh file
/// (`.off`, `.obj`, `.ply`), a ShapeNet part cloud (`.pts`, or `.txt` with normals), or a
/// folder of component meshes (merged as at ingest). Labels travel back to its elements.
pub fn read_source_geometry(uri: &str) -> Result<coseg_geometry::Shape, IngestError> {
    let path = Path::new(uri);
    if path.is_dir() {
        return collections::component_mesh(path).map(|(mesh, _)| coseg_geometry::Shape::Mesh(mesh));
    }
    match formats::extension(path).as_str() {
        "pts" => formats::points::read_pts(path).map(coseg_geometry::Shape::Cloud),
        "txt" => formats::points::read_normal_txt(path).map(|(cloud, _)| coseg_geometry::Shape::Cloud(cloud)),
        _ => formats::read_shape(path),
    }
}

/// The MeshCNN labels per edge of a mesh read from `uri` (`<set>/<split>/<stem>.obj`, its
/// labels in `<set>/seg/<stem>.eseg`), with the mesh's edges in MeshCNN's order.
pub fn read_source_edge_labels(
    uri: &str,
    mesh: &coseg_geometry::TriangleMesh,
) -> Result<(coseg_geometry::MeshEdges, Vec<i32>), IngestError> {
    let path = Path::new(uri);
    let eseg = formats::eseg::eseg_path(path)
        .filter(|f| f.is_file())
        .ok_or_else(|| IngestError::layout(path, "no MeshCNN edge labels (<set>/seg/<stem>.eseg) beside this mesh"))?;
    let edges = formats::eseg::meshcnn_edges(path, mesh)?;
    let labels = formats::eseg::read_eseg(&eseg, &edges)?;
    Ok((edges, labels))
}

/// Loads one shape, samples it and maps its per-element labels to the sampled points.
pub fn sample_source(
    source: &SourceShape,
    options: &IngestOptions,
) -> Result<(ShapeRecord, Vec<SegmentationRecord>), IngestError> {
    let mut loaded = source.load(options.points)?;
    if let (coseg_geometry::Shape::Mesh(mesh), false) = (&loaded.shape, options.geometric_parts.is_empty()) {
        let adjacency = coseg_geometry::FaceAdjacency::of(mesh);
        let cuts = coseg_geometry::oversegment(mesh, &adjacency, &options.geometric_parts);
        for (&parts, labels) in options.geometric_parts.iter().zip(cuts) {
            loaded.segmentations.push(ElementSegmentation {
                id: format!("geometric-{parts}"),
                kind: SegmentationKind::Geometric,
                labels: labels.into_iter().map(|l| l as i32).collect(),
                names: None,
            });
        }
    }
    let seed = derive_seed(options.seed, &format!("{}/{}", source.category, source.shape_id));
    let sampled = sample_shape(&loaded.shape, options.points, seed)
        .map_err(|e| IngestError::geometry(Path::new(&source.uri), e))?;
    let shape = ShapeRecord {
        category: source.category.clone(),
        shape_id: source.shape_id.clone(),
        source_uri: source.uri.clone(),
        source_element: sampled.source_element.as_str().to_string(),
        element_count: loaded.shape.element_count() as u32,
        points: sampled.points,
        normals: sampled.normals,
        source_index: sampled.source_index,
        center: sampled.normalization.center,
        scale: sampled.normalization.scale,
        sampling: format!("area+fps n={} seed={}", options.points, options.seed),
        split: source.split.clone(),
    };
    let segmentations = loaded
        .segmentations
        .into_iter()
        .map(|s| SegmentationRecord {
            category: source.category.clone(),
            shape_id: source.shape_id.clone(),
            segmentation_id: s.id,
            kind: s.kind,
            point_labels: shape.source_index.iter().map(|&i| s.labels[i as usize]).collect(),
            element_labels: Some(s.labels),
            label_names: s.names,
            provenance: None,
        })
        .collect();
    Ok((shape, segmentations))
}

#[cfg(test)]
mod tests {
    use super::*;
    use coseg_store::Dataset;

    /// Writes `files` (path under `root`, contents).
    fn write_files(root: &Path, files: &[(&str, &str)]) {
        for (name, text) in files {
            let file = root.join(name);
            std::fs::create_dir_all(file.parent().unwrap()).unwrap();
            std::fs::write(file, text).unwrap();
        }
    }

    fn names_under(root: &Path, files: Vec<PathBuf>) -> Vec<String> {
        files.iter().map(|f| f.strip_prefix(root).unwrap().display().to_string()).collect()
    }

    #[test]
    fn a_selection_is_made_from_its_own_shapes_files_and_the_collection_files_read_for_them() {
        let options = IngestOptions { categories: vec!["chair".into()], ..IngestOptions::default() };
        let chairs = |format: Format, root: &Path| files_of(&select(format, root, &options).unwrap());
        // The PSB: models 101 (a chair) and 141 (a table) in one off/ and seg/.
        let psb = tempfile::tempdir().unwrap();
        let r = psb.path();
        write_files(
            r,
            &[
                ("off/101.off", "OFF"),
                ("off/141.off", "OFF"),
                ("seg/101/101_0.seg", "0"),
                ("seg/101/101_1.seg", "0"),
                ("seg/141/141_0.seg", "0"),
                ("README", ""),
            ],
        );
        assert_eq!(names_under(r, chairs(Format::Psb, r)), ["off/101.off", "seg/101/101_0.seg", "seg/101/101_1.seg"]);
        // A COSEG set: its part names are read for every shape of it.
        let coseg = tempfile::tempdir().unwrap();
        let r = coseg.path();
        write_files(
            r,
            &[
                ("chair/shapes/1.off", "OFF"),
                ("chair/gt/1.seg", "0"),
                ("chair/part_names.txt", "1 back\n"),
                ("table/shapes/1.off", "OFF"),
                ("table/gt/1.seg", "0"),
            ],
        );
        assert_eq!(
            names_under(r, chairs(Format::Coseg, r)),
            ["chair/gt/1.seg", "chair/part_names.txt", "chair/shapes/1.off"]
        );
        // ShapeNet part: the index and the splits are read for every shape.
        let shapenet = tempfile::tempdir().unwrap();
        let r = shapenet.path();
        write_files(
            r,
            &[
                ("synsetoffset2category.txt", "Chair\t03001627\nTable\t04379243\n"),
                ("train_test_split/shuffled_train_file_list.json", "[\"shape_data/03001627/a\"]"),
                ("03001627/points/a.pts", "0 0 0\n"),
                ("03001627/points_label/a.seg", "1\n"),
                ("04379243/points/b.pts", "0 0 0\n"),
            ],
        );
        assert_eq!(
            names_under(r, chairs(Format::ShapenetPart, r)),
            [
                "03001627/points/a.pts",
                "03001627/points_label/a.seg",
                "synsetoffset2category.txt",
                "train_test_split/shuffled_train_file_list.json"
            ]
        );
        // A shape whose label file is missing names the file it lacks.
        std::fs::remove_file(coseg.path().join("chair/gt/1.seg")).unwrap();
        assert!(chairs(Format::Coseg, coseg.path()).contains(&coseg.path().join("chair/gt/1.seg")));
    }

    /// An L-shaped bracket: a floor slab and a wall rising from its far end, one closed
    /// mesh, so the only valley runs where the wall meets the floor.
    fn bracket() -> (Vec<[f32; 3]>, Vec<Vec<u32>>) {
        // The L profile in (x, z), extruded along y from 0 to 1.
        let profile: [[f32; 2]; 6] = [[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [2.0, 3.0], [2.0, 1.0], [0.0, 1.0]];
        let mut vertices = Vec::new();
        for y in [0.0, 1.0] {
            vertices.extend(profile.iter().map(|p| [p[0], y, p[1]]));
        }
        // Outward normals: side i joins profile edge i at y = 0 and y = 1.
        let mut faces: Vec<Vec<u32>> = (0..6u32).map(|i| vec![i, i + 6, (i + 1) % 6 + 6, (i + 1) % 6]).collect();
        // Each cap in two quads (the profile is not convex): the floor's half, the wall's.
        faces.push(vec![0, 1, 4, 5]);
        faces.push(vec![1, 2, 3, 4]);
        faces.push(vec![6, 11, 10, 7]);
        faces.push(vec![7, 10, 9, 8]);
        (vertices, faces)
    }

    #[test]
    fn geometric_parts_cut_each_mesh_at_its_valleys_into_segmentations_a_prior_trains_on() {
        let dir = tempfile::tempdir().unwrap();
        let set = dir.path().join("brackets");
        let (vertices, faces) = bracket();
        formats::off::write_off(&set.join("a.off"), &vertices, &faces).unwrap();
        let out = Location::parse("memory://ingest-geometric/out").unwrap();
        let options = IngestOptions { points: 512, geometric_parts: vec![2, 1], ..IngestOptions::default() };
        let summary = ingest(Format::Meshes, &set, &out, &options, &mut |_| {}).unwrap();
        assert_eq!(summary.segmentations, 2);
        let segmentations = Dataset::open(&out).unwrap().read_segmentations("brackets").unwrap();
        let ids: Vec<(&str, SegmentationKind)> =
            segmentations.iter().map(|s| (s.segmentation_id.as_str(), s.kind)).collect();
        assert_eq!(
            ids,
            vec![("geometric-2", SegmentationKind::Geometric), ("geometric-1", SegmentationKind::Geometric)]
        );
        let faces_of = |s: &SegmentationRecord| s.element_labels.clone().unwrap();
        // Two regions, the floor's (its bottom, end and top) and the wall's (its top and
        // inner side): the valley between the floor's top and the wall's inner side is cut.
        let two = faces_of(&segmentations[0]);
        assert_eq!(two.len(), faces.len());
        let (floor, wall) = (two[4], two[3]);
        assert_ne!(floor, wall);
        assert_eq!([two[0], two[5]], [floor; 2], "the floor's bottom and end");
        assert_eq!(two[2], wall, "the wall's top");
        assert!(faces_of(&segmentations[1]).iter().all(|&l| l == 0));
        // Points carry their face's region.
        let shape = &Dataset::open(&out).unwrap().read_shapes("brackets").unwrap()[0];
        for (p, &face) in shape.source_index.iter().enumerate() {
            assert_eq!(segmentations[0].point_labels[p], two[face as usize]);
        }
    }
}
