//! A dataset is a folder (on any store) of Parquet parts plus `_manifest.json`:
//!
//! ```text
//! OUT/_manifest.json                                         the commit point
//! OUT/shapes/<category>/<writer>-part-00000.parquet          ShapeRecord rows
//! OUT/segmentations/<category>/<writer>-part-00000.parquet   SegmentationRecord rows
//! ```
//!
//! A writer puts its parts under names of its own (`<writer>` is unique per write) and
//! publishes them by writing the manifest, one atomic put on every store; only then does it
//! remove the parts the manifest no longer lists. Readers trust only the manifest. So a
//! write killed or failed at any step leaves readers the previous dataset or the new one,
//! never a mix, and running it again completes it (and removes what the failed one left).
use std::collections::BTreeMap;

use bytes::Bytes;
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde::{Deserialize, Serialize};

use crate::tables::{segmentations_from_batch, shapes_from_batch};
use crate::{
    CategoryKey, Location, SegmentationRecord, ShapeRecord, StoreError, segmentations_to_batch, shapes_to_batch,
};

/// One label per sampled point of each of some shapes: `(shape id, labels)`.
pub type Labelling = Vec<(String, Vec<i32>)>;

/// Name of the manifest object at a dataset's root.
pub const MANIFEST: &str = "_manifest.json";
/// Where writers before the manifest-commit layout staged their parts; removed on commit.
const LEGACY_STAGING: &str = "_staging";
const TABLES: [&str; 2] = ["shapes", "segmentations"];
/// The layout version this code writes and reads.
const VERSION: u32 = 1;
const SHAPES_PER_PART: usize = 128;
const SEGMENTATIONS_PER_PART: usize = 512;

/// What a dataset holds; the only file a reader trusts for the list of parts.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub format: String,
    pub version: u32,
    /// Keyed by the category's folder name.
    pub categories: BTreeMap<CategoryKey, ManifestCategory>,
    /// Inputs that were skipped (`--on-error skip`), with the reason, for every category
    /// written so far.
    #[serde(default)]
    pub skipped: Vec<SkippedInput>,
    /// How the latest write was produced (ingest format, input, points, seed…); each
    /// category also keeps its own.
    #[serde(default)]
    pub produced_by: serde_json::Value,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ManifestCategory {
    /// The category as its dataset names it (`chairs`, `Chair`, `Cap`…).
    pub name: String,
    pub shapes: usize,
    pub segmentations: usize,
    pub points: usize,
    pub shape_parts: Vec<String>,
    pub segmentation_parts: Vec<String>,
    /// How this category's data was produced.
    #[serde(default)]
    pub produced_by: serde_json::Value,
}

