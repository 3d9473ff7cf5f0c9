//! BVH channels → local joint transforms → world positions.
//!
//! Convention (that of the public corpus code, and of bvhio and PyMO): a joint's local transform is a translation by
//! its OFFSET, each axis with a position channel replaced by that channel,
//! then the rotation channels composed in the order written,
//! R = R_first · R_second · R_third, intrinsic, column vectors, degrees.
//! World = parent world · local. ZEGGS shows why position channels replace
//! rather than add: its root OFFSET and Yposition both hold the hip height,
//! and adding them would float the subject a whole hip height up.

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

use super::header::Header;

/// One frame's local transforms, one entry per joint (End Sites included).
#[derive(Clone, Debug, PartialEq)]
pub struct LocalPose {
    /// OFFSET with position channels in place, in the file's length unit.
    pub translation: Vec<Vector3<f64>>,
    pub rotation: Vec<UnitQuaternion<f64>>,
}

/// Buffers reused across frames by [`LocalPose::world_positions`].
#[derive(Default)]
pub struct PoseScratch {
    world_rotation: Vec<UnitQuaternion<f64>>,
}

/// A rotation of `degrees` about one coordinate axis.
fn axis_rotation(axis: usize, degrees: f64) -> UnitQuaternion<f64> {
    let (s, c) = (degrees.to_radians() * 0.5).sin_cos();
    let mut v = [0.0; 3];
    v[axis] = s;
    UnitQuaternion::new_unchecked(Quaternion::new(c, v[0], v[1], v[2]))
}

impl LocalPose {
    /// The rest pose: offsets only, no rotation.
    pub fn rest(header: &Header) -> LocalPose {
        LocalPose {
            translation: header
                .joints
                .iter()
                .map(|j| Vector3::from(j.offset))
                .collect(),
            rotation: vec![UnitQuaternion::identity(); header.joints.len()],
        }
    }

    /// Sets this pose from one data line's values.
    pub fn set_from_channels(&mut self, header: &Header, values: &[f64]) {
        for (k, joint) in header.joints.iter().enumerate() {
            let mut translation = Vector3::from(joint.offset);
            let mut rotation = UnitQuaternion::identity();
            for (c, channel) in joint.channels.iter().enumerate() {
                let value = values[joint.first_column + c];
                match channel.axis() {
                    (axis, true) => rotation *= axis_rotation(axis, value),
                    (axis, false) => translation[axis] = value,
                }
            }
            self.translation[k] = translation;
            self.rotation[k] = rotation;
        }
    }

    /// Sets this pose between `a` (w = 0) and `b` (w = 1): translations
    /// linearly, rotations along the shortest great arc (slerp).
    pub fn set_interpolated(&mut self, a: &LocalPose, b: &LocalPose, w: f64) {
        for k in 0..self.rotation.len() {
            self.translation[k] = a.translation[k].lerp(&b.translation[k], w);
            // `slerp` takes the short arc itself, so q and −q interpolate alike.
            self.rotation[k] = a.rotation[k].slerp(&b.rotation[k], w);
        }
    }

    /// World position of every joint, in the file's length unit and axes.
    pub fn world_positions(
        &self,
        header: &Header,
        scratch: &mut PoseScratch,
        out: &mut Vec<Vector3<f64>>,
    ) {
        let n = header.joints.len();
        out.clear();
        scratch.world_rotation.clear();
        for k in 0..n {
            let (rotation, position) = match header.joints[k].parent {
                None => (self.rotation[k], self.translation[k]),
                Some(p) => {
                    let parent_rotation = scratch.world_rotation[p];
                    (
                        parent_rotation * self.rotation[k],
                        out[p] + parent_rotation * self.translation[k],
                    )
                }
            };
            scratch.world_rotation.push(rotation);
            out.push(position);
        }
    }
}

/// Euler angles in degrees for R = R_a(α)·R_b(β)·R_c(γ), `order` = [a, b, c]
/// (the BVH convention: rotations compose in the order written).
pub fn euler_deg(m: &Matrix3<f64>, order: [usize; 3]) -> [f64; 3] {
    let [i, j, k] = order;
    // +1 for the cyclic orders XYZ, YZX, ZXY; -1 for the others.
    let s = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    let beta = (s * m[(i, k)]).clamp(-1.0, 1.0).asin();
    let (alpha, gamma) = if (s * m[(i, k)]).abs() < 1.0 - 1e-9 {
        (
            (-s * m[(j, k)]).atan2(m[(k, k)]),
            (-s * m[(i, j)]).atan2(m[(i, i)]),
        )
    } else {
        // Gimbal lock: put everything in α.
        ((s * m[(k, j)]).atan2(m[(j, j)]), 0.0)
    };
    [alpha.to_degrees(), beta.to_degrees(), gamma.to_degrees()]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh::BvhReader;
    use std::path::Path;

    const ARM: &str = "HIERARCHY\nROOT Root\n{\nOFFSET 0 0 0\nCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\nJOINT Arm\n{\nOFFSET 10 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\nEnd Site\n{\nOFFSET 5 0 0\n}\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3 90 0 0 0 0 90\n";

    #[test]
    fn rotations_compose_in_written_order() {
        let mut reader = BvhReader::new(ARM.as_bytes(), Path::new("arm.bvh")).unwrap();
        let header = reader.header().clone();
        let mut values = vec![0.0; header.channel_count];
        reader.read_frame(&mut values).unwrap();
        let mut pose = LocalPose::rest(&header);
        pose.set_from_channels(&header, &values);
        let mut out = Vec::new();
        pose.world_positions(&header, &mut PoseScratch::default(), &mut out);
        // Root: at (1,2,3) (the channels replace its zero OFFSET), turned 90°
        // about Z, so its +X points along +Y.
        assert!((out[0] - Vector3::new(1.0, 2.0, 3.0)).norm() < 1e-12);
        assert!((out[1] - Vector3::new(1.0, 12.0, 3.0)).norm() < 1e-12);
        // Arm: 90° about its local Y turns its +X to −Z local, which the
        // root's Z turn leaves at world −Z.
        assert!((out[2] - Vector3::new(1.0, 12.0, -2.0)).norm() < 1e-12);
    }

    #[test]
    fn interpolation_halfway_halves_the_angle() {
        let header = BvhReader::new(ARM.as_bytes(), Path::new("arm.bvh"))
            .unwrap()
            .header()
            .clone();
        let mut a = LocalPose::rest(&header);
        let mut b = LocalPose::rest(&header);
        let mut values = vec![0.0; 9];
        a.set_from_channels(&header, &values);
        values[3] = 80.0;
        values[0] = 4.0;
        b.set_from_channels(&header, &values);
        let mut mid = LocalPose::rest(&header);
        mid.set_interpolated(&a, &b, 0.5);
        assert!((mid.rotation[0].angle().to_degrees() - 40.0).abs() < 1e-9);
        assert!((mid.translation[0].x - 2.0).abs() < 1e-12);
    }
}
