use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

use bytes::Bytes;
use futures::TryStreamExt;
use object_store::memory::InMemory;
use object_store::path::Path;
use object_store::{ObjectStore, ObjectStoreExt, PutPayload};
use url::Url;

use crate::StoreError;

/// A folder-like place on some object store: a store plus a key prefix, and the URL it
/// was parsed from (for messages). Cloning is cheap; children share the store.
#[derive(Debug, Clone)]
pub struct Location {
    store: Arc<dyn ObjectStore>,
    prefix: Path,
    url: String,
    /// The folder behind a local store: object stores have no folders, a disk does, and
    /// emptied ones are removed so that nothing but data is left behind.
    local_dir: Option<std::path::PathBuf>,
}

/// What parsing a local path does when its folder is not there.
#[derive(Debug, Clone, Copy)]
enum Missing {
    /// Create it: a location written to ([`Location::parse`]).
    Create,
    /// Refuse it: a location read from ([`Location::existing`]).
    Refuse,
}

/// The I/O runtime. coseg's compute is synchronous (rayon, libtorch); object stores are
/// async, so every call blocks on one shared runtime owned here.
fn runtime() -> Result<&'static tokio::runtime::Runtime, StoreError> {
    static RUNTIME: OnceLock<tokio::runtime::Runtime> = OnceLock::new();
    if let Some(rt) = RUNTIME.get() {
        return Ok(rt);
    }
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    Ok(RUNTIME.get_or_init(|| rt))
}

/// `memory://NAME` stores live for the whole process, so that one test can write and
/// read back through separately parsed locations.
fn memory_store(name: &str) -> Arc<dyn ObjectStore> {
    static STORES: OnceLock<Mutex<HashMap<String, Arc<InMemory>>>> = OnceLock::new();
    let stores = STORES.get_or_init(Default::default);
    let mut guard = match stores.lock() {
        Ok(g) => g,
        Err(poisoned) => poisoned.into_inner(),
    };
    guard.entry(name.to_string()).or_insert_with(|| Arc::new(InMemory::new())).clone()
}

impl Location {
    /// Parses a plain path (relative or absolute), `file://`, `s3://bucket/prefix` (settings
    /// from the usual `AWS_*` variables, e.g. `AWS_ENDPOINT`, `AWS_ALLOW_HTTP`) or
    /// `memory://name/prefix`. A local folder is created if missing.
    pub fn parse(text: &str) -> Result<Self, StoreError> {
        Self::parse_as(text, Missing::Create)
    }

    /// As [`Location::parse`], for a location that is read, not written: a local folder
    /// must exist, and none is created (`coseg eval --pred` of a mistyped path used to leave
    /// an empty folder behind it and then say that no dataset was there).
    pub fn existing(text: &str) -> Result<Self, StoreError> {
        Self::parse_as(text, Missing::Refuse)
    }

