/// Storage failures, each naming the URL involved.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{url}: not a usable location: {reason}")]
    Url { url: String, reason: String },
    #[error("{url}: {source}")]
    ObjectStore {
        url: String,
        #[source]
        source: object_store::Error,
    },
    #[error("{url}: invalid Parquet: {source}")]
    Parquet {
        url: String,
        #[source]
        source: parquet::errors::ParquetError,
    },
    #[error("{url}: {source}")]
    Arrow {
        url: String,
        #[source]
        source: arrow::error::ArrowError,
    },
    #[error("{url}: record {record}: {reason}")]
    Schema { url: String, record: usize, reason: String },
    #[error("{url}: invalid manifest: {source}")]
    Manifest {
        url: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("{url}: written as {found}, which this coseg does not read (it reads {expected})")]
    Version { url: String, found: String, expected: String },
    #[error("{url}: invalid JSON: {source}")]
    Json {
        url: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("{url}: {reason}")]
    Labelling { url: String, reason: String },
    #[error("{url}: no coseg dataset here (no {file})")]
    NotADataset { url: String, file: String },
    #[error("category '{category}' is not in {url} (it has: {available})")]
    UnknownCategory { url: String, category: String, available: String },
    #[error("cannot start the I/O runtime: {0}")]
    Runtime(#[from] std::io::Error),
}
