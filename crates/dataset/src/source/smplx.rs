//! SMPL-X parameter files: SHOW and Streamer pickles, BEAT2 `.npz`.
//!
//! Per frame: the pose (separate arrays, or one 165-D vector in SMPL-X or
//! TalkSHOW order) becomes 55 axis-angle triples with the hands expanded
//! (PCA coefficients through the model's components, plus `hands_mean` unless
//! the corpus uses `flat_hand_mean`), then forward kinematics on the model's
//! rest joints for the file's betas. At a non-integer rate ratio each 15 Hz
//! frame slerps the joint rotations of its two neighbours (never the
//! axis-angle components).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};

use super::{LoadError, Summary, Take};
use crate::resample::{FrameRate, Schedule};
use crate::skeleton::Side;
use crate::smplx::{
    full_pose_from_vector, model_gender, normalise_gender, FullPose, HandMean, PoseParts,
    SmplxModel, HAND_POSE_DIM, JOINT_COUNT, JOINT_NAMES,
};
use crate::spec::{CorpusSpec, Format, PoseSource, SmplxSpec};
use crate::unify::JointMap;
use gestadapt_formats::array::Array;
use gestadapt_formats::npz::NpzReader;

/// One frame's parameters.
struct Frame {
    pose: FullPose,
    transl_m: [f64; 3],
}

/// The named arrays of a parameter file, and its short text members.
struct Arrays {
    path: PathBuf,
    arrays: BTreeMap<String, Array>,
    /// String members (BEAT2's `model` and `gender`, SHOW's
    /// `speaker_name`), each element's text joined by `, `.
    text: BTreeMap<String, String>,
}

impl Arrays {
    fn invalid(&self, message: String) -> LoadError {
        LoadError::Invalid {
            path: self.path.clone(),
            message,
        }
    }

    /// `key` as rows of `width` finite values: (frames, rows, values). Shapes
    /// (width), (T, width) and (T, 1, width) count.
    fn rows(&self, key: &str, width: Option<usize>) -> Result<(usize, usize, Vec<f64>), LoadError> {
        let array = self
            .arrays
            .get(key)
            .ok_or_else(|| self.invalid(format!("lacks the array `{key}`")))?;
        let (frames, found_width) = match array.shape[..] {
            [w] => (1, w),
            [t, w] | [t, 1, w] => (t, w),
            _ => {
                return Err(self.invalid(format!(
                    "`{key}` has shape {:?}, expected (values), (frames, values) or (frames, 1, values)",
                    array.shape
                )))
            }
        };
        if let Some(w) = width.filter(|w| *w != found_width) {
            return Err(self.invalid(format!(
                "`{key}` has {found_width} values per frame, expected {w}"
            )));
        }
        let values = array.to_f64().ok_or_else(|| {
            self.invalid(format!("`{key}` is {}, not numeric", array.dtype_name()))
        })?;
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(self.invalid(format!(
                "`{key}` frame {} holds a non-finite value",
                k / found_width.max(1)
            )));
        }
        Ok((frames, found_width, values))
    }
}

/// The members a loader of this spec reads: the pose arrays, betas,
/// translation and the frame rate. Nothing else of an `.npz` is decoded,
/// so an extra member of any dtype (an object array, say) never stops a load.
fn wanted_members(smplx: &SmplxSpec) -> Vec<&str> {
    let mut keys: Vec<&str> = match &smplx.pose {
        PoseSource::Vector { key, .. } => vec![key.as_str()],
        PoseSource::Separate => vec![
            "global_orient",
            "body_pose_axis",
            "body_pose",
            "left_hand_pose",
            "right_hand_pose",
            "jaw_pose",
            "leye_pose",
            "reye_pose",
        ],
    };
    keys.push(&smplx.betas_key);
    keys.extend(smplx.transl_key.as_deref());
    keys.push("mocap_frame_rate");
    keys
}

/// Longest string member kept for display, in elements and characters per
/// element; longer ones are not text worth showing.
const MAX_TEXT_ELEMENTS: usize = 16;
const MAX_TEXT_CHARS: usize = 256;

fn smplx_spec(spec: &CorpusSpec) -> &SmplxSpec {
    spec.smplx
        .as_ref()
        .expect("spec validation gives every SMPL-X format an [smplx] section")
}

