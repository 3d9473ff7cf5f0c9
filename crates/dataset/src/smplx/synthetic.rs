//! A synthetic SMPL-X model in the official `.npz` layout, the stand-in for
//! the licensed model in tests, the synthesiser and the demo: the same keys,
//! shapes and dtypes, a 1.70 m adult's rest joints, shape components that
//! change proportions, and orthonormal hand PCA (see [`synthetic_model`]).

use std::path::Path;

use super::{
    HAND_POSE_DIM, HAND_START, HEAD, JOINT_COUNT, LEFT_WRIST, NECK, PARENTS, RIGHT_WRIST, SPINE3,
};
use crate::rng::SplitMix64;
use crate::skeleton::Side;
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{write_npz, Compression, NpzError};

/// Height of the synthetic model's floor (soles) in model coordinates.
const SYNTHETIC_FLOOR_Y_M: f64 = -0.95;

/// Rest joints of the synthetic model for the pelvis, spine, head and left
/// side (x ≥ 0); right-side joints mirror their left twins in x.
/// Metres, +Y up, facing +Z, left at +X, arms along ±X, palms down.
pub(super) fn synthetic_joint(joint: usize) -> [f64; 3] {
    // Left hand, relative to the left wrist: first joints (MCP; CMC for the
    // thumb), then each further phalanx relative to the previous joint.
    const WRIST: [f64; 3] = [0.70, 0.44, -0.01];
    const FINGER_BASE: [[f64; 3]; 5] = [
        [0.090, 0.004, 0.026],   // index
        [0.095, 0.006, 0.004],   // middle
        [0.078, -0.002, -0.032], // pinky
        [0.088, 0.003, -0.015],  // ring
        [0.022, -0.014, 0.024],  // thumb
    ];
    const PHALANX: [[[f64; 3]; 2]; 5] = [
        [[0.038, -0.002, 0.002], [0.023, -0.002, 0.001]],
        [[0.043, -0.002, 0.000], [0.027, -0.002, 0.000]],
        [[0.030, -0.002, -0.003], [0.019, -0.002, -0.001]],
        [[0.040, -0.002, -0.002], [0.025, -0.002, -0.001]],
        [[0.030, -0.008, 0.022], [0.026, -0.004, 0.016]],
    ];
    let mirror = |p: [f64; 3]| [-p[0], p[1], p[2]];
    match joint {
        0 => [0.0, -0.02, 0.01],
        1 => [0.09, -0.10, 0.0],
        3 => [0.0, 0.09, -0.01],
        4 => [0.10, -0.48, 0.01],
        6 => [0.0, 0.22, 0.0],
        7 => [0.11, -0.87, -0.03],
        9 => [0.0, 0.28, 0.01],
        10 => [0.12, -0.93, 0.10],
        12 => [0.0, 0.50, -0.01],
        13 => [0.07, 0.42, 0.0],
        15 => [0.0, 0.60, 0.01],
        16 => [0.18, 0.44, -0.01],
        18 => [0.45, 0.44, -0.02],
        20 => WRIST,
        22 => [0.0, 0.575, 0.035],
        23 => [0.032, 0.655, 0.085],
        25..=39 => {
            let (finger, phalanx) = ((joint - 25) / 3, (joint - 25) % 3);
            let mut p = WRIST;
            for axis in 0..3 {
                p[axis] += FINGER_BASE[finger][axis];
                for step in &PHALANX[finger][..phalanx] {
                    p[axis] += step[axis];
                }
            }
            p
        }
        40..=54 => mirror(synthetic_joint(joint - 15)),
        // 2, 5, 8, 11, 14, 17, 19, 21, 24: right twins of the odd/left joints.
        2 | 5 | 8 | 11 | 14 | 17 | 19 | 21 | 24 => mirror(synthetic_joint(joint - 1)),
        _ => unreachable!("joint {joint} is below 55"),
    }
}

