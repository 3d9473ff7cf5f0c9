//! Reading one recording in its native format: a [`Source`] per file.
//!
//! [`Source::open`] reads what a file says about itself (a BVH header, the
//! arrays of an SMPL-X or TED-Expressive file) and settles its frame rate.
//! [`Source::summary`] then describes it without converting it (what
//! `inspect` and `scan` report), and [`Source::segments`] converts it into
//! unified joints at 15 Hz: it runs the 15 Hz schedule (decimating, or
//! interpolating rotations), evaluates forward kinematics on the source's own
//! skeleton and maps the result onto the unified one. [`Take`] is what every
//! format produces. The formats' own types are in the child modules; this
//! module is the one place that picks one by the corpus's format.

mod bvh;
mod smplx;
mod ted;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::features::{self, EncodeError, Joints, FEATURE_DIM};
use crate::resample::FrameRate;
use crate::spec::{CorpusSpec, Format};
use crate::unify::{self, JointMap, MissingJoint};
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
    #[error("{}: {source}", path.display())]
    Limit {
        path: PathBuf,
        source: gestadapt_formats::limits::LimitError,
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

/// What a recording holds, read without converting it.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    pub frame_rate: FrameRate,
    /// Data frames in the file at its native rate.
    pub source_frames: u64,
    /// The header's frame count, when it has one.
    pub declared_frames: Option<f64>,
    /// The duration the file gives apart from its data lines: a BVH
    /// header's `Frames:` × `Frame Time:`, a TED clip's end − start time.
    pub declared_s: Option<f64>,
    /// Frames the conversion gives at 15 Hz, over all segments.
    pub frames_15hz: u64,
    /// Contiguous parts (more than one when missing frames split the source).
    pub segments: usize,
    /// The source skeleton's joints in its order (BVH joints with channels,
    /// the 55 SMPL-X joints, the 43 TED keypoints).
    pub source_joints: Vec<String>,
    /// Unified joints whose source joint the file lacks (a load refuses it).
    pub joints_missing: Vec<MissingJoint>,
    /// BVH only: what its header declares beyond the joints.
    pub bvh: Option<BvhLayout>,
    /// SMPL-X separate-array files: values per hand and frame.
    pub hand_values: Option<usize>,
    /// SMPL-X files: their short string members by name (BEAT2's `model`
    /// and `gender`, SHOW's `speaker_name`).
    pub text: BTreeMap<String, String>,
    /// Things the reader tolerated, as a load would log them.
    pub warnings: Vec<String>,
}

/// A BVH header's End Sites, channels and rotation orders.
#[derive(Clone, Debug, PartialEq)]
pub struct BvhLayout {
    pub end_sites: usize,
    pub channels: usize,
    /// Distinct rotation orders of the non-root joints, e.g. `["XYZ"]`.
    pub rotation_orders: Vec<String>,
}

/// One recording, opened as its corpus's format reads it.
pub struct Source<'a> {
    path: PathBuf,
    spec: &'a CorpusSpec,
    format: FormatSource,
}

enum FormatSource {
    Bvh(bvh::BvhSource),
    Smplx(smplx::SmplxSource),
    Ted(ted::TedSource),
}

impl<'a> Source<'a> {
    /// Opens a recording of the corpus `spec` describes. `fps` overrides
    /// the frame rate of the file and of the spec. Only what the file says
    /// about itself is read: a BVH's header, an SMPL-X or TED file's arrays
    /// (checked for shape and finiteness). An SMPL-X body model is not
    /// needed until [`Source::segments`].
    pub fn open(path: &Path, spec: &'a CorpusSpec, fps: Option<f64>) -> Result<Self, LoadError> {
        let format = match spec.format {
            Format::Bvh => FormatSource::Bvh(bvh::BvhSource::open(path, spec, fps)?),
            Format::SmplxPickle | Format::SmplxNpz => {
                FormatSource::Smplx(smplx::SmplxSource::open(path, spec, fps)?)
            }
            Format::TedExport => FormatSource::Ted(ted::TedSource::open(path, spec, fps)?),
        };
        Ok(Source {
            path: path.to_path_buf(),
            spec,
            format,
        })
    }