fn read_arrays(path: &Path, spec: &CorpusSpec) -> Result<Arrays, LoadError> {
    let smplx = smplx_spec(spec);
    let mut arrays = BTreeMap::new();
    let mut text = BTreeMap::new();
    match spec.format {
        Format::SmplxNpz => {
            let mut npz = NpzReader::open(path)?;
            for key in wanted_members(smplx) {
                if npz.contains(key) {
                    arrays.insert(key.to_string(), npz.read(key)?);
                }
            }
            // Short string members, found from their headers alone; one that
            // does not decode is left out, not an error.
            for name in npz.names().to_vec() {
                let Ok(header) = npz.header(&name) else {
                    continue;
                };
                let is_text = header.descr.get(1..2).is_some_and(|c| c == "U" || c == "S")
                    && header.descr[2..]
                        .parse::<usize>()
                        .is_ok_and(|w| w <= MAX_TEXT_CHARS)
                    && header.shape.iter().product::<usize>() <= MAX_TEXT_ELEMENTS;
                if let Some(strings) = is_text.then(|| npz.read(&name).ok()?.strings()).flatten() {
                    text.insert(name, strings.join(", "));
                }
            }
        }
        _ => {
            let value = gestadapt_formats::pickle::load(path)?;
            let entries = value.as_dict().ok_or_else(|| LoadError::Invalid {
                path: path.to_path_buf(),
                message: "the pickle holds no dict of SMPL-X parameters".into(),
            })?;
            for (k, v) in entries {
                let Some(k) = k.as_str() else { continue };
                if let Some(array) = v.as_array() {
                    arrays.insert(k.to_string(), array.clone());
                } else if let Some(s) = v.as_str().filter(|s| s.chars().count() <= MAX_TEXT_CHARS) {
                    text.insert(k.to_string(), s.to_string());
                }
            }
        }
    }
    Ok(Arrays {
        path: path.to_path_buf(),
        arrays,
        text,
    })
}

/// A hand's 45 axis-angle values from the file's `width` values.
fn hand_pose(
    model: &SmplxModel,
    side: Side,
    values: &[f64],
    mean: HandMean,
) -> Result<[f64; HAND_POSE_DIM], LoadError> {
    if values.len() == HAND_POSE_DIM {
        let mut pose: [f64; HAND_POSE_DIM] = values.try_into().expect("length checked");
        if mean == HandMean::Model {
            pose.iter_mut()
                .zip(model.hands_mean(side))
                .for_each(|(p, m)| *p += m);
        }
        return Ok(pose);
    }
    Ok(model.expand_hand_pca(side, values, mean)?)
}

