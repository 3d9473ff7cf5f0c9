//! One recording of the build: load its motion and audio, cut its windows,
//! and write them to its spill file ([`spill`]) with a report of what
//! happened as the file's footer. A finished spill
//! whose report matches the inputs is reused, which is what makes a killed
//! build resumable.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::audio;
use crate::build::spill::{self, SpillWriter};
use crate::build::window::cut;
use crate::checksum::file_sha256;
use crate::features::Joints;
use crate::scan::Row;
use crate::shard::config::BuildConfig;
use crate::shard::manifest::{Funnel, SkipReason};
use crate::shard::writer::RowLabels;
use crate::source;
use crate::spec::layout::AudioSource;
use crate::spec::CorpusSpec;

/// What the build made of one recording; the spill's metadata holds it, and
/// `build.json` lists its parts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RecordingReport {
    pub id: String,
    pub corpus: String,
    pub speaker: String,
    pub split: String,
    /// sha256 of the motion file and of the audio file (the same for audio
    /// inside the motion file).
    pub motion_sha256: String,
    pub audio_sha256: String,
    /// What the config, code and models amount to (see `Build::stamp`).
    pub stamp: String,
    /// 15 Hz frames of the recording, gaps included.
    pub frames: u64,
    /// 16 kHz samples of its audio.
    pub audio_samples: u64,
    /// The frame rate the scan repaired the motion to, when it did.
    pub repaired_fps: Option<f64>,
    pub funnel: Funnel,
}

impl RecordingReport {
    pub fn hours(&self) -> f64 {
        self.motion_s() / 3600.0
    }

    /// Seconds of motion, gaps included.
    pub fn motion_s(&self) -> f64 {
        self.frames as f64 / 15.0
    }

    /// Seconds of audio.
    pub fn audio_s(&self) -> f64 {
        self.audio_samples as f64 / crate::audio::DATASET_RATE_HZ as f64
    }

    /// What every shard row of this recording carries.
    pub fn labels(&self) -> RowLabels {
        RowLabels {
            corpus: self.corpus.clone(),
            recording: self.id.clone(),
            speaker: self.speaker.clone(),
            split: self.split.clone(),
        }
    }
}

/// One recording to build: its scan row, split side and spec.
pub struct Job<'a> {
    pub row: &'a Row,
    pub split: &'a str,
    pub spec: &'a CorpusSpec,
}

/// The spill file of a recording id under `dir`.
pub fn spill_path(dir: &Path, id: &str) -> PathBuf {
    let digest = Sha256::digest(id.as_bytes());
    let name: String = digest[..12].iter().map(|b| format!("{b:02x}")).collect();
    dir.join(format!("{name}.spill"))
}

/// Builds the spill of `job` under `spill_dir`, or reuses a finished one
/// made from the same inputs and stamp (then the flag is true). An `Err` is
/// why the recording is skipped, with file paths in the detail shortened to
/// file names (reports hold no absolute paths).
pub fn build(
    job: &Job,
    spill_dir: &Path,
    config: &BuildConfig,
    stamp: &str,
) -> Result<(RecordingReport, bool), (SkipReason, String)> {
    let row = job.row;
    let audio_path = row.audio.clone().unwrap_or_else(|| row.motion.clone());
    let skip = |reason: SkipReason, message: String| {
        (reason, shorten_paths(&message, &[&row.motion, &audio_path]))
    };
    let unreadable = |path: &Path, e: std::io::Error| {
        skip(SkipReason::Unreadable, format!("{}: {e}", path.display()))
    };
    let motion_sha256 = file_sha256(&row.motion).map_err(|e| unreadable(&row.motion, e))?;
    let audio_sha256 = if audio_path == row.motion {
        motion_sha256.clone()
    } else {
        file_sha256(&audio_path).map_err(|e| unreadable(&audio_path, e))?
    };
    let path = spill_path(spill_dir, &row.id);
    if let Some(report) = read_report(&path) {
        if report.id == row.id
            && report.motion_sha256 == motion_sha256
            && report.audio_sha256 == audio_sha256
            && report.stamp == stamp
            && report.split == job.split
            && spill::records_intact(&path, report.funnel.kept)
        {
            return Ok((report, true));
        }
    }

    let takes = source::load_segments(&row.motion, job.spec, row.repaired_fps())
        .map_err(|e| skip(SkipReason::Motion, e.to_string()))?;
    let length = takes
        .iter()
        .map(|t| t.first_frame + t.frames.len())
        .max()
        .unwrap_or(0);
    let mut timeline: Vec<Option<Joints>> = vec![None; length];
    for take in &takes {
        for (k, frame) in take.frames.iter().enumerate() {
            timeline[take.first_frame + k] = Some(*frame);
        }
    }
    let audio_16k = match job.spec.layout.as_ref().map(|l| &l.audio) {
        Some(AudioSource::Embedded(embedded)) => {
            audio::load_embedded_16k(&audio_path, &embedded.samples, &embedded.rate)
        }
        _ => audio::load_16k(&audio_path),
    }
    .map_err(|e| skip(SkipReason::Audio, e.to_string()))?
    .samples;

    let mut report = RecordingReport {
        id: row.id.clone(),
        corpus: row.corpus.clone(),
        speaker: row.speaker.clone(),
        split: job.split.to_string(),
        motion_sha256,
        audio_sha256,
        stamp: stamp.to_string(),
        frames: length as u64,
        audio_samples: audio_16k.len() as u64,
        repaired_fps: row.repaired_fps(),
        funnel: Funnel::default(),
    };
    write_spill(&path, &timeline, &audio_16k, config, &mut report)
        .map_err(|e| skip(SkipReason::Spill, format!("{}: {e}", path.display())))?;
    Ok((report, false))
}

/// Cuts the windows into the spill; the report, with its funnel, is the
/// spill's footer.
fn write_spill(
    path: &Path,
    timeline: &[Option<Joints>],
    audio_16k: &[f32],
    config: &BuildConfig,
    report: &mut RecordingReport,
) -> std::io::Result<()> {
    let mut out = SpillWriter::create(path)?;
    let mut failed = None;
    let funnel = cut(timeline, audio_16k, config, |window| {
        if failed.is_none() {
            failed = out.push(&window).err();
        }
    });
    if let Some(e) = failed {
        return Err(e);
    }
    report.funnel = funnel;
    out.finish(&serde_json::to_string(report).expect("a report serialises"))
}

/// The report of a finished spill, if `path` is one.
pub fn read_report(path: &Path) -> Option<RecordingReport> {
    serde_json::from_str(&spill::read_footer(path)?).ok()
}

/// Replaces each of `paths` in `message` by its file name.
fn shorten_paths(message: &str, paths: &[&PathBuf]) -> String {
    let mut out = message.to_string();
    for path in paths {
        if let Some(name) = path.file_name() {
            out = out.replace(&path.display().to_string(), &name.to_string_lossy());
        }
    }
    out
}
