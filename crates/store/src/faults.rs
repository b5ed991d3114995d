//! Failure injection for tests of atomicity: a store wrapper that fails the n-th operation.
//!
//! ```
//! use bytes::Bytes;
//! use coseg_store::{Faults, Location};
//!
//! let faults = Faults::default();
//! let at = Location::parse("memory://faults-doc/x")?.with_faults(&faults);
//! at.put("a", Bytes::from_static(b"1"))?;
//! faults.fail_at(faults.operations()); // the next operation fails
//! assert!(at.put("b", Bytes::from_static(b"2")).is_err());
//! assert!(at.get("a")?.is_some(), "only that one");
//! # Ok::<(), coseg_store::StoreError>(())
//! ```
use std::fmt;
use std::ops::Range;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use bytes::Bytes;
use futures::StreamExt;
use futures::stream::BoxStream;
use object_store::path::Path;
use object_store::{
    CopyOptions, GetOptions, GetResult, ListResult, MultipartUpload, ObjectMeta, ObjectStore, PutMultipartOptions,
    PutOptions, PutPayload, PutResult, RenameOptions, Result,
};

/// Counts the operations of every location wrapped with it and fails the one whose number
/// (from 0) is set with [`Faults::fail_at`]; each later operation succeeds again.
#[derive(Debug, Clone, Default)]
pub struct Faults {
    state: Arc<State>,
}

#[derive(Debug, Default)]
struct State {
    operations: AtomicUsize,
    /// `usize::MAX` (never) unless set; stored plus one so that the default is "never".
    fail_at_plus_one: AtomicUsize,
}

impl Faults {
    /// Operations so far (each put, get, head, list, delete and copy counts one).
    pub fn operations(&self) -> usize {
        self.state.operations.load(Ordering::SeqCst)
    }

    /// Fails operation number `n` (counted from 0, over every operation so far).
    pub fn fail_at(&self, n: usize) {
        self.state.fail_at_plus_one.store(n.saturating_add(1), Ordering::SeqCst);
    }

    /// Fails nothing from now on.
    pub fn disarm(&self) {
        self.state.fail_at_plus_one.store(0, Ordering::SeqCst);
    }

    /// Counts one operation; its error when it is the one to fail.
    fn check(&self, what: &str, location: &Path) -> Result<()> {
        let n = self.state.operations.fetch_add(1, Ordering::SeqCst);
        if self.state.fail_at_plus_one.load(Ordering::SeqCst) == n + 1 {
            return Err(object_store::Error::Generic {
                store: "faults",
                source: format!("injected failure of operation {n} ({what} {location})").into(),
            });
        }
        Ok(())
    }
}

/// An object store that counts (and may fail) every operation before passing it on.
#[derive(Debug)]
pub(crate) struct FaultyStore {
    pub inner: Arc<dyn ObjectStore>,
    pub faults: Faults,
}

impl fmt::Display for FaultyStore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Faulty({})", self.inner)
    }
}

#[async_trait::async_trait]
impl ObjectStore for FaultyStore {
    async fn put_opts(&self, location: &Path, payload: PutPayload, opts: PutOptions) -> Result<PutResult> {
        self.faults.check("put", location)?;
        self.inner.put_opts(location, payload, opts).await
    }

    async fn put_multipart_opts(&self, location: &Path, opts: PutMultipartOptions) -> Result<Box<dyn MultipartUpload>> {
        self.faults.check("put", location)?;
        self.inner.put_multipart_opts(location, opts).await
    }

    async fn get_opts(&self, location: &Path, options: GetOptions) -> Result<GetResult> {
        self.faults.check("get", location)?;
        self.inner.get_opts(location, options).await
    }

    async fn get_ranges(&self, location: &Path, ranges: &[Range<u64>]) -> Result<Vec<Bytes>> {
        self.faults.check("get", location)?;
        self.inner.get_ranges(location, ranges).await
    }

    fn delete_stream(&self, locations: BoxStream<'static, Result<Path>>) -> BoxStream<'static, Result<Path>> {
        let faults = self.faults.clone();
        let checked = locations
            .map(move |location| {
                let location = location?;
                faults.check("delete", &location)?;
                Ok(location)
            })
            .boxed();
        self.inner.delete_stream(checked)
    }

    fn list(&self, prefix: Option<&Path>) -> BoxStream<'static, Result<ObjectMeta>> {
        match self.faults.check("list", prefix.unwrap_or(&Path::default())) {
            Ok(()) => self.inner.list(prefix),
            Err(e) => futures::stream::once(async move { Err(e) }).boxed(),
        }
    }

    async fn list_with_delimiter(&self, prefix: Option<&Path>) -> Result<ListResult> {
        self.faults.check("list", prefix.unwrap_or(&Path::default()))?;
        self.inner.list_with_delimiter(prefix).await
    }

