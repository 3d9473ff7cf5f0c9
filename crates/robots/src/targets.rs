//! What the robot follows, tick by tick: the motion file's arm and palm
//! directions, turned into the robot's base frame and resampled to the
//! control rate.
//!
//! Each frame's heading is removed (a rotation about the vertical that puts
//! the human shoulder line on the robot's y axis), because the robot's torso
//! stays fixed while speakers turn over a take; the directions are then
//! mapped from the canonical axes (x left, y up, z forward) onto the robot's
//! (x forward, y left, z up). Directions between frames are normalised
//! linear interpolations (nlerp), which for 15 Hz gesture frames differ
//! from slerp by far less than the tracking error.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use gestadapt_dataset::features::palm_offset;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::skeleton::Side;

/// Unit target directions for one arm, robot base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmTarget {
    /// Shoulder → elbow.
    pub upper: Vector3<f64>,
    /// Elbow → wrist.
    pub fore: Vector3<f64>,
    /// Palm forward axis f and normal n (orthonormal).
    pub palm_forward: Vector3<f64>,
    pub palm_normal: Vector3<f64>,
}

/// Left, then right.
pub type FrameTarget = [ArmTarget; 2];

/// Why a motion cannot be followed.
#[derive(Debug, thiserror::Error)]
pub enum TargetError {
    #[error("{path}: frame {frame}: feature {dimension} is {value} (not finite)")]
    NonFinite {
        path: PathBuf,
        frame: usize,
        dimension: usize,
        value: f32,
    },
    #[error("{path}: frame {frame}: the {what} direction has zero length")]
    Degenerate {
        path: PathBuf,
        frame: usize,
        what: String,
    },
    #[error("{path}: the motion has no frames")]
    Empty { path: PathBuf },
}

/// Offsets of the four arm bones in the feature vector (seven body bones,
/// three values each): L upper arm, L forearm, R upper arm, R forearm.
const ARM_BONES: [[usize; 2]; 2] = [[9, 12], [15, 18]];

/// The robot-frame targets of every frame of `motion` (read from `path`).
pub fn from_motion(motion: &MotionFile, path: &Path) -> Result<Vec<FrameTarget>, TargetError> {
    if motion.features.is_empty() {
        return Err(TargetError::Empty {
            path: path.to_path_buf(),
        });
    }
    let mut converter = Converter::default();
    motion
        .features
        .iter()
        .enumerate()
        .map(|(frame, features)| converter.frame(features, frame, path))
        .collect()
}

/// Turns frames into targets one at a time, in order: a frame whose
/// shoulder line is vertical keeps the heading of the frame before.
#[derive(Debug, Clone, Copy)]
pub struct Converter {
    heading: Vector3<f64>,
}

impl Default for Converter {
    fn default() -> Converter {
        Converter {
            heading: Vector3::x(),
        }
    }
}

impl Converter {
    /// The target of frame `frame` (`features`) of the motion at `path`.
    pub fn frame(
        &mut self,
        features: &[f32; gestadapt_dataset::features::FEATURE_DIM],
        frame: usize,
        path: &Path,
    ) -> Result<FrameTarget, TargetError> {
        if let Some((dimension, value)) = features.iter().enumerate().find(|(_, v)| !v.is_finite())
        {
            return Err(TargetError::NonFinite {
                path: path.to_path_buf(),
                frame,
                dimension,
                value: *value,
            });
        }
        let at = |offset: usize| {
            Vector3::new(
                features[offset] as f64,
                features[offset + 1] as f64,
                features[offset + 2] as f64,
            )
        };
        // neck→L shoulder − neck→R shoulder runs from the right shoulder to
        // the left (both bones have the canonical 0.22 m).
        let lateral = at(3) - at(6);
        let flat = Vector3::new(lateral.x, 0.0, lateral.z);
        if flat.norm() > 1e-6 {
            self.heading = flat.normalize();
        }
        let heading = self.heading;
        let forward = heading.cross(&Vector3::y());
        let to_robot = |v: Vector3<f64>| {
            // Canonical (x left, y up, z forward) after the heading → robot
            // (x forward, y left, z up).
            Vector3::new(v.dot(&forward), v.dot(&heading), v.y)
        };
        let unit = |v: Vector3<f64>, what: String| {
            let norm = v.norm();
            if norm > 1e-6 {
                Ok(v / norm)
            } else {
                Err(TargetError::Degenerate {
                    path: path.to_path_buf(),
                    frame,
                    what,
                })
            }
        };
        let arm = |side: Side| -> Result<ArmTarget, TargetError> {
            let [upper, fore] = ARM_BONES[side as usize];
            let palm = palm_offset(side);
            let name = side.name();
            let palm_forward = unit(to_robot(at(palm)), format!("{name} palm forward"))?;
            let normal = to_robot(at(palm + 3));
            let palm_normal = unit(
                normal - palm_forward * normal.dot(&palm_forward),
                format!("{name} palm normal"),
            )?;
            Ok(ArmTarget {
                upper: unit(to_robot(at(upper)), format!("{name} upper arm"))?,
                fore: unit(to_robot(at(fore)), format!("{name} forearm"))?,
                palm_forward,
                palm_normal,
            })
        };
        Ok([arm(Side::Left)?, arm(Side::Right)?])
    }
}

