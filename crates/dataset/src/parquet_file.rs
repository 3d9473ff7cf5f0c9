//! The error of the crate's Parquet files (motion files, spills, shards):
//! each names the file.

use std::path::PathBuf;

/// A Parquet file that cannot be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ParquetFileError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}
