//! Why a report or a comparison cannot be made.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum StatsError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Manifest(#[from] gestadapt_dataset::shard::manifest::ManifestError),
    #[error(transparent)]
    Shard(#[from] gestadapt_dataset::shard::ReaderError),
    #[error("{}: {source}", path.display())]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    #[error(transparent)]
    Table(#[from] gestadapt_dataset::table::TableError),
    #[error("{0}")]
    Shape(String),
    #[error(transparent)]
    Plot(#[from] gestadapt_pictures::plot::PlotError),
}