    async fn copy_opts(&self, from: &Path, to: &Path, options: CopyOptions) -> Result<()> {
        self.faults.check("copy", from)?;
        self.inner.copy_opts(from, to, options).await
    }

    async fn rename_opts(&self, from: &Path, to: &Path, options: RenameOptions) -> Result<()> {
        self.faults.check("rename", from)?;
        self.inner.rename_opts(from, to, options).await
    }
}

/// What a reader sees of a dataset: per category, its shape ids and segmentation ids.
type Contents = Vec<(String, Vec<String>, Vec<String>)>;

fn contents(root: &crate::Location) -> Result<Option<Contents>, crate::StoreError> {
    if !root.exists(crate::MANIFEST)? {
        return Ok(None);
    }
    let dataset = crate::Dataset::open(root)?;
    let mut all = Vec::new();
    for category in dataset.categories() {
        let shapes = dataset.read_shapes(&category)?.into_iter().map(|s| s.shape_id).collect();
        let segs = dataset.read_segmentations(&category)?.into_iter().map(|s| s.shape_id).collect();
        all.push((category, shapes, segs));
    }
    Ok(Some(all))
}

/// Writes `shapes` shapes (ids `prefix0…`) with one segmentation each into each category.
fn write(root: &crate::Location, categories: &[(&str, usize)], prefix: &str) -> Result<(), crate::StoreError> {
    let mut writer = crate::DatasetWriter::create(root)?;
    for (category, shapes) in categories {
        for i in 0..*shapes {
            let id = format!("{prefix}{i:03}");
            writer.add_shape(crate::ShapeRecord::example(category, &id))?;
            writer.add_segmentation(crate::SegmentationRecord {
                category: category.to_string(),
                shape_id: id,
                segmentation_id: "gt".into(),
                kind: crate::SegmentationKind::GroundTruth,
                point_labels: vec![0, 1],
                element_labels: None,
                label_names: None,
                provenance: None,
            })?;
        }
    }
    writer.commit(crate::Manifest::default()).map(|_| ())
}

/// The dataset commit's promise, checked by failure injection on any store: a dataset is
/// written (two categories, one of several parts), then rewritten (that category replaced by
/// other shapes, a third added) with operation `n` failing, for every `n` the rewrite has.
/// After each failure a reader must see exactly the old dataset or exactly the new one (the
/// new one whenever the commit returned `Ok`), and a rerun of the rewrite must leave exactly
/// the new one, with no object but the manifest and the parts it lists. Returns the number
/// of operations checked; the error says which step broke the promise.
pub fn check_atomic_commit(root: &crate::Location) -> Result<usize, String> {
    let fail = |what: String| move |e: crate::StoreError| format!("{what}: {e}");
    let old: &[(&str, usize)] = &[("Chair", 300), ("table", 2)];
    let new: &[(&str, usize)] = &[("Chair", 140), ("lamp", 3)];
    let reference = root.child("reference");
    write(&reference, old, "old").map_err(fail("reference old".into()))?;
    let old_contents = contents(&reference).map_err(fail("reading old".into()))?;
    let faults = Faults::default();
    let counted = reference.with_faults(&faults);
    write(&counted, new, "new").map_err(fail("reference new".into()))?;
    let operations = faults.operations();
    let new_contents = contents(&reference).map_err(fail("reading new".into()))?;
    if old_contents == new_contents || new_contents.is_none() {
        return Err("the rewrite changed nothing".into());
    }
    for n in 0..operations {
        let case = root.child(&format!("fail-{n}"));
        write(&case, old, "old").map_err(fail(format!("case {n}: writing old")))?;
        let faults = Faults::default();
        faults.fail_at(n);
        let result = write(&case.with_faults(&faults), new, "new");
        let seen = contents(&case).map_err(fail(format!("operation {n} failed: reading")))?;
        let acceptable =
            if result.is_ok() { seen == new_contents } else { seen == old_contents || seen == new_contents };
        if !acceptable {
            return Err(format!(
                "operation {n} of {operations} failed ({result:?}): a reader sees {seen:?}, neither the old dataset nor the new"
            ));
        }
        write(&case, new, "new").map_err(fail(format!("operation {n} failed: rerun")))?;
        let rerun = contents(&case).map_err(fail(format!("operation {n} failed: reading the rerun")))?;
        if rerun != new_contents {
            return Err(format!("operation {n} failed: the rerun left {rerun:?}"));
        }
        let dataset = crate::Dataset::open(&case).map_err(fail(format!("case {n}")))?;
        let mut listed: Vec<String> = dataset.manifest().categories.values().flat_map(|c| c.parts().cloned()).collect();
        listed.push(crate::MANIFEST.to_string());
        listed.sort();
        let stored = case.list("").map_err(fail(format!("case {n}: listing")))?;
        if stored != listed {
            return Err(format!("operation {n} failed: after the rerun the store holds {stored:?}, not {listed:?}"));
        }
    }
    Ok(operations)
}