/// Targets at `rate_hz` from targets at `fps`: tick k at k / rate_hz
/// seconds, up to the last frame's time.
pub fn resample(frames: &[FrameTarget], fps: f64, rate_hz: f64) -> Vec<FrameTarget> {
    let at = Resampling { fps, rate_hz };
    (0..at.ticks(frames.len()))
        .map(|k| at.target(frames, k))
        .collect()
}

/// Where control ticks fall between motion frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Resampling {
    pub fps: f64,
    pub rate_hz: f64,
}

impl Resampling {
    fn same_rate(&self) -> bool {
        (self.rate_hz - self.fps).abs() < 1e-9
    }

    /// Ticks for a motion of `frames` frames: up to the last frame's time.
    pub fn ticks(&self, frames: usize) -> usize {
        if frames < 2 || self.same_rate() {
            return frames;
        }
        let duration = (frames - 1) as f64 / self.fps;
        (duration * self.rate_hz + 1e-9).floor() as usize + 1
    }

    /// The frame tick `k` starts from (it blends it with the next).
    pub fn frame(&self, k: usize) -> usize {
        if self.same_rate() {
            return k;
        }
        (k as f64 / self.rate_hz * self.fps).floor() as usize
    }

    /// The frames tick `k` blends: it needs every frame up to the returned
    /// index (exclusive) to be known, of a motion of at least 2 frames.
    pub fn frames_needed(&self, k: usize) -> usize {
        if self.same_rate() {
            return k + 1;
        }
        self.frame(k) + 2
    }

    /// The target of tick `k` (`k < self.ticks(frames.len())`). `frames`
    /// may be a prefix of the motion holding [`frames_needed`] frames, or
    /// the whole motion.
    ///
    /// [`frames_needed`]: Resampling::frames_needed
    pub fn target(&self, frames: &[FrameTarget], k: usize) -> FrameTarget {
        if frames.len() < 2 || self.same_rate() {
            return frames[k];
        }
        let at = k as f64 / self.rate_hz * self.fps;
        let i = (at.floor() as usize).min(frames.len() - 2);
        let w = (at - i as f64).clamp(0.0, 1.0);
        let (a, b) = (&frames[i], &frames[i + 1]);
        [0, 1].map(|side| blend(&a[side], &b[side], w))
    }
}

