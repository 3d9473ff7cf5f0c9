//! What the synthesisers wrote: takes, corpora and the deliberately broken files.

use std::path::PathBuf;

/// One take written.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SynthTake {
    pub motion: PathBuf,
    pub audio: PathBuf,
    /// Native frame rate of the BVH, frames per second.
    pub fps: f64,
    /// Data lines in the BVH (native rate).
    pub frames: usize,
    pub audio_rate_hz: u32,
    pub audio_channels: u16,
    /// For a `_mirror` take, the take it mirrors.
    pub mirror_of: Option<PathBuf>,
}

/// The takes of one corpus, under `out/<corpus>/`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SynthCorpus {
    /// The built-in spec name (`beat`, `trinity`, `zeggs`).
    pub corpus: String,
    pub root: PathBuf,
    pub takes: Vec<SynthTake>,
}

/// A deliberately broken file, for reader error tests.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct CorruptFile {
    pub corpus: String,
    pub path: PathBuf,
    /// What is wrong with it.
    pub what: String,
}

/// Everything [`synthesise_bvh_corpora`] wrote.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SynthReport {
    pub corpora: Vec<SynthCorpus>,
    pub corrupt: Vec<CorruptFile>,
}