    fn parse_as(text: &str, missing: Missing) -> Result<Self, StoreError> {
        let bad = |reason: String| StoreError::Url { url: text.to_string(), reason };
        if !text.contains("://") {
            return Self::local(std::path::Path::new(text), text, missing);
        }
        let url = Url::parse(text).map_err(|e| bad(e.to_string()))?;
        match url.scheme() {
            "file" => {
                let path = url.to_file_path().map_err(|()| bad("not a local file path".into()))?;
                Self::local(&path, text, missing)
            }
            "memory" => {
                let name = url.host_str().unwrap_or("default").to_string();
                let prefix = Path::parse(url.path().trim_matches('/')).map_err(|e| bad(e.to_string()))?;
                Ok(Self { store: memory_store(&name), prefix, url: text.to_string(), local_dir: None })
            }
            "s3" | "s3a" => {
                let bucket = url.host_str().ok_or_else(|| bad("an s3 URL needs a bucket".into()))?;
                // rustls is built without a provider of its own (Cargo.toml, object_store):
                // ring's is the process default from here on. An `Err` says one is
                // installed already (an earlier s3 URL, or the embedding program's), which
                // is as good. rustls 0.23.48 deprecates ring's provider because it has no
                // post-quantum key exchange: connections to S3 agree their keys by X25519 or
                // the NIST curves, as they did before TLS stacks offered more.
                #[expect(
                    deprecated,
                    reason = "no post-quantum key exchange in ring; aws-lc-rs has one and is a 92 s C build"
                )]
                let provider = rustls::crypto::ring::default_provider();
                let _ = provider.install_default();
                let store = object_store::aws::AmazonS3Builder::from_env()
                    .with_bucket_name(bucket)
                    .build()
                    .map_err(|source| StoreError::ObjectStore { url: text.to_string(), source })?;
                let prefix = Path::parse(url.path().trim_matches('/')).map_err(|e| bad(e.to_string()))?;
                Ok(Self { store: Arc::new(store), prefix, url: text.to_string(), local_dir: None })
            }
            other => Err(bad(format!("unsupported scheme '{other}' (use a path, file://, s3:// or memory://)"))),
        }
    }

    fn local(path: &std::path::Path, text: &str, missing: Missing) -> Result<Self, StoreError> {
        let bad = |reason: String| StoreError::Url { url: text.to_string(), reason };
        match missing {
            Missing::Create => {
                std::fs::create_dir_all(path).map_err(|e| bad(format!("cannot create folder: {e}")))?;
            }
            Missing::Refuse if !path.is_dir() => {
                // A file where a folder is asked for is most often the file a folder holds (a
                // prior's `prior.safetensors`, a dataset's Parquet file): name that folder.
                let parent = path.parent().filter(|parent| !parent.as_os_str().is_empty());
                let reason = match parent {
                    Some(parent) if path.is_file() => {
                        format!("a file, not a folder (the folder holding it: {})", parent.display())
                    }
                    _ if path.exists() => "not a folder".to_string(),
                    _ => "no such folder".to_string(),
                };
                return Err(bad(reason));
            }
            Missing::Refuse => {}
        }
        let absolute = std::fs::canonicalize(path).map_err(|e| bad(e.to_string()))?;
        let store = object_store::local::LocalFileSystem::new_with_prefix(&absolute)
            .map_err(|source| StoreError::ObjectStore { url: text.to_string(), source })?;
        Ok(Self { store: Arc::new(store), prefix: Path::default(), url: text.to_string(), local_dir: Some(absolute) })
    }

    /// The same location, with every operation counted (and possibly failed) by `faults`:
    /// for failure-injection tests of what is written through it.
    pub fn with_faults(&self, faults: &crate::Faults) -> Location {
        let store = crate::faults::FaultyStore { inner: self.store.clone(), faults: faults.clone() };
        Location { store: Arc::new(store), ..self.clone() }
    }

    /// The URL this location was parsed from, extended by any `child` calls.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// A location below this one (`rel` uses `/` separators).
    pub fn child(&self, rel: &str) -> Location {
        let mut prefix = self.prefix.clone();
        for part in rel.split('/').filter(|p| !p.is_empty()) {
            prefix = prefix.clone().join(part);
        }
        Location {
            store: self.store.clone(),
            prefix,
            url: format!("{}/{}", self.url.trim_end_matches('/'), rel.trim_matches('/')),
            local_dir: self.local_dir.clone(),
        }
    }

    fn key(&self, rel: &str) -> Path {
        self.child(rel).prefix
    }

    fn os_error(&self, rel: &str, source: object_store::Error) -> StoreError {
        StoreError::ObjectStore { url: self.child(rel).url, source }
    }

    /// Writes one object. Object stores make a single put atomic (the local store writes a
    /// temporary file and renames it): a reader sees the old object or the new, never half.
    pub fn put(&self, rel: &str, bytes: Bytes) -> Result<(), StoreError> {
        let key = self.key(rel);
        runtime()?
            .block_on(self.store.put(&key, PutPayload::from(bytes)))
            .map(|_| ())
            .map_err(|e| self.os_error(rel, e))
    }

    /// Reads one object; `None` when it does not exist.
    pub fn get(&self, rel: &str) -> Result<Option<Bytes>, StoreError> {
        let key = self.key(rel);
        let result = runtime()?.block_on(async {
            match self.store.get(&key).await {
                Ok(r) => r.bytes().await.map(Some),
                Err(object_store::Error::NotFound { .. }) => Ok(None),
                Err(e) => Err(e),
            }
        });
        result.map_err(|e| self.os_error(rel, e))
    }

    pub fn exists(&self, rel: &str) -> Result<bool, StoreError> {
        let key = self.key(rel);
        match runtime()?.block_on(self.store.head(&key)) {
            Ok(_) => Ok(true),
            Err(object_store::Error::NotFound { .. }) => Ok(false),
            Err(e) => Err(self.os_error(rel, e)),
        }
    }

    /// Keys (relative to this location, sorted) of every object under `rel`.
    pub fn list(&self, rel: &str) -> Result<Vec<String>, StoreError> {
        let key = self.key(rel);
        let metas: Vec<object_store::ObjectMeta> =
            runtime()?.block_on(self.store.list(Some(&key)).try_collect()).map_err(|e| self.os_error(rel, e))?;
        let base = self.prefix.as_ref();
        let mut keys: Vec<String> = metas
            .into_iter()
            .map(|m| {
                let full = m.location.as_ref().to_string();
                full.strip_prefix(base).unwrap_or(&full).trim_start_matches('/').to_string()
            })
            .collect();
        keys.sort();
        Ok(keys)
    }

    pub fn delete(&self, rel: &str) -> Result<(), StoreError> {
        let key = self.key(rel);
        match runtime()?.block_on(self.store.delete(&key)) {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.os_error(rel, e)),
        }
    }

    /// Deletes every object under `rel`.
    pub fn delete_all(&self, rel: &str) -> Result<(), StoreError> {
        for key in self.list(rel)? {
            self.delete(&key)?;
        }
        if let Some(dir) = &self.local_dir {
            let folder = dir.join(self.key(rel).as_ref());
            if folder != *dir {
                remove_empty_folders(&folder);
            }
        }
        Ok(())
    }

    /// Moves one object (a rename where the store has one, else copy then delete).
    pub fn rename(&self, from: &str, to: &str) -> Result<(), StoreError> {
        let (a, b) = (self.key(from), self.key(to));
        runtime()?.block_on(self.store.rename(&a, &b)).map_err(|e| self.os_error(from, e))
    }
}

