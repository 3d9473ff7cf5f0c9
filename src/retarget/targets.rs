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

use crate::features::palm_offset;
use crate::motion_file::MotionFile;
use crate::skeleton::Side;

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
    let mut heading = Vector3::x();
    let mut out = Vec::with_capacity(motion.features.len());
    for (frame, features) in motion.features.iter().enumerate() {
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
            heading = flat.normalize();
        }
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
        out.push([arm(Side::Left)?, arm(Side::Right)?]);
    }
    Ok(out)
}

/// Targets at `rate_hz` from targets at `fps`: tick k at k / rate_hz
/// seconds, up to the last frame's time.
pub fn resample(frames: &[FrameTarget], fps: f64, rate_hz: f64) -> Vec<FrameTarget> {
    if frames.len() < 2 || (rate_hz - fps).abs() < 1e-9 {
        return frames.to_vec();
    }
    let duration = (frames.len() - 1) as f64 / fps;
    let ticks = (duration * rate_hz + 1e-9).floor() as usize + 1;
    (0..ticks)
        .map(|k| {
            let at = k as f64 / rate_hz * fps;
            let i = (at.floor() as usize).min(frames.len() - 2);
            let w = (at - i as f64).clamp(0.0, 1.0);
            let (a, b) = (&frames[i], &frames[i + 1]);
            [0, 1].map(|side| blend(&a[side], &b[side], w))
        })
        .collect()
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