    /// How well the file fits its corpus, for guessing the corpus of a file:
    /// how many of the spec's source joints it has, then whether it agrees
    /// with what the corpus ships (a BVH's rotation order, an SMPL-X file's
    /// hand width). Higher is better.
    pub fn fit(&self) -> (usize, bool) {
        let found = self
            .spec
            .joints
            .iter()
            .filter(|name| self.joint_index(name).is_some())
            .count();
        let agrees = match &self.format {
            FormatSource::Bvh(source) => source.rotation_order_agrees(self.spec),
            FormatSource::Smplx(source) => source.hand_width_agrees(self.spec),
            FormatSource::Ted(_) => true,
        };
        (found, agrees)
    }

    /// Describes the recording without converting it. A BVH's data lines
    /// are read (and checked) to count them; other formats were read whole
    /// by [`Source::open`].
    pub fn summary(&mut self) -> Result<Summary, LoadError> {
        let joints_missing = JointMap::resolve(self.spec, |name| self.joint_index(name))
            .err()
            .unwrap_or_default();
        let mut summary = match &mut self.format {
            FormatSource::Bvh(source) => source.summary(self.spec)?,
            FormatSource::Smplx(source) => source.summary(),
            FormatSource::Ted(source) => source.summary(),
        };
        summary.joints_missing = joints_missing;
        Ok(summary)
    }

    /// Converts the recording into its contiguous segments at 15 Hz: one
    /// [`Take`] for every format but TED-Expressive, whose undetected frames
    /// split a clip.
    pub fn segments(self) -> Result<Vec<Take>, LoadError> {
        let map =
            JointMap::resolve(self.spec, |name| self.joint_index(name)).map_err(|missing| {
                LoadError::MissingJoints {
                    path: self.path.clone(),
                    corpus: self.spec.name.clone(),
                    missing,
                }
            })?;
        match self.format {
            FormatSource::Bvh(source) => Ok(vec![source.take(self.spec, &map)?]),
            FormatSource::Smplx(source) => Ok(vec![source.take(self.spec, &map)?]),
            FormatSource::Ted(source) => source.takes(self.spec, &map),
        }
    }

    /// The source joint of this name, by its index in the source skeleton.
    fn joint_index(&self, name: &str) -> Option<usize> {
        match &self.format {
            FormatSource::Bvh(source) => source.joint_index(name),
            FormatSource::Smplx(_) => crate::smplx::JOINT_NAMES.iter().position(|n| *n == name),
            FormatSource::Ted(_) => ted::TED_JOINT_NAMES.iter().position(|n| *n == name),
        }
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

/// Loads a recording as its contiguous segments (see [`Source::segments`]).
/// An SMPL-X corpus's body model is loaded first, so a missing one is the
/// error (it is what every file of the corpus lacks), not the first flaw of
/// the file.
pub fn load_segments(
    path: &Path,
    spec: &CorpusSpec,
    fps: Option<f64>,
) -> Result<Vec<Take>, LoadError> {
    if spec.smplx.is_some() {
        body_model(spec)?;
    }
    Source::open(path, spec, fps)?.segments()
}

/// The SMPL-X body model of a corpus whose spec has an `[smplx]` section
/// (loaded once, then shared).
fn body_model(spec: &CorpusSpec) -> Result<std::sync::Arc<crate::smplx::SmplxModel>, LoadError> {
    let smplx = spec
        .smplx
        .as_ref()
        .expect("spec validation gives every SMPL-X format an [smplx] section");
    smplx.body_model().map_err(|source| LoadError::Model {
        corpus: spec.name.clone(),
        source: Box::new(source),
    })
}

/// The most frames a motion at `fps` may have: the `max_duration_s` limit.
pub(crate) fn max_source_frames(fps: f64) -> u64 {
    // The cast saturates for any rate.
    (gestadapt_formats::limits::limits().max_duration_s * fps).floor() as u64
}

/// Refuses a motion of `frames` frames at `fps` that lasts longer than the
/// `max_duration_s` limit; `read_all` says whether every frame was read
/// (else the reader stopped at the first one past the limit).
pub(crate) fn check_motion_length(
    path: &Path,
    frames: u64,
    fps: f64,
    read_all: bool,
) -> Result<(), LoadError> {
    let what = if read_all {
        format!("the motion ({frames} frames at {fps} fps)")
    } else {
        format!("the motion (read up to frame {frames} at {fps} fps)")
    };
    gestadapt_formats::limits::limits()
        .check_duration(&what, frames as f64 / fps)
        .map_err(|source| LoadError::Limit {
            path: path.to_path_buf(),
            source,
        })
}
