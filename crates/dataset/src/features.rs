//! The 123-D factorized representation: encoder (38 positions → 123-D) and
//! decoder (123-D → positions with given bone lengths, from spine3).
//!
//! Layout (`docs/data-contract.md`, `schemas/features.json`):
//! - 0..21: seven unit bone directions in the canonical frame: spine3→neck,
//!   neck→L shoulder, neck→R shoulder, L shoulder→elbow, L elbow→wrist,
//!   R shoulder→elbow, R elbow→wrist;
//! - 21..33: per palm (left, then right) the forward axis f and normal axis n;
//! - 33..123: per hand (left, then right) 15 finger bone directions
//!   (wrist→1, 1→2, 2→3 for index, middle, pinky, ring, thumb) in that palm's
//!   frame R = [f, n, f × n].
//!
//! The decoder is forward kinematics from spine3 at the origin; wrist
//! positions are therefore linear in the arm directions.

use nalgebra::{Matrix3, Vector3};

use crate::skeleton::{
    Side, CANONICAL_LENGTH_M, FINGERS, FINGER_INDEX, FINGER_MIDDLE, FINGER_PINKY, HAND_JOINTS,
    HAND_START, JOINT_COUNT, JOINT_NAMES, LEFT_ELBOW, LEFT_SHOULDER, LEFT_WRIST, NECK, PARENTS,
    RIGHT_ELBOW, RIGHT_SHOULDER, RIGHT_WRIST, SPINE3,
};

/// Dimension of one frame's features.
pub const FEATURE_DIM: usize = 123;

/// The joints whose incoming bones make the seven body directions, in feature order.
pub const BODY_BONES: [usize; 7] = [
    NECK,
    LEFT_SHOULDER,
    RIGHT_SHOULDER,
    LEFT_ELBOW,
    LEFT_WRIST,
    RIGHT_ELBOW,
    RIGHT_WRIST,
];

/// Offset of the palm axes of a hand: f at `palm_offset`, n three further.
pub fn palm_offset(side: Side) -> usize {
    21 + 6 * side as usize
}

/// Offset of a hand's 15 finger directions.
pub fn finger_offset(side: Side) -> usize {
    33 + 3 * HAND_JOINTS * side as usize
}

/// Positions of the 38 unified joints, in metres.
pub type Joints = [Vector3<f64>; JOINT_COUNT];

/// Length of the bone ending at each joint, in metres (entry 0 unused).
pub type BoneLengths = [f64; JOINT_COUNT];

/// Why a frame cannot be encoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("bone {parent}→{child} has zero length")]
    DegenerateBone {
        parent: &'static str,
        child: &'static str,
    },
    #[error("{side:?} palm is degenerate: index1−pinky1 is parallel to wrist→middle1")]
    DegeneratePalm { side: Side },
}

fn unit(v: Vector3<f64>) -> Option<Vector3<f64>> {
    let norm = v.norm();
    // Positions are metres; a bone under a micrometre has no direction.
    (norm > 1e-6 && norm.is_finite()).then(|| v / norm)
}

fn bone_direction(joints: &Joints, child: usize) -> Result<Vector3<f64>, EncodeError> {
    let parent = PARENTS[child].expect("bone directions are only taken for non-root joints");
    unit(joints[child] - joints[parent]).ok_or(EncodeError::DegenerateBone {
        parent: JOINT_NAMES[parent],
        child: JOINT_NAMES[child],
    })
}