fn frames(arrays: &Arrays, smplx: &SmplxSpec, model: &SmplxModel) -> Result<Vec<Frame>, LoadError> {
    let mut poses: Vec<FullPose> = Vec::new();
    match &smplx.pose {
        PoseSource::Vector { key, layout } => {
            let (count, _, values) = arrays.rows(key, Some(3 * JOINT_COUNT))?;
            for t in 0..count {
                let mut pose = full_pose_from_vector(&values[165 * t..165 * (t + 1)], *layout)?;
                model.apply_hand_mean(&mut pose, smplx.hand_mean);
                poses.push(pose);
            }
        }
        PoseSource::Separate => {
            let (count, _, global) = arrays.rows("global_orient", Some(3))?;
            let (_, _, body) = arrays.rows(body_key(arrays), Some(63))?;
            let optional = |key: &str| -> Result<Vec<f64>, LoadError> {
                if arrays.arrays.contains_key(key) {
                    Ok(arrays.rows(key, Some(3))?.2)
                } else {
                    Ok(vec![0.0; 3 * count])
                }
            };
            let (jaw, leye, reye) = (
                optional("jaw_pose")?,
                optional("leye_pose")?,
                optional("reye_pose")?,
            );
            let (_, lw, left) = arrays.rows("left_hand_pose", None)?;
            let (_, rw, right) = arrays.rows("right_hand_pose", None)?;
            for (key, values, width) in [
                ("body_pose_axis", &body, 63),
                ("left_hand_pose", &left, lw),
                ("right_hand_pose", &right, rw),
                ("jaw_pose", &jaw, 3),
                ("leye_pose", &leye, 3),
                ("reye_pose", &reye, 3),
            ] {
                if values.len() != count * width {
                    return Err(arrays.invalid(format!(
                        "`{key}` has {} frames, `global_orient` {count}",
                        values.len() / width.max(1)
                    )));
                }
            }
            let triple = |v: &[f64], t: usize| [v[3 * t], v[3 * t + 1], v[3 * t + 2]];
            for t in 0..count {
                let parts = PoseParts {
                    global_orient: triple(&global, t),
                    body: body[63 * t..63 * (t + 1)]
                        .try_into()
                        .expect("width checked"),
                    jaw: triple(&jaw, t),
                    leye: triple(&leye, t),
                    reye: triple(&reye, t),
                    left_hand: hand_pose(
                        model,
                        Side::Left,
                        &left[lw * t..lw * (t + 1)],
                        smplx.hand_mean,
                    )?,
                    right_hand: hand_pose(
                        model,
                        Side::Right,
                        &right[rw * t..rw * (t + 1)],
                        smplx.hand_mean,
                    )?,
                };
                poses.push(parts.to_full_pose());
            }
        }
    }
    let transl = match &smplx.transl_key {
        Some(key) if arrays.arrays.contains_key(key) => {
            let (count, _, values) = arrays.rows(key, Some(3))?;
            if count != poses.len() {
                return Err(arrays.invalid(format!(
                    "`{key}` has {count} frames, the pose {}",
                    poses.len()
                )));
            }
            values
        }
        _ => vec![0.0; 3 * poses.len()],
    };
    Ok(poses
        .into_iter()
        .enumerate()
        .map(|(t, pose)| Frame {
            pose,
            transl_m: [transl[3 * t], transl[3 * t + 1], transl[3 * t + 2]],
        })
        .collect())
}

/// SHOW and Streamer call the body pose `body_pose_axis`; smplx's own name,
/// `body_pose`, is accepted too.
fn body_key(arrays: &Arrays) -> &'static str {
    if arrays.arrays.contains_key("body_pose_axis") {
        "body_pose_axis"
    } else {
        "body_pose"
    }
}

/// The frame rate: `fps`, else the file's own (BEAT2's `mocap_frame_rate`;
/// SHOW and Streamer pickles have none), else the corpus default.
fn frame_rate(arrays: &Arrays, spec: &CorpusSpec, fps: Option<f64>) -> FrameRate {
    let file_fps = arrays
        .arrays
        .get("mocap_frame_rate")
        .and_then(|a| a.to_f64()?.first().copied());
    FrameRate::resolve(fps, file_fps, spec.default_fps)
}

/// A warning when the file's `gender` member names another body model than
/// the SMPL-X model in use: its rest joints, so its bone directions, are
/// not those the parameters were fitted with.
fn gender_warning(arrays: &Arrays, model: &Path) -> Option<String> {
    let written = arrays.text.get("gender")?;
    let file_gender = normalise_gender(written)?;
    let model_gender = model_gender(model)?;
    (file_gender != model_gender).then(|| {
        format!(
            "the file's `gender` is `{written}`, but the SMPL-X model {} is {model_gender}; \
             its rest joints differ from those the parameters were fitted with \
             (pass --smplx-model with the {file_gender} model)",
            model.display()
        )
    })
}

/// Between two frames: joint rotations slerped, translations lerped.
fn interpolate(a: &Frame, b: &Frame, w: f64) -> Frame {
    let mut pose = a.pose;
    for (j, triple) in pose.iter_mut().enumerate() {
        let qa = UnitQuaternion::from_scaled_axis(Vector3::from(a.pose[j]));
        let qb = UnitQuaternion::from_scaled_axis(Vector3::from(b.pose[j]));
        *triple = qa.slerp(&qb, w).scaled_axis().into();
    }
    let transl_m = std::array::from_fn(|k| a.transl_m[k] + (b.transl_m[k] - a.transl_m[k]) * w);
    Frame { pose, transl_m }
}