fn blend(a: &ArmTarget, b: &ArmTarget, w: f64) -> ArmTarget {
    let nlerp = |x: Vector3<f64>, y: Vector3<f64>| {
        let mix = x * (1.0 - w) + y * w;
        let norm = mix.norm();
        // Opposite directions have no midpoint: keep the nearer frame's.
        if norm > 1e-6 {
            mix / norm
        } else if w < 0.5 {
            x
        } else {
            y
        }
    };
    let palm_forward = nlerp(a.palm_forward, b.palm_forward);
    let normal = nlerp(a.palm_normal, b.palm_normal);
    let normal = normal - palm_forward * normal.dot(&palm_forward);
    let palm_normal = if normal.norm() > 1e-6 {
        normal.normalize()
    } else {
        a.palm_normal
    };
    ArmTarget {
        upper: nlerp(a.upper, b.upper),
        fore: nlerp(a.fore, b.fore),
        palm_forward,
        palm_normal,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// A frame with the shoulders level along canonical x, arms given.
    fn frame(
        upper: [Vector3<f64>; 2],
        fore: [Vector3<f64>; 2],
    ) -> [f32; gestadapt_dataset::features::FEATURE_DIM] {
        let mut f = [0f32; gestadapt_dataset::features::FEATURE_DIM];
        let mut put = |offset: usize, v: Vector3<f64>| {
            for i in 0..3 {
                f[offset + i] = v[i] as f32;
            }
        };
        put(0, Vector3::y());
        put(3, Vector3::x());
        put(6, -Vector3::x());
        for side in 0..2 {
            put(ARM_BONES[side][0], upper[side]);
            put(ARM_BONES[side][1], fore[side]);
            put(21 + 6 * side, fore[side]);
            let out = Vector3::x() * if side == 0 { 1.0 } else { -1.0 };
            put(
                24 + 6 * side,
                (out - fore[side] * out.dot(&fore[side])).normalize(),
            );
        }
        f
    }

    fn motion(frames: Vec<[f32; gestadapt_dataset::features::FEATURE_DIM]>) -> MotionFile {
        MotionFile {
            fps: 15.0,
            corpus: "test".into(),
            source_file: "test".into(),
            segment: None,
            workspace: None,
            window_workspaces: None,
            features: frames,
        }
    }

    #[test]
    fn canonical_directions_map_onto_robot_axes() {
        // Left upper arm forward (+z), left forearm up (+y); right arm left (+x).
        let f = frame([Vector3::z(), Vector3::x()], [Vector3::y(), -Vector3::y()]);
        let t = from_motion(&motion(vec![f]), Path::new("m")).unwrap();
        assert!((t[0][0].upper - Vector3::x()).norm() < 1e-7);
        assert!((t[0][0].fore - Vector3::z()).norm() < 1e-7);
        assert!((t[0][1].upper - Vector3::y()).norm() < 1e-7);
        assert!((t[0][1].fore + Vector3::z()).norm() < 1e-7);
        // The left palm's back faces out: robot +y.
        assert!(t[0][0].palm_normal.y > 0.99);
    }

    #[test]
    fn a_speaker_turned_about_the_vertical_gives_the_same_targets() {
        let upper = [
            Vector3::new(0.2, -0.9, 0.3).normalize(),
            Vector3::new(-0.1, -0.8, 0.5).normalize(),
        ];
        let fore = [
            Vector3::new(0.1, -0.2, 0.9).normalize(),
            Vector3::new(-0.3, 0.1, 0.9).normalize(),
        ];
        let straight = frame(upper, fore);
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 0.7);
        let mut turned = straight;
        for bone in 0..(gestadapt_dataset::features::FEATURE_DIM / 3).min(11) {
            let v = Vector3::new(
                turned[3 * bone] as f64,
                turned[3 * bone + 1] as f64,
                turned[3 * bone + 2] as f64,
            );
            let w = turn * v;
            for i in 0..3 {
                turned[3 * bone + i] = w[i] as f32;
            }
        }
        let a = from_motion(&motion(vec![straight]), Path::new("m")).unwrap();
        let b = from_motion(&motion(vec![turned]), Path::new("m")).unwrap();
        for side in 0..2 {
            assert!((a[0][side].upper - b[0][side].upper).norm() < 1e-6);
            assert!((a[0][side].fore - b[0][side].fore).norm() < 1e-6);
            assert!((a[0][side].palm_normal - b[0][side].palm_normal).norm() < 1e-6);
        }
    }

    #[test]
    fn resampling_keeps_the_end_frames_and_interpolates_between() {
        let a = frame([Vector3::z(), -Vector3::y()], [Vector3::z(), -Vector3::y()]);
        let b = frame(
            [-Vector3::y(), -Vector3::y()],
            [-Vector3::y(), -Vector3::y()],
        );
        let frames = from_motion(&motion(vec![a, b]), Path::new("m")).unwrap();
        // 1/15 s at 60 Hz: ticks at 0, 1/60, 2/60, 3/60, 4/60.
        let ticks = resample(&frames, 15.0, 60.0);
        assert_eq!(ticks.len(), 5);
        assert_eq!(ticks[0], frames[0]);
        assert!((ticks[4][0].upper - frames[1][0].upper).norm() < 1e-12);
        // Halfway between forward (+x) and down (−z): the bisector.
        let half = Vector3::new(1.0, 0.0, -1.0).normalize();
        assert!((ticks[2][0].upper - half).norm() < 1e-7);
        assert_eq!(resample(&frames, 15.0, 15.0), frames);
    }

    #[test]
    fn non_finite_and_empty_motions_are_errors() {
        let mut f = frame([Vector3::z(), Vector3::z()], [Vector3::z(), Vector3::z()]);
        f[40] = f32::INFINITY;
        let err = from_motion(&motion(vec![f, f]), Path::new("m.parquet")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "m.parquet: frame 0: feature 40 is inf (not finite)"
        );
        let err = from_motion(&motion(vec![]), Path::new("m.parquet")).unwrap_err();
        assert_eq!(err.to_string(), "m.parquet: the motion has no frames");
        let mut zero = frame([Vector3::z(), Vector3::z()], [Vector3::z(), Vector3::z()]);
        zero[9..12].fill(0.0);
        let err = from_motion(&motion(vec![zero]), Path::new("m.parquet")).unwrap_err();
        assert_eq!(
            err.to_string(),
            "m.parquet: frame 0: the left upper arm direction has zero length"
        );
    }
}
