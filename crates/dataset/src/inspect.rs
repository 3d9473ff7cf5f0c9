//! Describing one recording without converting it (`gestadapt inspect`):
//! its corpus, frame rates, frame counts and which unified joints it has.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::alignment::{self, Alignment, AlignmentConfig, Claims};
use crate::resample::FrameRate;
use crate::skeleton::JOINT_NAMES;
use crate::source::{LoadError, Source};
use crate::spec::{builtin_names, CorpusSpec, Format, SpecError};
use crate::unify::MissingJoint;

/// A unified joint and the source joint it comes from.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FoundJoint {
    pub unified: &'static str,
    pub source: String,
}

/// What `inspect` reports about a recording.
#[derive(Clone, Debug, Serialize)]
pub struct Inspection {
    pub file: PathBuf,
    pub corpus: String,
    /// True when no corpus was given and it was guessed from the skeleton.
    pub corpus_guessed: bool,
    pub format: Format,
    pub fps: FrameRate,
    /// Data frames at the native rate.
    pub frames: u64,
    pub declared_frames: Option<f64>,
    pub duration_s: f64,
    /// The duration the file claims apart from its data lines (a BVH's
    /// `Frames:` × `Frame Time:`, a TED clip's end − start time).
    pub declared_s: Option<f64>,
    pub frames_15hz: u64,
    /// Contiguous parts (more than one when missing frames split the source).
    pub segments: usize,
    /// Joints of the source skeleton (BVH joints with channels, 55 SMPL-X
    /// joints, 43 TED keypoints).
    pub source_joints: usize,
    /// BVH only: End Sites and channels per frame.
    pub end_sites: Option<usize>,
    pub channels: Option<usize>,
    /// BVH only: distinct rotation orders of the non-root joints, e.g. `["XYZ"]`.
    pub rotation_orders: Vec<String>,
    pub joints_found: Vec<FoundJoint>,
    pub joints_missing: Vec<MissingJoint>,
    /// Source joints no unified joint maps to (helpers, legs, props).
    pub unmapped_source_joints: Vec<String>,
    /// SMPL-X files: their short string members by name (BEAT2's `model`
    /// and `gender`, SHOW's `speaker_name`); empty for other formats.
    pub text_members: BTreeMap<String, String>,
    /// Includes a warning when the file's `gender` names another body
    /// model than the SMPL-X model in use.
    pub warnings: Vec<String>,
    /// The check against an audio file, when one was given (see
    /// [`Inspection::align`]).
    pub alignment: Option<Alignment>,
}

impl Inspection {
    /// Checks this recording's motion against `audio_s` seconds of audio,
    /// as `scan` does.
    pub fn align(&self, audio_s: f64, config: &AlignmentConfig) -> Alignment {
        let name = self.file.file_name().unwrap_or_default().to_string_lossy();
        let claims = Claims {
            frame_rate: self.fps,
            data_frames: self.frames,
            declared_s: self.declared_s,
            file_name_fps: alignment::fps_in_name(&name),
        };
        alignment::check(&claims, audio_s, config)
    }
}

/// Why a recording cannot be inspected.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    /// Boxed: a load error is large, and inspecting is not a hot path.
    #[error(transparent)]
    Load(Box<LoadError>),
    #[error("{}: no built-in corpus fits this file; pass --corpus ({known}){}", path.display(),
        refusals.iter().map(|r| format!("\n  {r}")).collect::<String>())]
    NoCorpus {
        path: PathBuf,
        known: String,
        /// Why each built-in corpus of the file's extension refused it.
        refusals: Vec<String>,
    },
}

impl From<LoadError> for InspectError {
    fn from(e: LoadError) -> Self {
        InspectError::Load(Box::new(e))
    }
}

/// Inspects a recording. With no `spec`, the corpus is guessed among the
/// built-in ones whose recordings have the file's extension (see [`guess`]).
pub fn inspect(
    path: &Path,
    spec: Option<&CorpusSpec>,
    fps: Option<f64>,
) -> Result<Inspection, InspectError> {
    let guessed;
    let (spec, corpus_guessed) = match spec {
        Some(spec) => (spec, false),
        None => {
            guessed = guess(path)?;
            (&guessed, true)
        }
    };
    let summary = Source::open(path, spec, fps)?.summary()?;
    let joints_found = JOINT_NAMES
        .iter()
        .zip(&spec.joints)
        .filter(|(unified, _)| {
            !summary
                .joints_missing
                .iter()
                .any(|m| m.unified == **unified)
        })
        .map(|(unified, source)| FoundJoint {
            unified,
            source: source.clone(),
        })
        .collect();
    let unmapped_source_joints = summary
        .source_joints
        .iter()
        .filter(|name| !spec.joints.contains(name))
        .cloned()
        .collect();
    let bvh = summary.bvh.as_ref();
    Ok(Inspection {
        file: path.to_path_buf(),
        corpus: spec.name.clone(),
        corpus_guessed,
        format: spec.format,
        fps: summary.frame_rate,
        frames: summary.source_frames,
        declared_frames: summary.declared_frames,
        duration_s: summary.source_frames as f64 / summary.frame_rate.effective,
        declared_s: summary.declared_s,
        frames_15hz: summary.frames_15hz,
        segments: summary.segments,
        source_joints: summary.source_joints.len(),
        end_sites: bvh.map(|b| b.end_sites),
        channels: bvh.map(|b| b.channels),
        rotation_orders: bvh.map(|b| b.rotation_orders.clone()).unwrap_or_default(),
        joints_found,
        joints_missing: summary.joints_missing,
        unmapped_source_joints,
        text_members: summary.text,
        warnings: summary.warnings,
        alignment: None,
    })
}

/// The built-in corpus a file fits best, among those whose recordings have
/// its extension: the file must open as that corpus's format reads it, and
/// then the most source joints found wins, then agreement with what the
/// corpus ships (BEAT, Trinity and ZEGGS share joint names but not Euler
/// orders; SHOW ships 12 PCA values per hand, Streamer 45). Ties go to the
/// first in the built-in order. A file every candidate refuses for the same
/// reason (it is missing, or not a BVH, pickle or `.npz` at all) gives that
/// error; one they refuse for different reasons lists each.
pub fn guess(path: &Path) -> Result<CorpusSpec, InspectError> {
    let mut extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if extension == "pickle" {
        extension = "pkl".into();
    }
    let mut best: Option<((usize, bool), CorpusSpec)> = None;
    let mut refusals = Vec::new();
    for name in builtin_names() {
        let spec = CorpusSpec::find(name)?;
        if spec.format.extension() != extension {
            continue;
        }
        match Source::open(path, &spec, None) {
            Ok(source) => {
                let score = source.fit();
                if best.as_ref().is_none_or(|(s, _)| score > *s) {
                    best = Some((score, spec));
                }
            }
            Err(e) => refusals.push((name, e)),
        }
    }
    if let Some((_, spec)) = best {
        return Ok(spec);
    }
    let same_reason = refusals
        .windows(2)
        .all(|w| w[0].1.to_string() == w[1].1.to_string());
    if same_reason && !refusals.is_empty() {
        return Err(refusals.swap_remove(0).1.into());
    }
    Err(InspectError::NoCorpus {
        path: path.to_path_buf(),
        known: builtin_names().collect::<Vec<_>>().join(", "),
        refusals: refusals
            .iter()
            .map(|(name, e)| format!("{name}: {e}"))
            .collect(),
    })
}
