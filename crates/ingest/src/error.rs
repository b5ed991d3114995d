use std::path::{Path, PathBuf};

use coseg_geometry::GeometryError;

/// Why an input could not be read. Every variant names the file (and line where there is
/// one), so that a user can open the file at the fault.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{}{}: {message}", file.display(), line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse { file: PathBuf, line: Option<usize>, message: String },
    #[error("{}: {source}", file.display())]
    Io {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", file.display())]
    Geometry {
        file: PathBuf,
        #[source]
        source: GeometryError,
    },
    #[error("{}: {message}", path.display())]
    Layout { path: PathBuf, message: String },
    #[error(transparent)]
    Store(#[from] coseg_store::StoreError),
}

impl IngestError {
    pub fn parse(file: &Path, line: Option<usize>, message: impl Into<String>) -> Self {
        Self::Parse { file: file.to_path_buf(), line, message: message.into() }
    }

    pub fn io(file: &Path, source: std::io::Error) -> Self {
        Self::Io { file: file.to_path_buf(), source }
    }

    pub fn geometry(file: &Path, source: GeometryError) -> Self {
        Self::Geometry { file: file.to_path_buf(), source }
    }

    pub fn layout(path: &Path, message: impl Into<String>) -> Self {
        Self::Layout { path: path.to_path_buf(), message: message.into() }
    }
}