/// The palm frame R = [f, n, f × n] (columns) of one hand from joint positions.
///
/// f = unit(middle1 − wrist); n is the unit component orthogonal to f of
/// f × (index1 − pinky1) on the right hand and f × (pinky1 − index1) on the
/// left, so that on both hands n points out of the back of the hand.
pub fn palm_frame(joints: &Joints, side: Side) -> Result<Matrix3<f64>, EncodeError> {
    let wrist = joints[side.wrist()];
    let middle1 = joints[side.finger_joint(FINGER_MIDDLE, 0)];
    let index1 = joints[side.finger_joint(FINGER_INDEX, 0)];
    let pinky1 = joints[side.finger_joint(FINGER_PINKY, 0)];
    let f = unit(middle1 - wrist).ok_or(EncodeError::DegenerateBone {
        parent: JOINT_NAMES[side.wrist()],
        child: JOINT_NAMES[side.finger_joint(FINGER_MIDDLE, 0)],
    })?;
    let across = match side {
        Side::Left => pinky1 - index1,
        Side::Right => index1 - pinky1,
    };
    frame_from_axes(f, f.cross(&across)).ok_or(EncodeError::DegeneratePalm { side })
}

/// R = [f, n⊥, f × n⊥] from a forward axis and an approximate normal, or
/// `None` when the normal is (nearly) parallel to f.
fn frame_from_axes(f: Vector3<f64>, n: Vector3<f64>) -> Option<Matrix3<f64>> {
    let f = unit(f)?;
    let n = n - f * f.dot(&n);
    // A normal shorter than this (relative to f's unit length) is numerically
    // meaningless: its direction would be rounding noise.
    let norm = n.norm();
    if norm.is_nan() || norm <= 1e-9 {
        return None;
    }
    let n = n / norm;
    Some(Matrix3::from_columns(&[f, n, f.cross(&n)]))
}

/// Encodes one frame of unified joint positions into 123-D features.
pub fn encode(joints: &Joints) -> Result<[f64; FEATURE_DIM], EncodeError> {
    let mut out = [0.0; FEATURE_DIM];
    for (k, &child) in BODY_BONES.iter().enumerate() {
        out[3 * k..3 * k + 3].copy_from_slice(bone_direction(joints, child)?.as_slice());
    }
    for side in Side::BOTH {
        let palm = palm_frame(joints, side)?;
        let p = palm_offset(side);
        out[p..p + 3].copy_from_slice(palm.column(0).as_slice());
        out[p + 3..p + 6].copy_from_slice(palm.column(1).as_slice());
        let start = HAND_START[side as usize];
        let o = finger_offset(side);
        for k in 0..HAND_JOINTS {
            let local = palm.transpose() * bone_direction(joints, start + k)?;
            out[o + 3 * k..o + 3 * k + 3].copy_from_slice(local.as_slice());
        }
    }
    Ok(out)
}

fn vec3(features: &[f64], offset: usize) -> Vector3<f64> {
    Vector3::new(features[offset], features[offset + 1], features[offset + 2])
}

/// The world direction of the bone ending at each joint, as the features
/// encode it (entry 0 unused): body directions as stored, finger directions
/// turned out of their palm frame.
///
/// Features need not be exactly unit or orthogonal (a model's output is not):
/// directions are normalised and each palm frame re-orthogonalised first. A
/// zero direction stays zero rather than becoming NaN.
pub fn bone_directions(features: &[f64; FEATURE_DIM]) -> [Vector3<f64>; JOINT_COUNT] {
    let mut directions = [Vector3::zeros(); JOINT_COUNT];
    let normalised = |v: Vector3<f64>| unit(v).unwrap_or_else(Vector3::zeros);
    for (k, &child) in BODY_BONES.iter().enumerate() {
        directions[child] = normalised(vec3(features, 3 * k));
    }
    for side in Side::BOTH {
        let p = palm_offset(side);
        let palm = frame_from_axes(vec3(features, p), vec3(features, p + 3))
            .unwrap_or_else(Matrix3::identity);
        let o = finger_offset(side);
        for k in 0..HAND_JOINTS {
            directions[HAND_START[side as usize] + k] =
                palm * normalised(vec3(features, o + 3 * k));
        }
    }
    directions
}