impl ManifestCategory {
    /// Every part of the category, shapes then segmentations.
    pub fn parts(&self) -> impl Iterator<Item = &String> {
        self.shape_parts.iter().chain(&self.segmentation_parts)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedInput {
    /// The category the input would have belonged to.
    #[serde(default)]
    pub category: String,
    pub input: String,
    pub reason: String,
}

fn to_parquet(batch: &arrow::array::RecordBatch, url: &str) -> Result<Bytes, StoreError> {
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let parquet_err = |source| StoreError::Parquet { url: url.to_string(), source };
    let mut writer = ArrowWriter::try_new(Vec::new(), batch.schema(), Some(props)).map_err(parquet_err)?;
    writer.write(batch).map_err(parquet_err)?;
    Ok(Bytes::from(writer.into_inner().map_err(parquet_err)?))
}

/// Decodes a part; with `ids`, only the rows whose `shape_id` is one of them: the filter
/// reads that column first and decodes the others for the matching rows only.
fn from_parquet(
    bytes: Bytes,
    url: &str,
    ids: Option<&std::collections::BTreeSet<String>>,
) -> Result<Vec<arrow::array::RecordBatch>, StoreError> {
    use arrow::array::{Array, AsArray, BooleanArray};
    use parquet::arrow::ProjectionMask;
    use parquet::arrow::arrow_reader::{ArrowPredicateFn, RowFilter};

    let parquet_err = |source| StoreError::Parquet { url: url.to_string(), source };
    let mut builder = ParquetRecordBatchReaderBuilder::try_new(bytes).map_err(parquet_err)?;
    if let Some(ids) = ids {
        let ids = ids.clone();
        let mask = ProjectionMask::columns(builder.parquet_schema(), ["shape_id"]);
        let predicate = ArrowPredicateFn::new(mask, move |batch| {
            let column = batch.column(0);
            let Some(strings) = column.as_string_opt::<i32>() else {
                // Not a string column: keep every row, and let decoding report the schema error.
                return Ok(BooleanArray::from(vec![true; column.len()]));
            };
            Ok(strings.iter().map(|id| Some(id.is_some_and(|id| ids.contains(id)))).collect())
        });
        builder = builder.with_row_filter(RowFilter::new(vec![Box::new(predicate)]));
    }
    let reader = builder.build().map_err(parquet_err)?;
    reader.collect::<Result<Vec<_>, _>>().map_err(|source| StoreError::Arrow { url: url.to_string(), source })
}

/// Writes `rows` as the next part of `table` for a category, under the writer's own name,
/// and records the part's key; nothing is written for no rows. No reader sees the part until
/// a manifest lists it.
fn write_part<T>(
    root: &Location,
    writer: &str,
    (table, key): (&str, &CategoryKey),
    rows: &[T],
    to_batch: fn(&[T]) -> Result<arrow::array::RecordBatch, StoreError>,
    parts: &mut Vec<String>,
) -> Result<(), StoreError> {
    if rows.is_empty() {
        return Ok(());
    }
    let rel = format!("{table}/{key}/{writer}-part-{:05}.parquet", parts.len());
    let bytes = to_parquet(&to_batch(rows)?, root.child(&rel).url())?;
    // Recorded first: a failed put may still have left the object, which `Drop` removes.
    parts.push(rel.clone());
    root.put(&rel, bytes)
}

#[derive(Debug, Default)]
struct CategoryBuffer {
    name: String,
    shapes: Vec<ShapeRecord>,
    segmentations: Vec<SegmentationRecord>,
    entry: ManifestCategory,
}

/// Streams records into a dataset: memory holds at most one part per category.
#[derive(Debug)]
pub struct DatasetWriter {
    root: Location,
    /// This write's own prefix of part names (process and start time).
    writer: String,
    categories: BTreeMap<CategoryKey, CategoryBuffer>,
    /// Set once the manifest put was tried: from then on the parts may be published and
    /// are never removed by this writer.
    published: bool,
}

impl DatasetWriter {
    /// Starts a write into `root`: nothing is visible to readers before `commit`. One writer
    /// per dataset at a time (a commit removes every part its manifest does not list).
    pub fn create(root: &Location) -> Result<Self, StoreError> {
        let nanos =
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0);
        let writer = format!("w{}-{nanos}", std::process::id());
        Ok(Self { root: root.clone(), writer, categories: BTreeMap::new(), published: false })
    }

    fn buffer(&mut self, category: &str) -> (CategoryKey, &mut CategoryBuffer) {
        let key = CategoryKey::of(category);
        let buffer = self
            .categories
            .entry(key.clone())
            .or_insert_with(|| CategoryBuffer { name: category.to_string(), ..Default::default() });
        (key, buffer)
    }

    pub fn add_shape(&mut self, shape: ShapeRecord) -> Result<(), StoreError> {
        let (key, buffer) = self.buffer(&shape.category);
        buffer.entry.points = buffer.entry.points.max(shape.points.len());
        buffer.shapes.push(shape);
        if buffer.shapes.len() >= SHAPES_PER_PART {
            self.flush_shapes(&key)?;
        }
        Ok(())
    }

    pub fn add_segmentation(&mut self, segmentation: SegmentationRecord) -> Result<(), StoreError> {
        let (key, buffer) = self.buffer(&segmentation.category);
        buffer.segmentations.push(segmentation);
        if buffer.segmentations.len() >= SEGMENTATIONS_PER_PART {
            self.flush_segmentations(&key)?;
        }
        Ok(())
    }

    fn flush_shapes(&mut self, key: &CategoryKey) -> Result<(), StoreError> {
        let Some(buffer) = self.categories.get_mut(key) else { return Ok(()) };
        let rows = std::mem::take(&mut buffer.shapes);
        let entry = &mut buffer.entry;
        write_part(&self.root, &self.writer, ("shapes", key), &rows, shapes_to_batch, &mut entry.shape_parts)?;
        entry.shapes += rows.len();
        Ok(())
    }

    fn flush_segmentations(&mut self, key: &CategoryKey) -> Result<(), StoreError> {
        let Some(buffer) = self.categories.get_mut(key) else { return Ok(()) };
        let rows = std::mem::take(&mut buffer.segmentations);
        let entry = &mut buffer.entry;
        let parts = &mut entry.segmentation_parts;
        write_part(&self.root, &self.writer, ("segmentations", key), &rows, segmentations_to_batch, parts)?;
        entry.segmentations += rows.len();
        Ok(())
    }

    /// Writes the remaining parts, then the manifest (the commit point), then removes the
    /// parts no longer listed. Categories written here replace the same categories of an
    /// earlier dataset at this location; other categories are kept.
    pub fn commit(mut self, mut manifest: Manifest) -> Result<Manifest, StoreError> {
        let keys: Vec<CategoryKey> = self.categories.keys().cloned().collect();
        for key in &keys {
            self.flush_shapes(key)?;
            self.flush_segmentations(key)?;
        }
        let mut merged = match self.root.get(MANIFEST)? {
            Some(bytes) => read_manifest(&bytes, self.root.child(MANIFEST).url())?,
            None => Manifest::default(),
        };
        for (key, buffer) in &self.categories {
            let mut entry = buffer.entry.clone();
            entry.name = buffer.name.clone();
            entry.produced_by = manifest.produced_by.clone();
            merged.categories.insert(key.clone(), entry);
        }
        // The skip records of rewritten categories are replaced; the others' are kept.
        let rewritten = |category: &str| {
            let key = CategoryKey::of(category);
            self.categories.contains_key(&key) || manifest.skipped.iter().any(|s| CategoryKey::of(&s.category) == key)
        };
        merged.skipped.retain(|s| !rewritten(&s.category));
        merged.skipped.append(&mut manifest.skipped);
        merged.format = FORMAT.into();
        merged.version = VERSION;
        merged.produced_by = std::mem::take(&mut manifest.produced_by);
        let json = serde_json::to_vec_pretty(&merged)
            .map_err(|source| StoreError::Manifest { url: self.root.url().to_string(), source })?;
        self.published = true;
        self.root.put(MANIFEST, Bytes::from(json))?;
        // Committed. What follows only tidies: a part left by a failure here is listed by no
        // manifest, invisible, and removed by the next commit.
        let _ = remove_unlisted_parts(&self.root, &merged, &keys);
        Ok(merged)
    }

    /// Drops everything written; the location keeps what it had before.
    pub fn abort(mut self) -> Result<(), StoreError> {
        self.remove_own_parts()
    }

    fn remove_own_parts(&mut self) -> Result<(), StoreError> {
        self.published = true;
        for buffer in self.categories.values() {
            for rel in buffer.entry.parts() {
                self.root.delete(rel)?;
            }
        }
        Ok(())
    }
}

impl Drop for DatasetWriter {
    fn drop(&mut self) {
        if !self.published {
            // Best effort: a failed ingest must not leave parts behind (a killed one does;
            // the next commit removes them).
            let _ = self.remove_own_parts();
        }
    }
}

const FORMAT: &str = "coseg-dataset";

fn read_manifest(bytes: &[u8], url: &str) -> Result<Manifest, StoreError> {
    let manifest: Manifest =
        serde_json::from_slice(bytes).map_err(|source| StoreError::Manifest { url: url.to_string(), source })?;
    if manifest.format != FORMAT || manifest.version != VERSION {
        return Err(StoreError::Version {
            url: url.to_string(),
            found: format!("{} version {}", manifest.format, manifest.version),
            expected: format!("{FORMAT} version {VERSION}"),
        });
    }
    Ok(manifest)
}

/// Removes the parts of `keys`' categories that `manifest` does not list (those it replaced,
/// and any a failed or killed writer left), and an old layout's staging area.
fn remove_unlisted_parts(root: &Location, manifest: &Manifest, keys: &[CategoryKey]) -> Result<(), StoreError> {
    for key in keys {
        let listed: std::collections::BTreeSet<&String> =
            manifest.categories.get(key).map(|c| c.parts().collect()).unwrap_or_default();
        for table in TABLES {
            for rel in root.list(&format!("{table}/{key}"))? {
                if !listed.contains(&rel) {
                    root.delete(&rel)?;
                }
            }
        }
    }
    root.delete_all(LEGACY_STAGING)
}

/// A committed dataset, read through its manifest.
#[derive(Debug, Clone)]
pub struct Dataset {
    root: Location,
    manifest: Manifest,
}

impl Dataset {
    pub fn open(root: &Location) -> Result<Self, StoreError> {
        let url = root.child(MANIFEST).url().to_string();
        let bytes = root
            .get(MANIFEST)?
            .ok_or_else(|| StoreError::NotADataset { url: root.url().to_string(), file: MANIFEST.into() })?;
        let manifest = read_manifest(&bytes, &url)?;
        Ok(Self { root: root.clone(), manifest })
    }

    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Copies the dataset to `to` object by object, its manifest last, so that a copy cut
    /// short is no dataset and the next one starts over; does nothing where `to` already
    /// holds this manifest. Returns whether it copied.
    pub fn copy_to(&self, to: &Location) -> Result<bool, StoreError> {
        let manifest = self
            .root
            .get(MANIFEST)?
            .ok_or_else(|| StoreError::NotADataset { url: self.root.url().to_string(), file: MANIFEST.into() })?;
        if to.get(MANIFEST)?.as_ref() == Some(&manifest) {
            return Ok(false);
        }
        // The old manifest goes first: from here until the new one lands, `to` is no dataset.
        to.delete(MANIFEST)?;
        to.delete_all("")?;
        for key in self.root.list("")? {
            if key == MANIFEST {
                continue;
            }
            let bytes = self.root.get(&key)?.ok_or_else(|| StoreError::NotADataset {
                url: self.root.url().to_string(),
                file: format!("{key} (listed, then gone)"),
            })?;
            to.put(&key, bytes)?;
        }
        to.put(MANIFEST, manifest)?;
        Ok(true)
    }

