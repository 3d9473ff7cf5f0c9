//! From a source skeleton's world positions to the unified 38 joints in the
//! canonical frame: select the mapped joints by name, convert units and axes,
//! then re-express a recording in its recording frame (spine3 at the origin
//! of every frame, the subject facing +Z at the first frame).

use nalgebra::{Rotation3, Vector3};

use crate::features::Joints;
use crate::skeleton::{JOINT_COUNT, JOINT_NAMES, LEFT_SHOULDER, RIGHT_SHOULDER, SPINE3};
use crate::spec::CorpusSpec;

/// Where each unified joint sits in a source skeleton.
#[derive(Clone, Debug, PartialEq)]
pub struct JointMap {
    /// Source joint index of each unified joint.
    pub source_index: [usize; JOINT_COUNT],
}

/// A unified joint whose source joint a file lacks.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MissingJoint {
    pub unified: &'static str,
    pub source: String,
}

impl JointMap {
    /// Looks every mapped source name up with `find`; `Err` lists the
    /// joints that are missing.
    pub fn resolve(
        spec: &CorpusSpec,
        find: impl Fn(&str) -> Option<usize>,
    ) -> Result<JointMap, Vec<MissingJoint>> {
        let mut source_index = [0; JOINT_COUNT];
        let mut missing = Vec::new();
        for (j, name) in spec.joints.iter().enumerate() {
            match find(name) {
                Some(k) => source_index[j] = k,
                None => missing.push(MissingJoint {
                    unified: JOINT_NAMES[j],
                    source: name.clone(),
                }),
            }
        }
        if missing.is_empty() {
            Ok(JointMap { source_index })
        } else {
            Err(missing)
        }
    }

    /// The unified joints of one frame of source world positions, in metres
    /// and canonical axes (not yet re-centred).
    pub fn unify(&self, world: &[Vector3<f64>], spec: &CorpusSpec) -> Joints {
        let scale = spec.to_canonical * spec.metres_per_unit;
        std::array::from_fn(|j| scale * world[self.source_index[j]])
    }
}

/// The heading (rotation about +Y, radians) that turns the subject to face +Z:
/// facing is (left shoulder − right shoulder) × up, on the ground plane.
/// `None` when the shoulders are (nearly) vertical.
pub fn facing_yaw_rad(joints: &Joints) -> Option<f64> {
    let across = joints[LEFT_SHOULDER] - joints[RIGHT_SHOULDER];
    let facing = across.cross(&Vector3::y());
    let (x, z) = (facing.x, facing.z);
    ((x * x + z * z).sqrt() > 1e-6 * across.norm().max(1e-12)).then(|| x.atan2(z))
}

/// Moves spine3 to the origin of every frame and removes the first frame's
/// heading from all frames (a take without a usable first heading keeps its
/// own). Returns the heading removed, in radians.
pub fn to_recording_frame(frames: &mut [Joints]) -> f64 {
    let yaw = frames.first().and_then(facing_yaw_rad).unwrap_or(0.0);
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), -yaw);
    for frame in frames.iter_mut() {
        let origin = frame[SPINE3];
        for joint in frame.iter_mut() {
            *joint = turn * (*joint - origin);
        }
    }
    yaw
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_frame_faces_plus_z_with_spine3_at_origin() {
        let mut frame = [Vector3::new(1.0, 1.0, 1.0); JOINT_COUNT];
        // Subject facing +X: its left is −Z.
        frame[LEFT_SHOULDER] = Vector3::new(1.0, 1.2, 0.8);
        frame[RIGHT_SHOULDER] = Vector3::new(1.0, 1.2, 1.2);
        let mut frames = vec![frame, frame];
        let yaw = to_recording_frame(&mut frames);
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        for f in &frames {
            assert!(f[SPINE3].norm() < 1e-12);
            assert!((f[LEFT_SHOULDER] - Vector3::new(0.2, 0.2, 0.0)).norm() < 1e-12);
            let facing = (f[LEFT_SHOULDER] - f[RIGHT_SHOULDER]).cross(&Vector3::y());
            assert!(facing.normalize().z > 1.0 - 1e-12);
        }
    }
}
