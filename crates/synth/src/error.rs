//! How synthesis fails.

use std::path::PathBuf;

use gestadapt_dataset::audio::AudioError;
use gestadapt_formats::wav::WavError;

/// Synthesis failed.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Audio(#[from] AudioError),
    #[error(transparent)]
    Wav(#[from] WavError),
    #[error("minutes must be a positive finite number, got {0}")]
    Minutes(f64),
}