/// Decodes 123-D features into joint positions with spine3 at the origin, each
/// bone of the given length (forward kinematics over [`bone_directions`]).
pub fn decode_with_lengths(features: &[f64; FEATURE_DIM], lengths: &BoneLengths) -> Joints {
    let directions = bone_directions(features);
    let mut joints = [Vector3::zeros(); JOINT_COUNT];
    // Parents precede children in the unified order.
    for j in 1..JOINT_COUNT {
        let parent = PARENTS[j].expect("every joint but spine3 has a parent");
        joints[j] = joints[parent] + directions[j] * lengths[j];
    }
    debug_assert!(joints[SPINE3] == Vector3::zeros());
    joints
}

/// Decodes with the canonical bone lengths: the decoding every stored wrist,
/// envelope and violation uses.
pub fn decode(features: &[f64; FEATURE_DIM]) -> Joints {
    decode_with_lengths(features, &CANONICAL_LENGTH_M)
}

/// Each bone's length in a frame of source positions (entry 0 is 0).
pub fn bone_lengths(joints: &Joints) -> BoneLengths {
    let mut lengths = [0.0; JOINT_COUNT];
    for (j, parent) in PARENTS.iter().enumerate() {
        if let Some(p) = parent {
            lengths[j] = (joints[j] - joints[*p]).norm();
        }
    }
    lengths
}

