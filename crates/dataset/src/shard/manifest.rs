//! `build.json`, the build's manifest, as the build writes it and its
//! consumers read it: the config, the inputs by checksum, the shards with
//! their row counts and checksums, and per corpus the recordings, hours,
//! windows, the funnel of dropped candidates and the skipped recordings.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::shard::config::BuildConfig;

/// The `schema` of the `build.json` this version writes and reads. Version 2
/// gave each skipped recording a [`SkipReason`] and its detail, and each
/// summary `skipped_by_reason`; version 3 added the `audio_ended` drop and
/// each input recording's motion, audio and overlap seconds.
pub const BUILD_SCHEMA: &str = "gestadapt.build/4";

/// `build.json`: only what the inputs and config determine.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BuildJson {
    pub schema: String,
    pub gestadapt_version: String,
    pub shard_schema: String,
    pub config: BuildConfig,
    pub inputs: Inputs,
    pub shards: Vec<ShardEntry>,
    pub corpora: BTreeMap<String, CorpusSummary>,
    pub total: CorpusSummary,
}

/// The inputs by id and checksum.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Inputs {
    /// sha256 of the SMPL-X model of each SMPL-X corpus.
    pub models: BTreeMap<String, String>,
    pub recordings: Vec<InputRecording>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputRecording {
    pub id: String,
    pub split: String,
    pub motion_sha256: String,
    pub audio_sha256: String,
    pub windows: u64,
    /// Seconds of motion (15 Hz frames, gaps included) and of audio.
    pub motion_s: f64,
    pub audio_s: f64,
    /// Seconds of motion that have audio: windows are cut only there.
    pub overlap_s: f64,
    /// Seconds of motion after the audio ends, which no window uses.
    pub trimmed_s: f64,
    /// The frame rate the scan repaired the motion to, when it did.
    pub repaired_fps: Option<f64>,
}

/// A `build.json` that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
}

impl BuildJson {
    /// Reads `dir/build.json`.
    pub fn read(dir: &Path) -> Result<BuildJson, ManifestError> {
        let path = dir.join("build.json");
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(source) => return Err(ManifestError::Io { path, source }),
        };
        serde_json::from_str(&text).map_err(|e| {
            let schema = serde_json::from_str::<serde_json::Value>(&text)
                .ok()
                .and_then(|v| Some(v.get("schema")?.as_str()?.to_string()));
            let message = match schema {
                Some(schema) if schema != BUILD_SCHEMA => format!(
                    "schema `{schema}`, but this gestadapt reads `{BUILD_SCHEMA}`: rebuild it with this version"
                ),
                _ => e.to_string(),
            };
            ManifestError::Invalid { path, message }
        })
    }
}

/// Per corpus (and in total): recordings, hours, windows and the funnel.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CorpusSummary {
    pub recordings: u64,
    pub hours: f64,
    pub windows: u64,
    pub train_windows: u64,
    pub test_windows: u64,
    pub funnel: Funnel,
    pub skipped: Vec<Skipped>,
    /// How many of `skipped` each reason accounts for.
    pub skipped_by_reason: BTreeMap<SkipReason, u64>,
}

/// A recording the build could not use, and why.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Skipped {
    pub id: String,
    pub corpus: String,
    pub reason: SkipReason,
    /// What went wrong, with file paths shortened to file names.
    pub detail: String,
}

/// Why a recording was skipped: the step that could not use it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkipReason {
    /// The scan found it unusable (the detail is the scan table's reason).
    Scan,
    /// Its motion or audio file could not be read to checksum it.
    Unreadable,
    /// Its motion could not be loaded.
    Motion,
    /// Its audio could not be loaded.
    Audio,
    /// Its spill, the build's intermediate file, could not be written.
    Spill,
}

/// A written shard, as `build.json` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardEntry {
    /// Relative to the build directory, `/`-separated.
    pub path: String,
    pub rows: u64,
    pub sha256: String,
}

/// Why a candidate is dropped, in the order the filters apply.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropReason {
    /// The recording ends before the extension frames.
    NoExtension,
    /// The window's audio runs past the end of the recording's audio.
    AudioEnded,
    /// A frame of the candidate is missing (a gap in the source), or has a
    /// degenerate skeleton that cannot be encoded.
    MissingFrames,
    /// Adding the extension moves an envelope bound by more than the threshold.
    UnstableEnvelope,
    /// Both wrists stay still over the target frames.
    Stationary,
    /// Too few voiced audio frames.
    Silence,
}

/// How many candidates each filter dropped, and how many were kept.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Funnel {
    pub candidates: u64,
    pub no_extension: u64,
    pub audio_ended: u64,
    pub missing_frames: u64,
    pub unstable_envelope: u64,
    pub stationary: u64,
    pub silence: u64,
    pub kept: u64,
}

impl Funnel {
    pub(crate) fn count(&mut self, drop: DropReason) {
        let counter = match drop {
            DropReason::NoExtension => &mut self.no_extension,
            DropReason::AudioEnded => &mut self.audio_ended,
            DropReason::MissingFrames => &mut self.missing_frames,
            DropReason::UnstableEnvelope => &mut self.unstable_envelope,
            DropReason::Stationary => &mut self.stationary,
            DropReason::Silence => &mut self.silence,
        };
        *counter += 1;
    }

    /// Adds another funnel's counts.
    pub fn add(&mut self, other: &Funnel) {
        self.candidates += other.candidates;
        self.no_extension += other.no_extension;
        self.audio_ended += other.audio_ended;
        self.missing_frames += other.missing_frames;
        self.unstable_envelope += other.unstable_envelope;
        self.stationary += other.stationary;
        self.silence += other.silence;
        self.kept += other.kept;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_build_json_of_another_schema_says_so_and_what_to_do() {
        let dir = tempfile::tempdir().unwrap();
        // Version 1 kept a skipped recording's reason as text.
        let old = r#"{"schema": "gestadapt.build/1", "total": {"skipped": [{"id": "a", "corpus": "beat", "reason": "a.bvh:3: bad"}]}}"#;
        std::fs::write(dir.path().join("build.json"), old).unwrap();
        let error = BuildJson::read(dir.path()).unwrap_err().to_string();
        assert!(
            error.ends_with(
                "build.json: schema `gestadapt.build/1`, but this gestadapt reads `gestadapt.build/4`: rebuild it with this version"
            ),
            "{error}"
        );
        // A damaged file of this schema gets serde's message.
        let damaged = format!(r#"{{"schema": "{BUILD_SCHEMA}"}}"#);
        std::fs::write(dir.path().join("build.json"), damaged).unwrap();
        let error = BuildJson::read(dir.path()).unwrap_err().to_string();
        assert!(error.contains("missing field"), "{error}");
    }
}
