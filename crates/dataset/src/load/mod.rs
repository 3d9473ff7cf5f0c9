//! Reading one recording in its native format into unified joints at 15 Hz.
//!
//! A format reader ([`gestadapt_formats::bvh`]) gives source frames; the per-format
//! loaders here pick the frame rate, run the 15 Hz schedule (decimating, or
//! interpolating rotations), evaluate forward kinematics on the source's own
//! skeleton and map the result onto the unified one. [`Take`] is what they
//! all produce.

mod bvh;
pub mod smplx;
mod ted;

pub use bvh::{bvh_header_warnings, frame_count_warning};
pub use ted::TED_JOINT_NAMES;

use std::path::{Path, PathBuf};

use crate::features::{self, EncodeError, Joints, FEATURE_DIM};
use crate::resample::FrameRate;
use crate::spec::{CorpusSpec, Format};
use crate::unify::{self, MissingJoint};
use gestadapt_formats::bvh::BvhError;

/// A recording that cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error(transparent)]
    Pickle(#[from] gestadapt_formats::pickle::PickleFileError),
    #[error(transparent)]
    Npz(#[from] gestadapt_formats::npz::NpzError),
    #[error(transparent)]
    Smplx(#[from] crate::smplx::SmplxError),
    #[error("corpus `{corpus}` needs an SMPL-X model (pass --smplx-model PATH; `gestadapt synth` writes a synthetic one): {source}")]
    Model {
        corpus: String,
        source: Box<crate::smplx::SmplxError>,
    },
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("{}: has {segments} segments (missing frames split it); load it with `load_segments`", path.display())]
    Segmented { path: PathBuf, segments: usize },
    #[error("{}: lacks joint{} required by corpus `{corpus}`: {}", path.display(),
        if missing.len() == 1 { "" } else { "s" },
        missing.iter().map(|m| format!("{} (unified {})", m.source, m.unified)).collect::<Vec<_>>().join(", "))]
    MissingJoints {
        path: PathBuf,
        corpus: String,
        missing: Vec<MissingJoint>,
    },
    #[error("{}: frame {frame} (15 Hz): {source}", path.display())]
    Encode {
        path: PathBuf,
        frame: usize,
        source: EncodeError,
    },
}

/// One recording's unified joints at 15 Hz.
#[derive(Clone, Debug)]
pub struct Take {
    pub path: PathBuf,
    pub corpus: String,
    pub frame_rate: FrameRate,
    /// Data frames in the file at its native rate.
    pub source_frames: u64,
    /// The header's frame count, when it has one.
    pub declared_frames: Option<f64>,
    /// 15 Hz frames in metres and canonical axes, world origin.
    pub frames: Vec<Joints>,
    /// Which contiguous part of the recording this is, when a source with
    /// missing frames was split at its gaps (the id's `#segN`).
    pub segment: Option<usize>,
    /// 15 Hz index of the first frame within the whole recording (0 unless
    /// this is a later segment), so audio stays aligned.
    pub first_frame: usize,
    /// Things the reader tolerated, for the log.
    pub warnings: Vec<String>,
}

impl Take {
    /// The frames in the recording frame (see [`unify::to_recording_frame`]).
    pub fn recording_frames(&self) -> Vec<Joints> {
        let mut frames = self.frames.clone();
        unify::to_recording_frame(&mut frames);
        frames
    }

    /// Encodes the recording-frame joints into 123-D features.
    pub fn features(&self) -> Result<Vec<[f64; FEATURE_DIM]>, LoadError> {
        self.recording_frames()
            .iter()
            .enumerate()
            .map(|(frame, joints)| {
                features::encode(joints).map_err(|source| LoadError::Encode {
                    path: self.path.clone(),
                    frame,
                    source,
                })
            })
            .collect()
    }
}

/// Loads a recording of the corpus `spec` describes. `fps` overrides the
/// frame rate of the file and of the spec. A source whose missing frames
/// split it into several segments is an error here: see [`load_segments`].
pub fn load(path: &Path, spec: &CorpusSpec, fps: Option<f64>) -> Result<Take, LoadError> {
    let mut takes = load_segments(path, spec, fps)?;
    match takes.len() {
        1 => Ok(takes.pop().expect("one take")),
        segments => Err(LoadError::Segmented {
            path: path.to_path_buf(),
            segments,
        }),
    }
}

/// Loads a recording as its contiguous segments: one [`Take`] for every
/// format but TED-Expressive, whose undetected frames split a clip.
pub fn load_segments(
    path: &Path,
    spec: &CorpusSpec,
    fps: Option<f64>,
) -> Result<Vec<Take>, LoadError> {
    match spec.format {
        Format::Bvh => Ok(vec![bvh::load(path, spec, fps)?]),
        Format::SmplxPickle | Format::SmplxNpz => Ok(vec![smplx::load(path, spec, fps)?]),
        Format::TedExport => ted::load_segments(path, spec, fps),
    }
}