    pub fn location(&self) -> &Location {
        &self.root
    }

    /// Category names as their datasets spell them.
    pub fn categories(&self) -> Vec<String> {
        self.manifest.categories.values().map(|c| c.name.clone()).collect()
    }

    /// Finds a category by name, case-insensitively.
    pub fn category(&self, name: &str) -> Result<&ManifestCategory, StoreError> {
        self.manifest.categories.get(&CategoryKey::of(name)).ok_or_else(|| StoreError::UnknownCategory {
            url: self.root.url().to_string(),
            category: name.to_string(),
            available: self.categories().join(", "),
        })
    }

    /// Decodes `parts` one at a time into `each`; with `ids`, only the rows of those shapes.
    fn read_parts<T>(
        &self,
        parts: &[String],
        ids: Option<&std::collections::BTreeSet<String>>,
        decode: fn(&arrow::array::RecordBatch, &str) -> Result<Vec<T>, StoreError>,
        mut each: impl FnMut(Vec<T>) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        for rel in parts {
            let url = self.root.child(rel).url().to_string();
            let bytes =
                self.root.get(rel)?.ok_or_else(|| StoreError::NotADataset { url: url.clone(), file: rel.clone() })?;
            for batch in from_parquet(bytes, &url, ids)? {
                each(decode(&batch, &url)?)?;
            }
        }
        Ok(())
    }