/// An SMPL-X parameter file whose arrays are read.
pub(super) struct SmplxSource {
    arrays: Arrays,
    frames: usize,
    frame_rate: FrameRate,
    hand_values: Option<usize>,
    warnings: Vec<String>,
}

impl SmplxSource {
    /// Reads the file's arrays and checks the pose's: no body model needed.
    pub(super) fn open(
        path: &Path,
        spec: &CorpusSpec,
        fps: Option<f64>,
    ) -> Result<Self, LoadError> {
        let smplx = smplx_spec(spec);
        let arrays = read_arrays(path, spec)?;
        let (frames, hand_values) = match &smplx.pose {
            PoseSource::Vector { key, .. } => (arrays.rows(key, Some(3 * JOINT_COUNT))?.0, None),
            PoseSource::Separate => {
                let frames = arrays.rows("global_orient", Some(3))?.0;
                (frames, Some(arrays.rows("left_hand_pose", None)?.1))
            }
        };
        let frame_rate = frame_rate(&arrays, spec, fps);
        super::check_motion_length(path, frames as u64, frame_rate.effective, true)?;
        let mut warnings: Vec<String> = frame_rate.disagreement().into_iter().collect();
        if let (Some(found), Some(expected)) = (hand_values, smplx.hand_values) {
            if found != expected {
                warnings.push(format!(
                    "hands have {found} values per frame, corpus `{}` ships {expected}; reading them as {}",
                    spec.name,
                    if found == HAND_POSE_DIM { "axis-angle" } else { "PCA coefficients" }
                ));
            }
        }
        warnings.extend(gender_warning(&arrays, &smplx.model));
        Ok(SmplxSource {
            arrays,
            frames,
            frame_rate,
            hand_values,
            warnings,
        })
    }

    /// Whether the hands have the width the corpus ships (SHOW 12 PCA
    /// values per hand, Streamer 45); true for a single pose vector.
    pub(super) fn hand_width_agrees(&self, spec: &CorpusSpec) -> bool {
        self.hand_values.is_none() || self.hand_values == smplx_spec(spec).hand_values
    }

    pub(super) fn summary(&self) -> Summary {
        Summary {
            frame_rate: self.frame_rate,
            source_frames: self.frames as u64,
            declared_frames: None,
            declared_s: None,
            frames_15hz: Schedule::new(self.frame_rate.effective).output_frames(self.frames as u64),
            segments: 1,
            source_joints: JOINT_NAMES.iter().map(|n| n.to_string()).collect(),
            joints_missing: Vec::new(),
            bvh: None,
            hand_values: self.hand_values,
            text: self.arrays.text.clone(),
            warnings: self.warnings.clone(),
        }
    }

    /// The take, posed with the body model `spec` names.
    pub(super) fn take(self, spec: &CorpusSpec, map: &JointMap) -> Result<Take, LoadError> {
        let smplx = smplx_spec(spec);
        let arrays = &self.arrays;
        let model = smplx.body_model().map_err(|source| LoadError::Model {
            corpus: spec.name.clone(),
            source: Box::new(source),
        })?;
        // (S,), (1, S) or (T, S): the first row is the subject's shape.
        let (_, width, betas) = arrays.rows(&smplx.betas_key, None)?;
        let rest = model.rest_joints(&betas[..width.min(betas.len())]);
        let source = frames(arrays, smplx, &model)?;
        if source.is_empty() {
            return Err(arrays.invalid("holds no frames".into()));
        }
        let frame_rate = self.frame_rate;
        let schedule = Schedule::new(frame_rate.effective);
        let frames_15hz = schedule
            .positions(source.len() as u64)
            .map(|(before, w)| {
                let before = before as usize;
                let frame = if w == 0.0 {
                    &source[before]
                } else {
                    &interpolate(&source[before], &source[before + 1], w)
                };
                let joints = model.joints(&rest, &frame.pose, frame.transl_m);
                map.unify(&joints, spec)
            })
            .collect();
        Ok(Take {
            path: arrays.path.clone(),
            corpus: spec.name.clone(),
            frame_rate,
            source_frames: source.len() as u64,
            declared_frames: None,
            frames: frames_15hz,
            segment: None,
            first_frame: 0,
            warnings: self.warnings,
        })
    }
}