/// Removes `folder` and the folders below it that hold no file (best effort).
fn remove_empty_folders(folder: &std::path::Path) {
    if let Ok(entries) = std::fs::read_dir(folder) {
        for entry in entries.flatten() {
            if entry.path().is_dir() {
                remove_empty_folders(&entry.path());
            }
        }
        let _ = std::fs::remove_dir(folder);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_location_to_read_must_exist_and_is_not_created() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("typo");
        let text = missing.display().to_string();
        let err = Location::existing(&text).unwrap_err().to_string();
        assert_eq!(err, format!("{text}: not a usable location: no such folder"));
        assert!(!missing.exists());
        let err = Location::existing(&format!("file://{text}")).unwrap_err().to_string();
        assert!(err.ends_with("no such folder") && !missing.exists(), "{err}");
        std::fs::write(&missing, b"x").unwrap();
        let err = Location::existing(&text).unwrap_err().to_string();
        assert_eq!(
            err,
            format!(
                "{text}: not a usable location: a file, not a folder (the folder holding it: {})",
                dir.path().display()
            )
        );
        assert!(Location::existing(&dir.path().display().to_string()).is_ok());
        assert!(Location::existing("memory://existing-test/any").is_ok());
        // A location to write is created, as before.
        let out = dir.path().join("out");
        assert!(Location::parse(&out.display().to_string()).is_ok() && out.is_dir());
    }

    /// rustls is built without a provider of its own (see Cargo.toml), and reqwest panics
    /// when it builds a client without one: parsing an s3 URL builds the client, so this
    /// fails the moment the provider is not installed first. No request is sent.
    #[test]
    fn an_s3_url_builds_its_https_client() {
        let location = Location::parse("s3://a-bucket/some/prefix");
        assert!(location.is_ok(), "{:?}", location.err());
        assert_eq!(location.ok().map(|l| l.url().to_string()).as_deref(), Some("s3://a-bucket/some/prefix"));
    }
}
