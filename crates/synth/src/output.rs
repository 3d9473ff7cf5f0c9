//! Helpers of every synthesiser's file writing.

use std::path::Path;

use crate::error::SynthError;

/// Creates `dir` and its parents, naming it in the error.
pub(crate) fn create_dir(dir: &Path) -> Result<(), SynthError> {
    std::fs::create_dir_all(dir).map_err(|source| SynthError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// `channels` interleaved channels from mono speech.
pub(crate) fn interleave(mono: &[f32], channels: u16) -> Vec<f32> {
    match channels {
        1 => mono.to_vec(),
        // A second channel slightly quieter, so a mixdown is not a copy.
        _ => mono.iter().flat_map(|&x| [x, 0.8 * x]).collect(),
    }
}