/// Extra mesh vertices the regressor ignores (as the smplx vertex-selected
/// joints: finger tips, nose, toes, heels), each with the joint it is
/// skinned to.
fn synthetic_extras() -> Vec<([f64; 3], usize)> {
    let mut extras = Vec::new();
    for side in Side::BOTH {
        for finger in 0..5 {
            let last = HAND_START[side as usize] + 3 * finger + 2;
            let previous = synthetic_joint(last - 1);
            let p = synthetic_joint(last);
            // The tip continues the last phalanx by 0.9 of its length.
            let tip = [0, 1, 2].map(|a| p[a] + 0.9 * (p[a] - previous[a]));
            extras.push((tip, last));
        }
    }
    extras.push(([0.0, 0.63, 0.12], HEAD));
    for (foot, ankle, sign) in [(10, 7, 1.0), (11, 8, -1.0)] {
        extras.push(([sign * 0.12, SYNTHETIC_FLOOR_Y_M + 0.01, 0.16], foot));
        extras.push(([sign * 0.11, SYNTHETIC_FLOOR_Y_M + 0.01, -0.07], ankle));
    }
    extras
}

fn is_left_arm(joint: usize) -> bool {
    matches!(joint, 13 | 16 | 18 | 20 | 25..=39)
}

fn is_right_arm(joint: usize) -> bool {
    matches!(joint, 14 | 17 | 19 | 21 | 40..=54)
}

fn is_head(joint: usize) -> bool {
    matches!(joint, 15 | 22 | 23 | 24)
}

/// Displacement (metres per unit coefficient) of a vertex at `p`, skinned
/// to `joint`, for shape component `k` < 10. See [`synthetic_model`].
fn shape_displacement(k: usize, joint: usize, p: [f64; 3]) -> [f64; 3] {
    let side = p[0].signum();
    let hand_root = if (25..=39).contains(&joint) {
        Some(synthetic_joint(LEFT_WRIST))
    } else if (40..=54).contains(&joint) {
        Some(synthetic_joint(RIGHT_WRIST))
    } else {
        None
    };
    let arm = is_left_arm(joint) || is_right_arm(joint);
    let upper = arm || is_head(joint) || joint == NECK;
    match k {
        // Stature: 4 % larger about the point on the floor under the pelvis.
        0 => [
            0.04 * p[0],
            0.04 * (p[1] - SYNTHETIC_FLOOR_Y_M),
            0.04 * p[2],
        ],
        // Shoulder breadth: the arm chain moves out 1.2 cm, collars half that.
        1 if matches!(joint, 13 | 14) => [0.006 * side, 0.0, 0.0],
        1 if arm => [0.012 * side, 0.0, 0.0],
        // Arm length: upper arm +1 cm, forearm +1 cm, hand follows the wrist.
        2 if matches!(joint, 18 | 19) => [0.010 * side, 0.0, 0.0],
        2 if hand_root.is_some() || matches!(joint, 20 | 21) => [0.020 * side, 0.0, 0.0],
        // Leg length: knees 1.2 cm and feet 2.5 cm lower.
        3 if matches!(joint, 4 | 5) => [0.0, -0.012, 0.0],
        3 if matches!(joint, 7 | 8 | 10 | 11) => [0.0, -0.025, 0.0],
        // Torso length: the spine stretches, everything above it rises 1.4 cm.
        4 if joint == 3 => [0.0, 0.004, 0.0],
        4 if joint == 6 => [0.0, 0.008, 0.0],
        4 if joint == SPINE3 => [0.0, 0.010, 0.0],
        4 if upper => [0.0, 0.014, 0.0],
        // Girth: wider hips, spine set back, collars slightly out.
        5 if matches!(joint, 1 | 2) => [0.010 * side, 0.0, 0.0],
        5 if matches!(joint, 3 | 6 | 9) => [0.0, 0.0, -0.006],
        5 if matches!(joint, 13 | 14) => [0.004 * side, 0.0, 0.0],
        // Hand size: 8 % larger about the wrist.
        6 => match hand_root {
            Some(w) => [0, 1, 2].map(|a| 0.08 * (p[a] - w[a])),
            None => [0.0; 3],
        },
        // Neck length: the head rises 1.2 cm, the neck joint 0.4 cm.
        7 if joint == NECK => [0.0, 0.004, 0.0],
        7 if is_head(joint) => [0.0, 0.012, 0.0],
        // Posture: head forward 1.5 cm, neck 0.8 cm, arms 0.6 cm.
        8 if is_head(joint) => [0.0, 0.0, 0.015],
        8 if joint == NECK => [0.0, 0.0, 0.008],
        8 if arm => [0.0, 0.0, 0.006],
        // Hip width: hips 1.2 cm, knees 1 cm, ankles and feet 0.8 cm out.
        9 if matches!(joint, 1 | 2) => [0.012 * side, 0.0, 0.0],
        9 if matches!(joint, 4 | 5) => [0.010 * side, 0.0, 0.0],
        9 if matches!(joint, 7 | 8 | 10 | 11) => [0.008 * side, 0.0, 0.0],
        _ => [0.0; 3],
    }
}

