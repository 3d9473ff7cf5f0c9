//! TED-Expressive clips, as `scripts/export_ted_expressive.py` exports them
//! (`schemas/ted-export.json`): 43 keypoint positions per frame at the
//! video's rate, camera-like frame with Y down.
//!
//! The joint map drops the 5 face points. All-zero frames are missing
//! detections: the clip is split there into segments (`#segN`), and each
//! segment is resampled onto the recording's 15 Hz grid by timestamps,
//! interpolating positions linearly (the encoder renormalises directions).

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::{LoadError, Summary, Take};
use crate::resample::{FrameRate, TARGET_FPS};
use crate::spec::CorpusSpec;
use crate::unify::JointMap;
use gestadapt_formats::array::Array;
use gestadapt_formats::npz::NpzReader;

/// The 43 keypoints of TED-Expressive, in its order (the unified 38, then the face).
pub(super) const TED_JOINT_NAMES: [&str; 43] = {
    let mut names = [""; 43];
    let mut j = 0;
    while j < 38 {
        names[j] = crate::skeleton::JOINT_NAMES[j];
        j += 1;
    }
    names[38] = "nose";
    names[39] = "right_eye";
    names[40] = "left_eye";
    names[41] = "right_ear";
    names[42] = "left_ear";
    names
};

fn invalid(path: &Path, message: String) -> LoadError {
    LoadError::Invalid {
        path: path.to_path_buf(),
        message,
    }
}

fn scalar_f64(path: &Path, array: &Array, key: &str) -> Result<f64, LoadError> {
    match array.to_f64().as_deref() {
        Some([v]) if v.is_finite() => Ok(*v),
        _ => Err(invalid(path, format!("`{key}` must be one finite number"))),
    }
}

/// An exported clip whose keypoints are read and checked.
pub(super) struct TedSource {
    path: PathBuf,
    /// Source frames, 129 values each (43 keypoints × xyz).
    values: Vec<f64>,
    frames: usize,
    frame_rate: FrameRate,
    /// `end_time − start_time`, when the export has both and they are in order.
    clip_s: Option<f64>,
    /// Each segment's source frames (inclusive) and its 15 Hz grid points
    /// (inclusive), for the runs of detected frames that reach a grid point.
    segments: Vec<Segment>,
    warnings: Vec<String>,
}

/// A run of detected frames and the 15 Hz grid points j/15 s within it.
struct Segment {
    end: usize,
    grid: std::ops::RangeInclusive<usize>,
}

