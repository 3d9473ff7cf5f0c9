//! Describing one recording without converting it (`gestadapt inspect`):
//! its corpus, frame rates, frame counts and which unified joints it has.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::load::{
    bvh_header_warnings, frame_count_warning, load_segments, LoadError, TED_JOINT_NAMES,
};
use crate::resample::{FrameRate, Schedule};
use crate::skeleton::JOINT_NAMES;
use crate::spec::{builtin_names, CorpusSpec, Format, SpecError};
use crate::unify::{JointMap, MissingJoint};
use gestadapt_formats::bvh::{BvhError, BvhReader, Header};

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
}

/// Why a recording cannot be inspected.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(transparent)]
    Bvh(#[from] BvhError),
    #[error(transparent)]
    Load(#[from] LoadError),
    #[error("{}: no built-in corpus fits this file; pass --corpus ({known})", path.display())]
    NoCorpus { path: PathBuf, known: String },
}

fn rotation_orders(header: &Header) -> Vec<String> {
    let mut orders: Vec<String> = header
        .joints
        .iter()
        .filter(|j| j.parent.is_some())
        .map(|j| j.rotation_order())
        .filter(|o| !o.is_empty())
        .collect();
    orders.sort();
    orders.dedup();
    orders
}

/// The built-in spec that fits a header best: most unified joints found, then
/// the expected rotation order (BEAT, Trinity and ZEGGS share joint names but
/// not Euler orders).
fn guess_spec(header: &Header) -> Result<CorpusSpec, SpecError> {
    let orders = rotation_orders(header);
    let mut best: Option<((usize, bool), CorpusSpec)> = None;
    for name in builtin_names() {
        let spec = CorpusSpec::find(name)?;
        let found = spec
            .joints
            .iter()
            .filter(|j| header.joint_index(j).is_some())
            .count();
        let order_matches = spec
            .rotation_order
            .as_ref()
            .is_some_and(|o| orders == [o.clone()]);
        let score = (found, order_matches);
        if best.as_ref().is_none_or(|(s, _)| score > *s) {
            best = Some((score, spec));
        }
    }
    Ok(best.expect("there are built-in specs").1)
}

/// Inspects a recording. With no `spec`, the corpus is guessed: a BVH
/// file's from its skeleton, other files' from which built-in spec of their
/// format fits what they hold.
pub fn inspect(
    path: &Path,
    spec: Option<&CorpusSpec>,
    fps: Option<f64>,
) -> Result<Inspection, InspectError> {
    let is_bvh = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bvh"));
    match spec {
        Some(spec) if spec.format != Format::Bvh => inspect_other(path, spec, false, fps),
        None if !is_bvh => inspect_other(path, &guess_other_spec(path)?, true, fps),
        _ => inspect_bvh(path, spec, fps),
    }
}

/// The first built-in spec of the file's format that reads it: a TED export
/// or an SMPL-X file with the spec's keys, and, for the pickles, the spec's
/// hand width (SHOW ships 12 PCA values per hand, Streamer 45).
fn guess_other_spec(path: &Path) -> Result<CorpusSpec, InspectError> {
    let extension = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let formats: &[Format] = match extension.as_str() {
        "pkl" | "pickle" => &[Format::SmplxPickle],
        "npz" => &[Format::TedExport, Format::SmplxNpz],
        _ => &[],
    };
    for name in builtin_names() {
        let spec = CorpusSpec::find(name)?;
        if !formats.contains(&spec.format) {
            continue;
        }
        let fits = match spec.format {
            Format::TedExport => gestadapt_formats::npz::NpzReader::open(path)
                .is_ok_and(|npz| npz.contains("skeletons_3d")),
            _ => crate::load::smplx::summarise(path, &spec, None).is_ok_and(|s| {
                let expected = spec.smplx.as_ref().and_then(|x| x.hand_values);
                s.hand_values.is_none() || s.hand_values == expected
            }),
        };
        if fits {
            return Ok(spec);
        }
    }
    Err(InspectError::NoCorpus {
        path: path.to_path_buf(),
        known: builtin_names().collect::<Vec<_>>().join(", "),
    })
}

/// Every format but BVH. TED exports are loaded as `convert` would load
/// them (to count segments); SMPL-X files are only read, so no body model is
/// needed to inspect them.
fn inspect_other(
    path: &Path,
    spec: &CorpusSpec,
    corpus_guessed: bool,
    fps: Option<f64>,
) -> Result<Inspection, InspectError> {
    let (source_names, frames, frame_rate, frames_15hz, segments, warnings, text_members): (
        &[&str],
        _,
        _,
        _,
        _,
        _,
        _,
    ) = match spec.format {
        Format::TedExport => {
            let takes = load_segments(path, spec, fps)?;
            let first = &takes[0];
            let frames_15hz = takes.iter().map(|t| t.frames.len() as u64).sum();
            (
                &TED_JOINT_NAMES,
                first.source_frames,
                first.frame_rate,
                frames_15hz,
                takes.len(),
                first.warnings.clone(),
                BTreeMap::new(),
            )
        }
        _ => {
            let summary = crate::load::smplx::summarise(path, spec, fps)?;
            let frames = summary.frames as u64;
            let frames_15hz = Schedule::new(summary.frame_rate.effective).output_frames(frames);
            (
                &crate::smplx::JOINT_NAMES,
                frames,
                summary.frame_rate,
                frames_15hz,
                1,
                summary.warnings,
                summary.text,
            )
        }
    };
    Ok(Inspection {
        file: path.to_path_buf(),
        corpus: spec.name.clone(),
        corpus_guessed,
        format: spec.format,
        fps: frame_rate,
        frames,
        declared_frames: None,
        duration_s: frames as f64 / frame_rate.effective,
        frames_15hz,
        segments,
        source_joints: source_names.len(),
        end_sites: None,
        channels: None,
        rotation_orders: Vec::new(),
        joints_found: JOINT_NAMES
            .iter()
            .zip(&spec.joints)
            .map(|(unified, source)| FoundJoint {
                unified,
                source: source.clone(),
            })
            .collect(),
        joints_missing: Vec::new(),
        unmapped_source_joints: source_names
            .iter()
            .filter(|n| !spec.joints.iter().any(|j| j == *n))
            .map(|n| n.to_string())
            .collect(),
        text_members,
        warnings,
    })
}

fn inspect_bvh(
    path: &Path,
    spec: Option<&CorpusSpec>,
    fps: Option<f64>,
) -> Result<Inspection, InspectError> {
    let mut reader = BvhReader::open(path)?;
    let header = reader.header().clone();
    let (spec, corpus_guessed) = match spec {
        Some(s) => (s.clone(), false),
        None => (guess_spec(&header)?, true),
    };
    let mut values = vec![0.0; header.channel_count];
    while reader.read_frame(&mut values)? {}
    let frames = reader.frames_read();
    let fps_resolved = FrameRate::resolve(fps, header.declared_fps(), spec.default_fps);
    let mut warnings = bvh_header_warnings(&header, &spec);
    warnings.extend(fps_resolved.disagreement());
    warnings.extend(frame_count_warning(header.declared_frames, frames));
    let joints_missing = JointMap::resolve(&spec, |n| header.joint_index(n))
        .err()
        .unwrap_or_default();
    let joints_found = JOINT_NAMES
        .iter()
        .zip(&spec.joints)
        .filter(|(unified, _)| !joints_missing.iter().any(|m| m.unified == **unified))
        .map(|(unified, source)| FoundJoint {
            unified,
            source: source.clone(),
        })
        .collect();
    let unmapped_source_joints = header
        .joints
        .iter()
        .filter(|j| !j.is_end_site && !spec.joints.contains(&j.name))
        .map(|j| j.name.clone())
        .collect();
    Ok(Inspection {
        file: path.to_path_buf(),
        corpus: spec.name.clone(),
        corpus_guessed,
        format: Format::Bvh,
        fps: fps_resolved,
        frames,
        declared_frames: header.declared_frames,
        duration_s: frames as f64 / fps_resolved.effective,
        frames_15hz: Schedule::new(fps_resolved.effective).output_frames(frames),
        segments: 1,
        source_joints: header.joints.iter().filter(|j| !j.is_end_site).count(),
        end_sites: Some(header.joints.iter().filter(|j| j.is_end_site).count()),
        channels: Some(header.channel_count),
        rotation_orders: rotation_orders(&header),
        joints_found,
        joints_missing,
        unmapped_source_joints,
        text_members: BTreeMap::new(),
        warnings,
    })
}