/// The synthetic model's hand pose mean for the left hand: fingers curled
/// a little (flexion about −Z for the left hand, whose fingers point +X and
/// whose palm faces −Y), slight spread, thumb turned towards the palm.
fn synthetic_left_hand_mean() -> [f64; HAND_POSE_DIM] {
    // Flexion (rad) of joints 1–3 per finger: index, middle, pinky, ring.
    const FLEXION: [[f64; 3]; 4] = [
        [0.20, 0.30, 0.15],
        [0.25, 0.35, 0.18],
        [0.35, 0.40, 0.20],
        [0.30, 0.40, 0.20],
    ];
    // Spread at the first joint, about Y: the index towards the thumb (+Z).
    const SPREAD: [f64; 4] = [-0.06, 0.0, 0.08, 0.04];
    const THUMB: [[f64; 3]; 3] = [[0.25, 0.10, -0.15], [0.0, 0.10, -0.20], [0.0, 0.05, -0.25]];
    let mut mean = [0.0; HAND_POSE_DIM];
    for (finger, (flexion, spread)) in FLEXION.iter().zip(SPREAD).enumerate() {
        for (phalanx, angle) in flexion.iter().enumerate() {
            let at = 3 * (3 * finger + phalanx);
            mean[at + 2] = -angle;
            if phalanx == 0 {
                mean[at + 1] = spread;
            }
        }
    }
    for (phalanx, rotation) in THUMB.iter().enumerate() {
        mean[3 * (12 + phalanx)..][..3].copy_from_slice(rotation);
    }
    mean
}

/// Mirrors a left-hand pose to the right hand: reflecting x → −x maps an
/// axis-angle (pseudo)vector (x, y, z) to (x, −y, −z).
fn mirror_hand(left: &[f64; HAND_POSE_DIM]) -> [f64; HAND_POSE_DIM] {
    let mut right = *left;
    for k in 0..15 {
        right[3 * k + 1] = -left[3 * k + 1];
        right[3 * k + 2] = -left[3 * k + 2];
    }
    right
}