/// Name of every feature dimension, e.g. `body.spine3_neck.x`,
/// `palm.left.normal.z`, `finger.right.index1_index2.y` (in the palm frame).
pub fn dimension_names() -> Vec<String> {
    let axes = ["x", "y", "z"];
    let mut names = Vec::with_capacity(FEATURE_DIM);
    let bone = |child: usize| {
        let parent = PARENTS[child].expect("named bones have parents");
        format!("{}_{}", JOINT_NAMES[parent], JOINT_NAMES[child])
    };
    for &child in &BODY_BONES {
        names.extend(axes.iter().map(|a| format!("body.{}.{a}", bone(child))));
    }
    for side in ["left", "right"] {
        for axis in ["forward", "normal"] {
            names.extend(axes.iter().map(|a| format!("palm.{side}.{axis}.{a}")));
        }
    }
    for (s, side) in ["left", "right"].iter().enumerate() {
        for k in 0..HAND_JOINTS {
            let child = HAND_START[s] + k;
            let strip = |j: usize| {
                JOINT_NAMES[j]
                    .trim_start_matches(side)
                    .trim_start_matches('_')
            };
            let parent = PARENTS[child].expect("finger joints have parents");
            let name = format!("{}_{}", strip(parent), strip(child));
            names.extend(axes.iter().map(|a| format!("finger.{side}.{name}.{a}")));
        }
    }
    debug_assert_eq!(names.len(), FEATURE_DIM);
    debug_assert!(FINGERS.len() * 3 == HAND_JOINTS);
    names
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A T-pose-like frame built by hand: arms along ±X, palms down, fingers
    /// spread forward/back so every palm is well defined.
    pub(crate) fn t_pose() -> Joints {
        let mut j = [Vector3::zeros(); JOINT_COUNT];
        j[NECK] = Vector3::new(0.0, 0.25, 0.01);
        for side in Side::BOTH {
            let s = if side == Side::Left { 1.0 } else { -1.0 };
            let shoulder = [LEFT_SHOULDER, RIGHT_SHOULDER][side as usize];
            let elbow = [LEFT_ELBOW, RIGHT_ELBOW][side as usize];
            j[shoulder] = j[NECK] + Vector3::new(s * 0.2, -0.05, 0.0);
            j[elbow] = j[shoulder] + Vector3::new(s * 0.3, 0.0, -0.01);
            j[side.wrist()] = j[elbow] + Vector3::new(s * 0.28, 0.0, 0.02);
            // index, middle, pinky, ring, thumb: spread along z (index front).
            let spread = [0.03, 0.01, -0.04, -0.015, 0.05];
            for (f, z) in spread.iter().enumerate() {
                let base = j[side.wrist()] + Vector3::new(s * 0.09, -0.005, *z);
                j[side.finger_joint(f, 0)] = base;
                j[side.finger_joint(f, 1)] = base + Vector3::new(s * 0.04, -0.01, 0.0);
                j[side.finger_joint(f, 2)] = base + Vector3::new(s * 0.07, -0.025, 0.0);
            }
        }
        j
    }

    #[test]
    fn normal_points_out_of_the_back_of_both_hands() {
        // Palms face down (−Y) in this pose, so the back of the hand is +Y.
        let joints = t_pose();
        for side in Side::BOTH {
            let palm = palm_frame(&joints, side).unwrap();
            assert!(palm.column(1).y > 0.99, "{side:?}: {}", palm.column(1));
            assert!((palm.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn decoded_directions_equal_encoded_ones() {
        let mut pose = t_pose();
        // Tilt one index finger so the canonical lengths move the palm normal.
        pose[Side::Left.finger_joint(FINGER_INDEX, 0)].y += 0.02;
        let features = encode(&pose).unwrap();
        let decoded = decode(&features);
        let encoded = bone_directions(&features);
        for j in 1..JOINT_COUNT {
            let d = (decoded[j] - decoded[PARENTS[j].unwrap()]).normalize();
            assert!((d - encoded[j]).norm() < 1e-12, "joint {}", JOINT_NAMES[j]);
        }
        // The palm normal itself is rebuilt from index1 and pinky1 at
        // canonical lengths, so re-encoding moves it (the check's palm error).
        let again = encode(&decoded).unwrap();
        assert!((features[24..27].iter().zip(&again[24..27])).any(|(a, b)| (a - b).abs() > 1e-6));
    }

    #[test]
    fn decoding_with_source_lengths_gives_back_the_source() {
        let joints = t_pose();
        let features = encode(&joints).unwrap();
        let decoded = decode_with_lengths(&features, &bone_lengths(&joints));
        for j in 0..JOINT_COUNT {
            assert!(
                (decoded[j] - joints[j]).norm() < 1e-12,
                "joint {}",
                JOINT_NAMES[j]
            );
        }
    }

    #[test]
    fn canonical_wrist_is_linear_in_arm_directions() {
        let features = encode(&t_pose()).unwrap();
        let wrist = decode(&features)[LEFT_WRIST];
        let expected = vec3(&features, 0) * 0.26
            + vec3(&features, 3) * 0.22
            + vec3(&features, 9) * 0.36
            + vec3(&features, 12) * 0.33;
        assert!((wrist - expected).norm() < 1e-12);
    }

    #[test]
    fn zero_length_bone_is_an_error_naming_it() {
        let mut joints = t_pose();
        joints[LEFT_ELBOW] = joints[LEFT_SHOULDER];
        assert_eq!(
            encode(&joints).unwrap_err().to_string(),
            "bone left_shoulder→left_elbow has zero length"
        );
    }

    #[test]
    fn collinear_palm_is_an_error() {
        let mut joints = t_pose();
        let side = Side::Right;
        let wrist = joints[side.wrist()];
        let f = joints[side.finger_joint(FINGER_MIDDLE, 0)] - wrist;
        joints[side.finger_joint(FINGER_INDEX, 0)] = wrist + f * 0.9;
        joints[side.finger_joint(FINGER_PINKY, 0)] = wrist + f * 0.5;
        assert_eq!(
            encode(&joints).unwrap_err(),
            EncodeError::DegeneratePalm { side }
        );
    }

    #[test]
    fn dimension_names_are_unique_and_complete() {
        let names = dimension_names();
        assert_eq!(names.len(), FEATURE_DIM);
        let set: std::collections::BTreeSet<_> = names.iter().collect();
        assert_eq!(set.len(), FEATURE_DIM);
        assert_eq!(names[0], "body.spine3_neck.x");
        assert_eq!(names[21], "palm.left.forward.x");
        assert_eq!(names[33], "finger.left.wrist_index1.x");
        assert_eq!(names[122], "finger.right.thumb2_thumb3.z");
    }
}