    /// Calls `each` with the shapes of a category, one part at a time (memory stays flat).
    pub fn for_each_shapes(
        &self,
        category: &str,
        each: impl FnMut(Vec<ShapeRecord>) -> Result<(), StoreError>,
    ) -> Result<(), StoreError> {
        let parts = self.category(category)?.shape_parts.clone();
        self.read_parts(&parts, None, shapes_from_batch, each)
    }

    /// The shapes of the `index`-th shape part of a category (the unit a data-parallel reader
    /// takes: one part's rows at a time, whatever the category's size).
    pub fn read_shape_part(&self, category: &str, index: usize) -> Result<Vec<ShapeRecord>, StoreError> {
        let entry = self.category(category)?;
        let part = entry.shape_parts.get(index).cloned().ok_or_else(|| StoreError::NotADataset {
            url: self.root.url().to_string(),
            file: format!("shape part {index} of {} (it has {})", entry.name, entry.shape_parts.len()),
        })?;
        let mut rows = Vec::new();
        self.read_parts(&[part], None, shapes_from_batch, |some| {
            rows.extend(some);
            Ok(())
        })?;
        Ok(rows)
    }

    /// The shapes of a category whose ids are in `ids`, in the dataset's order. Only their
    /// rows are decoded, so a batch of a large category does not decode the whole category.
    pub fn read_shapes_of(&self, category: &str, ids: &[String]) -> Result<Vec<ShapeRecord>, StoreError> {
        let wanted: std::collections::BTreeSet<String> = ids.iter().cloned().collect();
        self.collect_shapes(category, Some(&wanted))
    }