/// 45 orthonormal left-hand PCA rows: a whole-hand curl, a spread, a thumb
/// opposition, then seeded random directions, Gram–Schmidt orthonormalised.
fn synthetic_left_hand_components() -> Vec<[f64; HAND_POSE_DIM]> {
    let mut seeds: Vec<[f64; HAND_POSE_DIM]> = Vec::new();
    let mut curl = [0.0; HAND_POSE_DIM];
    let mut spread = [0.0; HAND_POSE_DIM];
    for finger in 0..4 {
        for phalanx in 0..3 {
            curl[3 * (3 * finger + phalanx) + 2] = -1.0;
        }
        spread[3 * (3 * finger) + 1] = [-1.0, -0.3, 1.0, 0.3][finger];
    }
    let mut opposition = [0.0; HAND_POSE_DIM];
    opposition[3 * 12..3 * 15].copy_from_slice(&[1.0, 0.5, -0.5, 0.0, 0.3, -1.0, 0.0, 0.2, -1.0]);
    seeds.extend([curl, spread, opposition]);
    let mut random = SplitMix64::from_state(0x5EED_0045);
    while seeds.len() < 3 * HAND_POSE_DIM {
        seeds.push([0.0; HAND_POSE_DIM].map(|_| random.range(-1.0, 1.0)));
    }
    let mut rows: Vec<[f64; HAND_POSE_DIM]> = Vec::with_capacity(HAND_POSE_DIM);
    for mut v in seeds {
        if rows.len() == HAND_POSE_DIM {
            break;
        }
        // Twice, for orthogonality to rounding error.
        for _ in 0..2 {
            for row in &rows {
                let dot: f64 = v.iter().zip(row).map(|(a, b)| a * b).sum();
                for (x, r) in v.iter_mut().zip(row) {
                    *x -= dot * r;
                }
            }
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm > 1e-6 {
            rows.push(v.map(|x| x / norm));
        }
    }
    rows
}

pub(super) fn f64_array(shape: Vec<usize>, values: Vec<f64>) -> Array {
    Array {
        shape,
        data: ArrayData::F64(values),
    }
}

/// A small synthetic SMPL-X model in the official npz layout: the same keys,
/// shapes (but V = 235 vertices) and dtypes as `SMPLX_NEUTRAL_2020.npz` as
/// smplx's loader reads it: `v_template (V,3)`, `shapedirs (V,3,400)`
/// (300 shape + 100 expression), `posedirs (V,3,486)`, `J_regressor (55,V)`,
/// `weights (V,55)`, `hands_components{l,r} (45,45)`, `hands_mean{l,r}
/// (45,)`, all float64; `kintree_table (2,55)` int64 with the root's parent
/// 4294967295; `f (F,3)` uint32.
///
/// Deterministic. Proportions (metres, a 1.70 m adult, floor at y = −0.95,
/// pelvis at (0, −0.02, 0.01)): hips ±0.09 x at −0.10; knees −0.48; ankles
/// −0.87; spine1/2/3 at 0.09/0.22/0.28; neck 0.50; head 0.60; eyes ±0.032 at
/// 0.655, z 0.085; collars ±0.07 at 0.42; shoulders ±0.18 at 0.44 (T-pose,
/// arms along ±X, palms down); upper arm 0.27, forearm 0.25 (wrists ±0.70);
/// hand: MCPs 0.078–0.095 beyond the wrist, phalanges 0.019–0.043, thumb
/// pointing forward (+Z).
///
/// Each joint owns 4 vertices (its position, +1 cm along y, +1 cm along z
/// — 4 mm on the hands — and the point balancing them), which its
/// J_regressor row weights 0.4, 0.2, 0.2, 0.2, so the regressed joint is the
/// joint; 15 extra vertices (finger tips, nose, toes, heels) have no
/// regressor weight. Shape components 0–9 change proportions: stature ±4 %,
/// shoulder breadth, arm length, leg length, torso length, girth, hand size,
/// neck length, posture, hip width (per unit coefficient, see the source);
/// 10–299 are seeded per-vertex details under 2 mm that shrink with k;
/// expression components (300–399) move only the jaw, eye and nose
/// vertices, under 3 mm. The hand PCA rows are orthonormal; the first is a
/// whole-hand curl. `hands_mean` curls the fingers 0.15–0.40 rad per joint.
/// `posedirs` is zero and `weights` binds each vertex to its joint.
pub fn synthetic_model() -> Vec<(String, Array)> {
    const COMPONENTS: usize = 400;
    const SHAPE: usize = 300;
    let mut positions: Vec<[f64; 3]> = Vec::new();
    let mut owner: Vec<usize> = Vec::new();
    for joint in 0..JOINT_COUNT {
        let p = synthetic_joint(joint);
        let s = if joint >= HAND_START[0] { 0.004 } else { 0.01 };
        for offset in [[0.0, 0.0, 0.0], [0.0, s, 0.0], [0.0, 0.0, s], [0.0, -s, -s]] {
            positions.push([p[0] + offset[0], p[1] + offset[1], p[2] + offset[2]]);
            owner.push(joint);
        }
    }
    for (p, joint) in synthetic_extras() {
        positions.push(p);
        owner.push(joint);
    }
    let v = positions.len();
    // Expressions move the jaw and eye clusters and the nose, the 11th extra
    // vertex (after the 10 finger tips).
    let nose = 4 * JOINT_COUNT + 10;
    debug_assert_eq!(positions[nose], [0.0, 0.63, 0.12]);

    let mut shapedirs = vec![0.0; v * 3 * COMPONENTS];
    let mut detail = SplitMix64::from_state(0x5EED_0300);
    for (vertex, (&p, &joint)) in positions.iter().zip(&owner).enumerate() {
        for k in 0..COMPONENTS {
            let d = if k < 10 {
                shape_displacement(k, joint, p)
            } else if k < SHAPE {
                let scale = 0.002 / (1.0 + (k - 10) as f64 / 20.0);
                [0.0; 3].map(|_| scale * detail.range(-1.0, 1.0))
            } else if (is_head(joint) && joint != HEAD) || vertex == nose {
                let scale = 0.003 / (1.0 + (k - SHAPE) as f64 / 10.0);
                [0.0; 3].map(|_| scale * detail.range(-1.0, 1.0))
            } else {
                [0.0; 3]
            };
            for axis in 0..3 {
                shapedirs[(3 * vertex + axis) * COMPONENTS + k] = d[axis];
            }
        }
    }

    let mut regressor = vec![0.0; JOINT_COUNT * v];
    for joint in 0..JOINT_COUNT {
        for (k, weight) in [0.4, 0.2, 0.2, 0.2].into_iter().enumerate() {
            regressor[joint * v + 4 * joint + k] = weight;
        }
    }
    let mut weights = vec![0.0; v * JOINT_COUNT];
    for (vertex, &joint) in owner.iter().enumerate() {
        weights[vertex * JOINT_COUNT + joint] = 1.0;
    }
    let mut kintree = vec![0i64; 2 * JOINT_COUNT];
    for joint in 0..JOINT_COUNT {
        kintree[joint] = PARENTS[joint].map_or(i64::from(u32::MAX), |p| p as i64);
        kintree[JOINT_COUNT + joint] = joint as i64;
    }
    let faces: Vec<u32> = (0..JOINT_COUNT as u32)
        .flat_map(|j| [4 * j + 1, 4 * j + 2, 4 * j + 3])
        .collect();
    let left_mean = synthetic_left_hand_mean();
    let left_components = synthetic_left_hand_components();
    let right_components: Vec<[f64; HAND_POSE_DIM]> =
        left_components.iter().map(mirror_hand).collect();
    let flatten =
        |rows: &[[f64; HAND_POSE_DIM]]| rows.iter().flatten().copied().collect::<Vec<f64>>();

    vec![
        (
            "v_template".into(),
            f64_array(vec![v, 3], positions.iter().flatten().copied().collect()),
        ),
        (
            "shapedirs".into(),
            f64_array(vec![v, 3, COMPONENTS], shapedirs),
        ),
        (
            "posedirs".into(),
            f64_array(
                vec![v, 3, 9 * (JOINT_COUNT - 1)],
                vec![0.0; v * 3 * 9 * (JOINT_COUNT - 1)],
            ),
        ),
        (
            "J_regressor".into(),
            f64_array(vec![JOINT_COUNT, v], regressor),
        ),
        ("weights".into(), f64_array(vec![v, JOINT_COUNT], weights)),
        (
            "kintree_table".into(),
            Array {
                shape: vec![2, JOINT_COUNT],
                data: ArrayData::I64(kintree),
            },
        ),
        (
            "f".into(),
            Array {
                shape: vec![JOINT_COUNT, 3],
                data: ArrayData::U32(faces),
            },
        ),
        (
            "hands_componentsl".into(),
            f64_array(
                vec![HAND_POSE_DIM, HAND_POSE_DIM],
                flatten(&left_components),
            ),
        ),
        (
            "hands_componentsr".into(),
            f64_array(
                vec![HAND_POSE_DIM, HAND_POSE_DIM],
                flatten(&right_components),
            ),
        ),
        (
            "hands_meanl".into(),
            f64_array(vec![HAND_POSE_DIM], left_mean.to_vec()),
        ),
        (
            "hands_meanr".into(),
            f64_array(vec![HAND_POSE_DIM], mirror_hand(&left_mean).to_vec()),
        ),
    ]
}

/// Writes [`synthetic_model`] to `path` (deflated, as a real model is
/// usually shipped compressed).
pub fn write_synthetic_model(path: impl AsRef<Path>) -> Result<(), NpzError> {
    let entries = synthetic_model();
    let refs: Vec<(&str, &Array)> = entries.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_npz(path, &refs, Compression::Deflated)
}