impl TedSource {
    pub(super) fn open(
        path: &Path,
        spec: &CorpusSpec,
        fps: Option<f64>,
    ) -> Result<Self, LoadError> {
        let mut npz = NpzReader::open(path)?;
        let skeletons = npz.read("skeletons_3d")?;
        let framerate = scalar_f64(path, &npz.read("framerate")?, "framerate")?;
        if framerate <= 0.0 {
            return Err(invalid(
                path,
                format!("`framerate` must be positive, found {framerate}"),
            ));
        }
        let [frames, 43, 3] = skeletons.shape[..] else {
            return Err(invalid(
                path,
                format!(
                    "`skeletons_3d` has shape {:?}, expected (T, 43, 3)",
                    skeletons.shape
                ),
            ));
        };
        let values = skeletons.to_f64().ok_or_else(|| {
            invalid(
                path,
                format!("`skeletons_3d` is {}, not numeric", skeletons.dtype_name()),
            )
        })?;
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                path,
                format!("`skeletons_3d` frame {} holds a non-finite value", k / 129),
            ));
        }
        let frame_rate = FrameRate::resolve(fps, Some(framerate), spec.default_fps);
        let source_fps = frame_rate.effective;
        super::check_motion_length(path, frames as u64, source_fps, true)?;
        let mut warnings: Vec<String> = frame_rate.disagreement().into_iter().collect();
        let clip_s = if npz.contains("start_time") && npz.contains("end_time") {
            let start = scalar_f64(path, &npz.read("start_time")?, "start_time")?;
            let end = scalar_f64(path, &npz.read("end_time")?, "end_time")?;
            if end <= start {
                warnings.push(format!(
                    "end_time {end} is not after start_time {start}; the clip's duration is unknown"
                ));
            }
            (end > start).then_some(end - start)
        } else {
            None
        };
        let present: Vec<bool> = (0..frames)
            .map(|k| values[129 * k..129 * (k + 1)].iter().any(|v| *v != 0.0))
            .collect();
        let runs = runs_of_true(&present);
        let missing = present.iter().filter(|p| !**p).count();
        if missing > 0 {
            warnings.push(format!(
                "{missing} of {frames} frames have no detection; {} segment(s)",
                runs.len()
            ));
        }
        let segments: Vec<Segment> = runs
            .iter()
            .map(|&(start, end)| {
                let first = ((start as f64) * TARGET_FPS / source_fps - 1e-9)
                    .ceil()
                    .max(0.0) as usize;
                let last = ((end as f64) * TARGET_FPS / source_fps + 1e-9).floor() as usize;
                Segment {
                    end,
                    grid: first..=last,
                }
            })
            .filter(|segment| !segment.grid.is_empty())
            .collect();
        if segments.is_empty() {
            return Err(invalid(
                path,
                "no frame has a detection (every skeletons_3d frame is zero)".into(),
            ));
        }
        Ok(TedSource {
            path: path.to_path_buf(),
            values,
            frames,
            frame_rate,
            clip_s,
            segments,
            warnings,
        })
    }

    pub(super) fn summary(&self) -> Summary {
        Summary {
            frame_rate: self.frame_rate,
            source_frames: self.frames as u64,
            declared_frames: None,
            declared_s: self.clip_s,
            frames_15hz: self
                .segments
                .iter()
                .map(|s| s.grid.clone().count() as u64)
                .sum(),
            segments: self.segments.len(),
            source_joints: TED_JOINT_NAMES.iter().map(|n| n.to_string()).collect(),
            joints_missing: Vec::new(),
            bvh: None,
            hand_values: None,
            text: Default::default(),
            warnings: self.warnings.clone(),
        }
    }

    /// One take per segment, each resampled onto the 15 Hz grid by
    /// timestamps.
    pub(super) fn takes(self, spec: &CorpusSpec, map: &JointMap) -> Result<Vec<Take>, LoadError> {
        let source_fps = self.frame_rate.effective;
        let keypoints = |k: usize| -> Vec<Vector3<f64>> {
            let frame = &self.values[129 * k..129 * (k + 1)];
            (0..43)
                .map(|j| Vector3::from_column_slice(&frame[3 * j..3 * j + 3]))
                .collect()
        };
        let split = self.segments.len() > 1;
        let takes = self
            .segments
            .iter()
            .enumerate()
            .map(|(n, segment)| {
                let end = segment.end;
                let frames = segment
                    .grid
                    .clone()
                    .map(|j| {
                        let s = j as f64 * source_fps / TARGET_FPS;
                        let before = (s + 1e-9).floor() as usize;
                        let w = s - before as f64;
                        let at = if w < 1e-9 || before >= end {
                            keypoints(before.min(end))
                        } else {
                            let (a, b) = (keypoints(before), keypoints(before + 1));
                            a.iter().zip(&b).map(|(p, q)| p.lerp(q, w)).collect()
                        };
                        map.unify(&at, spec)
                    })
                    .collect();
                Take {
                    path: self.path.clone(),
                    corpus: spec.name.clone(),
                    frame_rate: self.frame_rate,
                    source_frames: self.frames as u64,
                    declared_frames: None,
                    frames,
                    segment: split.then_some(n),
                    first_frame: *segment.grid.start(),
                    warnings: self.warnings.clone(),
                }
            })
            .collect();
        Ok(takes)
    }
}

/// Inclusive (start, end) index ranges of the runs of `true`.
fn runs_of_true(flags: &[bool]) -> Vec<(usize, usize)> {
    let mut runs = Vec::new();
    let mut start = None;
    for (k, &flag) in flags.iter().enumerate() {
        match (flag, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                runs.push((s, k - 1));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        runs.push((s, flags.len() - 1));
    }
    runs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_split_at_gaps() {
        let flags = [false, true, true, false, false, true, false, true];
        assert_eq!(runs_of_true(&flags), [(1, 2), (5, 5), (7, 7)]);
        assert_eq!(runs_of_true(&[true; 3]), [(0, 2)]);
        assert!(runs_of_true(&[false; 2]).is_empty());
    }

    #[test]
    fn ted_names_extend_the_unified_order() {
        assert_eq!(TED_JOINT_NAMES[37], "right_thumb3");
        assert_eq!(TED_JOINT_NAMES[42], "left_ear");
    }
}