    pub fn read_shapes(&self, category: &str) -> Result<Vec<ShapeRecord>, StoreError> {
        self.collect_shapes(category, None)
    }

    fn collect_shapes(
        &self,
        category: &str,
        ids: Option<&std::collections::BTreeSet<String>>,
    ) -> Result<Vec<ShapeRecord>, StoreError> {
        let parts = self.category(category)?.shape_parts.clone();
        let mut rows = Vec::new();
        self.read_parts(&parts, ids, shapes_from_batch, |some| {
            rows.extend(some);
            Ok(())
        })?;
        Ok(rows)
    }

    pub fn read_segmentations(&self, category: &str) -> Result<Vec<SegmentationRecord>, StoreError> {
        let parts = self.category(category)?.segmentation_parts.clone();
        let mut all = Vec::new();
        self.read_parts(&parts, None, segmentations_from_batch, |rows| {
            all.extend(rows);
            Ok(())
        })?;
        Ok(all)
    }

    /// The labelling `DATASET[#SEGMENTATION]` names (a dataset's URL, and the id of the
    /// segmentation to take, which may be left out where each shape has one): how commands
    /// and benchmarks are given a labelling.
    pub fn read_labelling_at(spec: &str, category: &str) -> Result<Labelling, StoreError> {
        let (url, segmentation) = match spec.split_once('#') {
            Some((url, id)) => (url, Some(id)),
            None => (spec, None),
        };
        Self::open(&Location::existing(url)?)?.read_labelling(category, segmentation)
    }

