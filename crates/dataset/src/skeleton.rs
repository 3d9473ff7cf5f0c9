//! The unified 38-joint upper-body and hand skeleton every corpus is mapped onto.
//!
//! This module owns the joint order, the parent tree and the canonical bone
//! lengths (HA2G's nominal lengths, `docs/data-contract.md`). `schemas/skeleton.json` is an
//! export of these tables, kept equal to them by a test.
//!
//! Canonical frame: metres, +Y up, the subject faces +Z, the subject's left at
//! +X, origin at spine3 of the same frame.

/// Number of joints in the unified skeleton.
pub const JOINT_COUNT: usize = 38;

/// Joint names in the unified order (TED-Expressive's 43 keypoints minus the face).
///
/// "shoulder" is the gleno-humeral joint (BVH `LeftArm`), not the clavicle.
/// Left and right are the subject's.
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "spine3",
    "neck",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "left_index1",
    "left_index2",
    "left_index3",
    "left_middle1",
    "left_middle2",
    "left_middle3",
    "left_pinky1",
    "left_pinky2",
    "left_pinky3",
    "left_ring1",
    "left_ring2",
    "left_ring3",
    "left_thumb1",
    "left_thumb2",
    "left_thumb3",
    "right_index1",
    "right_index2",
    "right_index3",
    "right_middle1",
    "right_middle2",
    "right_middle3",
    "right_pinky1",
    "right_pinky2",
    "right_pinky3",
    "right_ring1",
    "right_ring2",
    "right_ring3",
    "right_thumb1",
    "right_thumb2",
    "right_thumb3",
];

pub const SPINE3: usize = 0;
pub const NECK: usize = 1;
pub const LEFT_SHOULDER: usize = 2;
pub const RIGHT_SHOULDER: usize = 3;
pub const LEFT_ELBOW: usize = 4;
pub const RIGHT_ELBOW: usize = 5;
pub const LEFT_WRIST: usize = 6;
pub const RIGHT_WRIST: usize = 7;

/// Number of joints on one hand (5 fingers × 3).
pub const HAND_JOINTS: usize = 15;

/// First joint of each hand: `left_index1` and `right_index1`.
pub const HAND_START: [usize; 2] = [8, 23];

/// Which hand: index 0 is the subject's left, 1 the right, everywhere.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left = 0,
    Right = 1,
}

impl Side {
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// `left` or `right`.
    pub fn name(self) -> &'static str {
        ["left", "right"][self as usize]
    }

    pub fn wrist(self) -> usize {
        [LEFT_WRIST, RIGHT_WRIST][self as usize]
    }

    /// Joint index of a finger joint: `finger` 0..5 in the order index,
    /// middle, pinky, ring, thumb; `phalanx` 0..3 (1st to 3rd joint).
    pub fn finger_joint(self, finger: usize, phalanx: usize) -> usize {
        HAND_START[self as usize] + 3 * finger + phalanx
    }
}

/// Finger order within a hand, as in the joint list.
pub const FINGERS: [&str; 5] = ["index", "middle", "pinky", "ring", "thumb"];
pub const FINGER_INDEX: usize = 0;
pub const FINGER_MIDDLE: usize = 1;
pub const FINGER_PINKY: usize = 2;

/// Parent of each joint (`None` for spine3, the root).
pub const PARENTS: [Option<usize>; JOINT_COUNT] = {
    let mut parents = [None; JOINT_COUNT];
    parents[NECK] = Some(SPINE3);
    parents[LEFT_SHOULDER] = Some(NECK);
    parents[RIGHT_SHOULDER] = Some(NECK);
    parents[LEFT_ELBOW] = Some(LEFT_SHOULDER);
    parents[RIGHT_ELBOW] = Some(RIGHT_SHOULDER);
    parents[LEFT_WRIST] = Some(LEFT_ELBOW);
    parents[RIGHT_WRIST] = Some(RIGHT_ELBOW);
    let wrists = [LEFT_WRIST, RIGHT_WRIST];
    let mut side = 0;
    while side < 2 {
        let mut finger = 0;
        while finger < 5 {
            let first = HAND_START[side] + 3 * finger;
            parents[first] = Some(wrists[side]);
            parents[first + 1] = Some(first);
            parents[first + 2] = Some(first + 1);
            finger += 1;
        }
        side += 1;
    }
    parents
};

/// Canonical length of the bone ending at each joint, in metres (0 for the root).
///
/// HA2G's nominal lengths (the TED-Expressive code's): the arm
/// shoulder→wrist is 0.36 + 0.33 = 0.69 m, the paper's canonical arm length.
pub const CANONICAL_LENGTH_M: [f64; JOINT_COUNT] = {
    let mut lengths = [0.0; JOINT_COUNT];
    lengths[NECK] = 0.26;
    lengths[LEFT_SHOULDER] = 0.22;
    lengths[RIGHT_SHOULDER] = 0.22;
    lengths[LEFT_ELBOW] = 0.36;
    lengths[RIGHT_ELBOW] = 0.36;
    lengths[LEFT_WRIST] = 0.33;
    lengths[RIGHT_WRIST] = 0.33;
    // Per finger (index, middle, pinky, ring, thumb): wrist→1, 1→2, 2→3.
    let fingers = [
        [0.137, 0.044, 0.031],
        [0.144, 0.042, 0.033],
        [0.127, 0.027, 0.026],
        [0.134, 0.039, 0.033],
        [0.068, 0.042, 0.036],
    ];
    let mut side = 0;
    while side < 2 {
        let mut finger = 0;
        while finger < 5 {
            let mut phalanx = 0;
            while phalanx < 3 {
                lengths[HAND_START[side] + 3 * finger + phalanx] = fingers[finger][phalanx];
                phalanx += 1;
            }
            finger += 1;
        }
        side += 1;
    }
    lengths
};

/// The canonical arm length (shoulder→elbow→wrist) that normalises workspace
/// boxes, in metres.
pub const ARM_LENGTH_M: f64 = 0.69;

/// Index of a joint by its unified name.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|n| *n == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_precede_children() {
        for (j, parent) in PARENTS.iter().enumerate() {
            match parent {
                None => assert_eq!(j, SPINE3),
                Some(p) => assert!(*p < j, "joint {j} has parent {p}"),
            }
        }
    }

    #[test]
    fn arm_is_canonical_arm_length() {
        let arm = CANONICAL_LENGTH_M[LEFT_ELBOW] + CANONICAL_LENGTH_M[LEFT_WRIST];
        assert!((arm - ARM_LENGTH_M).abs() < 1e-12);
    }

    #[test]
    fn finger_joints_are_named_by_side_and_finger() {
        assert_eq!(
            JOINT_NAMES[Side::Left.finger_joint(FINGER_MIDDLE, 0)],
            "left_middle1"
        );
        assert_eq!(JOINT_NAMES[Side::Right.finger_joint(4, 2)], "right_thumb3");
        assert_eq!(
            PARENTS[Side::Right.finger_joint(FINGER_PINKY, 0)],
            Some(RIGHT_WRIST)
        );
    }
}