    /// One labelling of a category: per shape, the point labels of its segmentation
    /// `segmentation`, or of its only one when `None` (a shape with several is then an error
    /// that asks for the id). Renumbered 0.. over the category, in the order of the values.
    pub fn read_labelling(&self, category: &str, segmentation: Option<&str>) -> Result<Labelling, StoreError> {
        let url = self.location().url().to_string();
        let mut rows: Vec<(String, Vec<i32>)> = Vec::new();
        for record in self.read_segmentations(category)? {
            if segmentation.is_some_and(|id| id != record.segmentation_id) {
                continue;
            }
            if rows.iter().any(|(id, _)| *id == record.shape_id) {
                return Err(StoreError::Labelling {
                    url,
                    reason: format!("shape '{}' has several segmentations: name the one to use", record.shape_id),
                });
            }
            rows.push((record.shape_id, record.point_labels));
        }
        if rows.is_empty() {
            let which = segmentation.map_or(String::new(), |id| format!("'{id}' "));
            return Err(StoreError::Labelling {
                url,
                reason: format!("no segmentation {which}of category '{category}'"),
            });
        }
        let mut values: Vec<i32> = rows.iter().flat_map(|(_, l)| l.iter().copied()).collect();
        values.sort_unstable();
        values.dedup();
        for (_, row) in &mut rows {
            for l in row.iter_mut() {
                // Every value is in `values`: the search cannot miss.
                *l = values.binary_search(l).map_or(0, |i| i as i32);
            }
        }
        Ok(rows)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SegmentationKind;

    fn seg(category: &str, id: &str) -> SegmentationRecord {
        SegmentationRecord {
            category: category.into(),
            shape_id: id.into(),
            segmentation_id: "gt".into(),
            kind: SegmentationKind::GroundTruth,
            point_labels: vec![1, 2],
            element_labels: Some(vec![1, 2]),
            label_names: Some(vec!["back".into(), "seat".into()]),
            provenance: None,
        }
    }

    #[test]
    fn round_trip_many_parts_on_local_disk() {
        let dir = tempfile::tempdir().unwrap();
        let root = Location::parse(dir.path().to_str().unwrap()).unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        for i in 0..300 {
            let mut shape = ShapeRecord::example("Chair", &format!("{i:03}"));
            shape.normals = (i % 2 == 0).then(|| vec![[1.0, 0.0, 0.0]; 2]);
            w.add_shape(shape).unwrap();
            w.add_segmentation(seg("Chair", &format!("{i:03}"))).unwrap();
        }
        let manifest = w.commit(Manifest::default()).unwrap();
        assert_eq!(manifest.categories[&CategoryKey::of("chair")].shape_parts.len(), 3);
        let ds = Dataset::open(&root).unwrap();
        let shapes = ds.read_shapes("chair").unwrap();
        assert_eq!(shapes.len(), 300);
        assert_eq!(shapes[7].shape_id, "007");
        assert_eq!(shapes[7].normals, None);
        assert_eq!(shapes[8].normals, Some(vec![[1.0, 0.0, 0.0]; 2]));
        assert_eq!(shapes[299], {
            let mut s = ShapeRecord::example("Chair", "299");
            s.normals = None;
            s
        });
        assert_eq!(ds.read_segmentations("Chair").unwrap()[5], seg("Chair", "005"));
        // Some shapes, from several parts, in the dataset's order; unknown ids are absent.
        let ids: Vec<String> = ["250", "007", "008", "nope", "120"].map(String::from).to_vec();
        let some = ds.read_shapes_of("chair", &ids).unwrap();
        assert_eq!(some.iter().map(|s| s.shape_id.as_str()).collect::<Vec<_>>(), ["007", "008", "120", "250"]);
        assert_eq!(some[1], shapes[8]);
        assert_eq!(some[3], shapes[250]);
        assert!(ds.read_shapes_of("chair", &[]).unwrap().is_empty());
        let mut stored = root.list("").unwrap();
        stored.retain(|rel| rel != MANIFEST);
        let mut listed: Vec<&String> = manifest.categories.values().flat_map(ManifestCategory::parts).collect();
        listed.sort();
        assert_eq!(stored.iter().collect::<Vec<_>>(), listed, "nothing but the manifest and its parts");
    }

    #[test]
    fn aborted_write_leaves_previous_dataset() {
        let root = Location::parse("memory://abort-test/out").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        w.add_shape(ShapeRecord::example("lamp", "a")).unwrap();
        w.commit(Manifest::default()).unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        for i in 0..200 {
            w.add_shape(ShapeRecord::example("lamp", &format!("b{i}"))).unwrap();
        }
        drop(w); // an error path: never committed
        let ds = Dataset::open(&root).unwrap();
        assert_eq!(ds.read_shapes("lamp").unwrap().len(), 1);
        assert_eq!(root.list("").unwrap().len(), 2, "the manifest and its one part");
    }

    #[test]
    fn a_copied_dataset_reads_as_its_source_and_replaces_what_was_there() {
        let (from, to) =
            (Location::parse("memory://copy-test/a").unwrap(), Location::parse("memory://copy-test/b").unwrap());
        let mut w = DatasetWriter::create(&from).unwrap();
        for id in ["x", "y"] {
            w.add_shape(ShapeRecord::example("lamp", id)).unwrap();
        }
        w.commit(Manifest::default()).unwrap();
        let mut old = DatasetWriter::create(&to).unwrap();
        old.add_shape(ShapeRecord::example("chair", "old")).unwrap();
        old.commit(Manifest::default()).unwrap();
        let source = Dataset::open(&from).unwrap();
        assert!(source.copy_to(&to).unwrap());
        let copy = Dataset::open(&to).unwrap();
        assert_eq!(copy.categories(), vec!["lamp".to_string()], "the old dataset is gone");
        assert_eq!(copy.read_shapes("lamp").unwrap(), source.read_shapes("lamp").unwrap());
        assert_eq!(to.list("").unwrap(), from.list("").unwrap(), "the same objects, nothing left over");
        assert!(!source.copy_to(&to).unwrap(), "a copy already there is kept");
    }

    #[test]
    fn a_labelling_is_one_segmentation_per_shape_renumbered() {
        let root = Location::parse("memory://labelling-test/out").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        for id in ["a", "b"] {
            w.add_shape(ShapeRecord::example("chair", id)).unwrap();
            w.add_segmentation(SegmentationRecord { point_labels: vec![3, 7], ..seg("chair", id) }).unwrap();
        }
        let human =
            SegmentationRecord { segmentation_id: "human-0".into(), point_labels: vec![0, 0], ..seg("chair", "a") };
        w.add_segmentation(human).unwrap();
        w.commit(Manifest::default()).unwrap();
        let ds = Dataset::open(&root).unwrap();
        let gt = ds.read_labelling("chair", Some("gt")).unwrap();
        assert_eq!(gt, vec![("a".to_string(), vec![0, 1]), ("b".to_string(), vec![0, 1])]);
        assert_eq!(Dataset::read_labelling_at("memory://labelling-test/out#gt", "chair").unwrap(), gt);
        let err = ds.read_labelling("chair", None).unwrap_err().to_string();
        assert!(err.contains("shape 'a' has several segmentations"), "{err}");
        let err = ds.read_labelling("chair", Some("model")).unwrap_err().to_string();
        assert!(err.contains("no segmentation 'model' of category 'chair'"), "{err}");
    }

    #[test]
    fn other_categories_survive_a_second_ingest() {
        let root = Location::parse("memory://merge-test/out").unwrap();
        let skip =
            |cat: &str| SkippedInput { category: cat.into(), input: format!("{cat}/bad.off"), reason: "bad".into() };
        for _rerun in 0..2 {
            for cat in ["chair", "table"] {
                let mut w = DatasetWriter::create(&root).unwrap();
                w.add_shape(ShapeRecord::example(cat, "x")).unwrap();
                let manifest = Manifest {
                    skipped: vec![skip(cat)],
                    produced_by: serde_json::json!({ "input": cat }),
                    ..Default::default()
                };
                w.commit(manifest).unwrap();
            }
        }
        let ds = Dataset::open(&root).unwrap();
        assert_eq!(ds.categories(), vec!["chair".to_string(), "table".to_string()]);
        // Each category keeps its own skip records and provenance, once, however often rerun.
        assert_eq!(ds.manifest().skipped, vec![skip("chair"), skip("table")]);
        assert_eq!(ds.category("chair").unwrap().produced_by["input"], "chair");
        assert!(matches!(ds.category("sofa"), Err(StoreError::UnknownCategory { .. })));
    }

    #[test]
    fn a_commit_failing_at_any_step_leaves_the_old_or_the_new_dataset() {
        let memory = Location::parse("memory://atomic-test/out").unwrap();
        let operations = crate::faults::check_atomic_commit(&memory).unwrap();
        eprintln!("{operations} operations, each failed once");
        assert!(operations >= 10, "the rewrite has puts, a manifest and removals: {operations}");
        let dir = tempfile::tempdir().unwrap();
        let disk = Location::parse(dir.path().to_str().unwrap()).unwrap();
        assert_eq!(crate::faults::check_atomic_commit(&disk).unwrap(), operations);
    }

    #[test]
    fn a_manifest_of_another_layout_version_is_refused_by_name() {
        let root = Location::parse("memory://version-test/out").unwrap();
        let mut w = DatasetWriter::create(&root).unwrap();
        w.add_shape(ShapeRecord::example("chair", "x")).unwrap();
        w.commit(Manifest::default()).unwrap();
        let text = String::from_utf8(root.get(MANIFEST).unwrap().unwrap().to_vec()).unwrap();
        root.put(MANIFEST, Bytes::from(text.replace("\"version\": 1", "\"version\": 7"))).unwrap();
        let err = Dataset::open(&root).unwrap_err().to_string();
        assert!(err.contains("_manifest.json") && err.contains("version 7"), "{err}");
    }

    #[test]
    fn missing_dataset_and_corrupt_part_are_clear_errors() {
        let root = Location::parse("memory://corrupt-test/out").unwrap();
        assert!(matches!(Dataset::open(&root), Err(StoreError::NotADataset { .. })));
        let mut w = DatasetWriter::create(&root).unwrap();
        w.add_shape(ShapeRecord::example("chair", "x")).unwrap();
        w.commit(Manifest::default()).unwrap();
        let ds = Dataset::open(&root).unwrap();
        let part = ds.category("chair").unwrap().shape_parts[0].clone();
        root.put(&part, Bytes::from_static(b"not parquet")).unwrap();
        let err = ds.read_shapes("chair").unwrap_err();
        assert!(err.to_string().contains(&part), "{err}");
    }
}
