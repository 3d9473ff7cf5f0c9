//! The SMPL-X body model, as far as skeleton joints go: rest joints from
//! shape coefficients, forward kinematics of the 55 kinematic joints, hand
//! PCA expansion, the pose-vector layouts the corpora use, and (in
//! [`synthetic`]) a synthetic model file in the official layout.
//!
//! The model file is the official `.npz` (`SMPLX_NEUTRAL_2020.npz` for
//! SHOW/TalkSHOW, `SMPLX_MALE_shape2019_exp2020.npz` for Streamer). It is
//! licensed and never shipped; [`synthetic_model`] builds a stand-in with
//! the same keys, shapes and dtypes. Only `v_template`, `shapedirs`,
//! `J_regressor`, `kintree_table` and the hand PCA are read: joints need no
//! mesh (`posedirs`, `weights`, `f`).
//!
//! The maths is that of vchoutas/smplx `lbs.py` restricted to joints:
//! rest joints J = J_regressor · (v_template + shapedirs · [β, ψ]);
//! each joint's transform is [R(θ_j) | J_j − J_parent] chained from the
//! pelvis, whose transform is [R(θ_0) | J_0]; the posed joint is the
//! translation of its world transform, plus `transl`. So the global
//! orientation turns the body about the rest pelvis, not the origin.
//!
//! Frame: the model's own, metres, +Y up, the body faces +Z, its left at
//! +X. SHOW and Streamer fit in the camera frame (Y down): their
//! `global_orient` is near 180° about X.

use std::borrow::Cow;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

mod synthetic;

pub use synthetic::{synthetic_model, write_synthetic_model};

use crate::skeleton::Side;
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{NpzError, NpzReader};

/// Number of kinematic joints of SMPL-X.
pub const JOINT_COUNT: usize = 55;

/// Length of a full pose vector: 55 joints × 3 axis-angle values.
pub const FULL_POSE_DIM: usize = 3 * JOINT_COUNT;

/// Number of axis-angle values of one hand (15 joints × 3).
pub const HAND_POSE_DIM: usize = 45;

/// SMPL-X joint names (vchoutas/smplx `joint_names.py`, `JOINT_NAMES[:55]`).
pub const JOINT_NAMES: [&str; JOINT_COUNT] = [
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
    "jaw",
    "left_eye_smplhf",
    "right_eye_smplhf",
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

pub const PELVIS: usize = 0;
pub const SPINE3: usize = 9;
pub const NECK: usize = 12;
pub const HEAD: usize = 15;
pub const LEFT_SHOULDER: usize = 16;
pub const RIGHT_SHOULDER: usize = 17;
pub const LEFT_ELBOW: usize = 18;
pub const RIGHT_ELBOW: usize = 19;
pub const LEFT_WRIST: usize = 20;
pub const RIGHT_WRIST: usize = 21;
pub const JAW: usize = 22;
pub const LEFT_EYE: usize = 23;
pub const RIGHT_EYE: usize = 24;

/// First joint of each hand (`left_index1`, `right_index1`), indexed by
/// [`Side`]; each hand is 15 joints: index, middle, pinky, ring, thumb, ×3.
pub const HAND_START: [usize; 2] = [25, 40];

/// Parent of each joint (`None` for the pelvis): the SMPL-X kinematic tree,
/// row 0 of every SMPL-X model's `kintree_table`.
pub const PARENTS: [Option<usize>; JOINT_COUNT] = {
    const RAW: [i32; JOINT_COUNT] = [
        -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 15, 15, 15, 20,
        25, 26, 20, 28, 29, 20, 31, 32, 20, 34, 35, 20, 37, 38, 21, 40, 41, 21, 43, 44, 21, 46, 47,
        21, 49, 50, 21, 52, 53,
    ];
    let mut parents = [None; JOINT_COUNT];
    let mut j = 1;
    while j < JOINT_COUNT {
        parents[j] = Some(RAW[j] as usize);
        j += 1;
    }
    parents
};

/// Axis-angle rotation of every joint relative to its parent (radians), in
/// SMPL-X joint order.
pub type FullPose = [[f64; 3]; JOINT_COUNT];

/// Positions of the 55 joints, in metres.
pub type SmplxJoints = [Vector3<f64>; JOINT_COUNT];

fn parent(joint: usize) -> usize {
    PARENTS[joint].expect("only the pelvis has no parent, and FK starts below it")
}

/// A model file that cannot be used, or an input that does not fit it.
#[derive(Debug, thiserror::Error)]
pub enum SmplxError {
    #[error(transparent)]
    Npz(#[from] NpzError),
    #[error("{}: {key}: expected shape {expected}, found {found:?}", path.display())]
    Shape {
        path: PathBuf,
        key: &'static str,
        expected: String,
        found: Vec<usize>,
    },
    #[error("{}: {key}: expected numbers, found dtype {found}", path.display())]
    Dtype {
        path: PathBuf,
        key: &'static str,
        found: String,
    },
    #[error("{}: {key}: element {index} is {value}, not a finite number", path.display())]
    NonFinite {
        path: PathBuf,
        key: &'static str,
        index: usize,
        value: f64,
    },
    #[error("{}: kintree_table: joint {joint} has parent {found}, SMPL-X has {expected}", path.display())]
    Kintree {
        path: PathBuf,
        joint: &'static str,
        expected: String,
        found: f64,
    },
    #[error("{side:?} hand: {given} PCA coefficients, but the model has {available} components")]
    HandCoefficients {
        side: Side,
        given: usize,
        available: usize,
    },
    #[error("pose vector has {found} values, expected {FULL_POSE_DIM} (55 joints × 3)")]
    PoseLength { found: usize },
}

/// What a hand pose of zeros means: smplx's `flat_hand_mean`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandMean {
    /// `flat_hand_mean=True`: zeros are a flat hand and nothing is added
    /// (Streamer's 45-D axis-angle hands).
    Flat,
    /// `flat_hand_mean=False`, smplx's default: the model's `hands_mean` is
    /// added to the hand pose (SHOW's 12-D PCA hands, TalkSHOW).
    Model,
}

/// Order of the joints' axis-angle triples in a 165-D pose vector.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseLayout {
    /// SMPL-X joint order: global, body 1–21, jaw, leye, reye, left hand
    /// 25–39, right hand 40–54 (BEAT2 `poses`).
    SmplX,
    /// TalkSHOW and Streamer: jaw, leye, reye, global, body (63), left hand
    /// (45), right hand (45). The hands sit where SMPL-X has them.
    TalkShow,
}

impl PoseLayout {
    /// Offset of `joint`'s three values in a vector of this layout.
    pub fn offset(self, joint: usize) -> usize {
        match (self, joint) {
            (PoseLayout::SmplX, j) => 3 * j,
            (PoseLayout::TalkShow, JAW) => 0,
            (PoseLayout::TalkShow, LEFT_EYE) => 3,
            (PoseLayout::TalkShow, RIGHT_EYE) => 6,
            // Global then body: joint j (0..=21) at 9 + 3 j.
            (PoseLayout::TalkShow, j) if j <= RIGHT_WRIST => 9 + 3 * j,
            (PoseLayout::TalkShow, j) => 3 * j,
        }
    }
}

/// A 165-D pose vector of `layout` as SMPL-X joint-order triples.
///
/// Errors: [`SmplxError::PoseLength`] unless `values` has 165 entries.
pub fn full_pose_from_vector(values: &[f64], layout: PoseLayout) -> Result<FullPose, SmplxError> {
    if values.len() != FULL_POSE_DIM {
        return Err(SmplxError::PoseLength {
            found: values.len(),
        });
    }
    let mut pose = [[0.0; 3]; JOINT_COUNT];
    for (joint, triple) in pose.iter_mut().enumerate() {
        let at = layout.offset(joint);
        triple.copy_from_slice(&values[at..at + 3]);
    }
    Ok(pose)
}

/// The inverse of [`full_pose_from_vector`].
pub fn full_pose_to_vector(pose: &FullPose, layout: PoseLayout) -> [f64; FULL_POSE_DIM] {
    let mut values = [0.0; FULL_POSE_DIM];
    for (joint, triple) in pose.iter().enumerate() {
        let at = layout.offset(joint);
        values[at..at + 3].copy_from_slice(triple);
    }
    values
}

/// A pose given part by part, as the SHOW and Streamer pickles store it
/// (axis-angle, radians; hands already expanded to 45-D with their mean).
#[derive(Clone, Debug, PartialEq)]
pub struct PoseParts {
    pub global_orient: [f64; 3],
    /// Joints 1–21.
    pub body: [f64; 63],
    pub jaw: [f64; 3],
    pub leye: [f64; 3],
    pub reye: [f64; 3],
    pub left_hand: [f64; HAND_POSE_DIM],
    pub right_hand: [f64; HAND_POSE_DIM],
}

impl PoseParts {
    pub fn to_full_pose(&self) -> FullPose {
        let mut pose = [[0.0; 3]; JOINT_COUNT];
        pose[PELVIS] = self.global_orient;
        for k in 0..21 {
            pose[1 + k].copy_from_slice(&self.body[3 * k..3 * k + 3]);
        }
        pose[JAW] = self.jaw;
        pose[LEFT_EYE] = self.leye;
        pose[RIGHT_EYE] = self.reye;
        for (side, hand) in [
            (Side::Left, &self.left_hand),
            (Side::Right, &self.right_hand),
        ] {
            for k in 0..15 {
                pose[HAND_START[side as usize] + k].copy_from_slice(&hand[3 * k..3 * k + 3]);
            }
        }
        pose
    }
}

/// The rotation matrix of an axis-angle vector (radians): Rodrigues'
/// formula R = I + (sin θ / θ) K + ((1 − cos θ) / θ²) K², K = \[r\]×.
///
/// Near θ = 0 both coefficients come from their Taylor series, so tiny and
/// zero vectors are exact (smplx instead adds 1e-8 to each component before
/// taking the norm, an error of up to ~1.7e-8 rad). Angles beyond π are
/// fine. Non-finite input gives a non-finite matrix.
pub fn rodrigues(axis_angle: [f64; 3]) -> Matrix3<f64> {
    let r = Vector3::from(axis_angle);
    let theta2 = r.norm_squared();
    let (a, b) = if theta2 < 1e-8 {
        // θ < 1e-4: the next terms, θ⁶/5040 and θ⁶/40320, are below 1e-27.
        (
            1.0 - theta2 / 6.0 + theta2 * theta2 / 120.0,
            0.5 - theta2 / 24.0 + theta2 * theta2 / 720.0,
        )
    } else {
        let theta = theta2.sqrt();
        // 1 − cos θ = 2 sin²(θ/2), which does not cancel for small θ.
        let half = (0.5 * theta).sin() / theta;
        (theta.sin() / theta, 2.0 * half * half)
    };
    let k = r.cross_matrix();
    Matrix3::identity() + k * a + k * k * b
}

/// The body-model gender an SMPL-X model file is for: its own `gender`
/// member when it has one, else its name, as the official files are named
/// (`SMPLX_NEUTRAL.npz`, `SMPLX_MALE_shape2019_exp2020.npz`,
/// `SMPLX_FEMALE.npz`, which `smplx.create` picks by gender). `None` when
/// neither tells.
pub fn model_gender(model: &Path) -> Option<String> {
    let own = NpzReader::open(model).ok().and_then(|mut npz| {
        let array = npz.read("gender").ok()?;
        normalise_gender(array.strings()?.first()?)
    });
    own.or_else(|| {
        let name = model.file_name()?.to_string_lossy().to_ascii_lowercase();
        // FEMALE contains MALE: test it first.
        ["female", "male", "neutral"]
            .into_iter()
            .find(|g| name.contains(g))
            .map(str::to_string)
    })
}

/// `neutral`, `male` or `female` from a gender as files spell it
/// (`Neutral`, `b'male'`, `f`); `None` for anything else.
pub fn normalise_gender(text: &str) -> Option<String> {
    let text = text.trim().to_ascii_lowercase();
    Some(
        match text.as_str() {
            "neutral" | "n" => "neutral",
            "male" | "m" => "male",
            "female" | "f" => "female",
            _ => return None,
        }
        .to_string(),
    )
}

/// The joint-related content of an SMPL-X model file.
#[derive(Clone, Debug)]
pub struct SmplxModel {
    /// J_regressor · v_template.
    joint_template: SmplxJoints,
    /// J_regressor · shapedirs, (55, 3, components), C order.
    joint_dirs: Vec<f64>,
    components: usize,
    shape_dims: usize,
    expression_start: usize,
    expression_dims: usize,
    /// Hand PCA rows (`hands_components{l,r}`), by side.
    hand_components: [Vec<[f64; HAND_POSE_DIM]>; 2],
    hands_mean: [[f64; HAND_POSE_DIM]; 2],
    vertex_count: usize,
}

/// The values of a numeric array as f64, borrowed when already f64.
fn numbers<'a>(
    path: &Path,
    key: &'static str,
    array: &'a Array,
) -> Result<Cow<'a, [f64]>, SmplxError> {
    let values = match &array.data {
        ArrayData::F64(v) => Cow::Borrowed(v.as_slice()),
        _ => Cow::Owned(array.to_f64().ok_or_else(|| SmplxError::Dtype {
            path: path.to_path_buf(),
            key,
            found: array.dtype_name(),
        })?),
    };
    if let Some(index) = values.iter().position(|v| !v.is_finite()) {
        return Err(SmplxError::NonFinite {
            path: path.to_path_buf(),
            key,
            index,
            value: values[index],
        });
    }
    Ok(values)
}

fn check_shape(
    path: &Path,
    key: &'static str,
    array: &Array,
    ok: bool,
    expected: impl Into<String>,
) -> Result<(), SmplxError> {
    if ok {
        Ok(())
    } else {
        Err(SmplxError::Shape {
            path: path.to_path_buf(),
            key,
            expected: expected.into(),
            found: array.shape.clone(),
        })
    }
}

impl SmplxModel {
    /// Loads the joint-related arrays of an official-layout SMPL-X `.npz`
    /// and checks their shapes and the kinematic tree.
    ///
    /// Errors: [`SmplxError::Npz`] when the file or a key cannot be read
    /// (naming both), [`SmplxError::Shape`], [`SmplxError::Dtype`],
    /// [`SmplxError::NonFinite`] and [`SmplxError::Kintree`] naming the key.
    pub fn load(path: impl AsRef<Path>) -> Result<SmplxModel, SmplxError> {
        let mut reader = NpzReader::open(path)?;
        let path = reader.path().to_path_buf();
        SmplxModel::build(&path, |key| Ok(reader.read(key)?))
    }

    /// Builds a model from arrays already in memory (e.g. [`synthetic_model`]);
    /// `path` only names the source in errors.
    pub fn from_entries(
        path: &Path,
        entries: &[(String, Array)],
    ) -> Result<SmplxModel, SmplxError> {
        SmplxModel::build(path, |key| {
            entries
                .iter()
                .find(|(name, _)| name == key)
                .map(|(_, array)| array.clone())
                .ok_or_else(|| {
                    SmplxError::Npz(NpzError::Missing {
                        path: path.to_path_buf(),
                        entry: key.to_string(),
                        available: entries.iter().map(|(n, _)| n.clone()).collect(),
                    })
                })
        })
    }

    fn build(
        path: &Path,
        mut get: impl FnMut(&'static str) -> Result<Array, SmplxError>,
    ) -> Result<SmplxModel, SmplxError> {
        let v_template = get("v_template")?;
        check_shape(
            path,
            "v_template",
            &v_template,
            v_template.shape.len() == 2 && v_template.shape[1] == 3 && v_template.shape[0] > 0,
            "(V, 3)",
        )?;
        let vertex_count = v_template.shape[0];
        let template = numbers(path, "v_template", &v_template)?;

        let shapedirs = get("shapedirs")?;
        let shape_ok = shapedirs.shape.len() >= 2
            && shapedirs.shape.len() <= 3
            && shapedirs.shape[..2] == [vertex_count, 3]
            && shapedirs.shape.get(2).is_none_or(|&c| c > 0);
        check_shape(
            path,
            "shapedirs",
            &shapedirs,
            shape_ok,
            format!("({vertex_count}, 3, C)"),
        )?;
        // A 2-D shapedirs is one component, as smplx reads it.
        let components = shapedirs.shape.get(2).copied().unwrap_or(1);
        let dirs = numbers(path, "shapedirs", &shapedirs)?;

        let regressor = get("J_regressor")?;
        check_shape(
            path,
            "J_regressor",
            &regressor,
            regressor.shape == [JOINT_COUNT, vertex_count],
            format!("({JOINT_COUNT}, {vertex_count})"),
        )?;
        let regressor_values = numbers(path, "J_regressor", &regressor)?;

        let kintree = get("kintree_table")?;
        check_shape(
            path,
            "kintree_table",
            &kintree,
            kintree.shape == [2, JOINT_COUNT],
            format!("(2, {JOINT_COUNT})"),
        )?;
        let tree = numbers(path, "kintree_table", &kintree)?;
        for (joint, &found) in tree[..JOINT_COUNT].iter().enumerate() {
            let ok = match PARENTS[joint] {
                // uint32(-1), as the official files store it, or -1.
                None => found == -1.0 || found == f64::from(u32::MAX),
                Some(p) => found == p as f64,
            };
            if !ok {
                return Err(SmplxError::Kintree {
                    path: path.to_path_buf(),
                    joint: JOINT_NAMES[joint],
                    expected: PARENTS[joint].map_or("none (-1 or 4294967295)".into(), |p| {
                        format!("{p} ({})", JOINT_NAMES[p])
                    }),
                    found,
                });
            }
        }

        let mut hand_components: [Vec<[f64; HAND_POSE_DIM]>; 2] = [Vec::new(), Vec::new()];
        let mut hands_mean = [[0.0; HAND_POSE_DIM]; 2];
        for side in Side::BOTH {
            let (components_key, mean_key) = match side {
                Side::Left => ("hands_componentsl", "hands_meanl"),
                Side::Right => ("hands_componentsr", "hands_meanr"),
            };
            let array = get(components_key)?;
            check_shape(
                path,
                components_key,
                &array,
                array.shape.len() == 2 && array.shape[1] == HAND_POSE_DIM && array.shape[0] > 0,
                "(K, 45)",
            )?;
            let values = numbers(path, components_key, &array)?;
            hand_components[side as usize] = values
                .chunks_exact(HAND_POSE_DIM)
                .map(|row| row.try_into().expect("chunks_exact yields 45 values"))
                .collect();
            let array = get(mean_key)?;
            check_shape(
                path,
                mean_key,
                &array,
                array.shape == [HAND_POSE_DIM],
                "(45,)",
            )?;
            hands_mean[side as usize].copy_from_slice(&numbers(path, mean_key, &array)?);
        }

        // Regress once: J_regressor is sparse in the real model (a few dozen
        // vertices per joint), so skipping zeros makes this cheap, and
        // rest_joints is then O(55 · 3 · components) per call.
        let mut joint_template = [Vector3::zeros(); JOINT_COUNT];
        let mut joint_dirs = vec![0.0; JOINT_COUNT * 3 * components];
        for (joint, row) in regressor_values.chunks_exact(vertex_count).enumerate() {
            for (vertex, &weight) in row.iter().enumerate() {
                if weight == 0.0 {
                    continue;
                }
                for axis in 0..3 {
                    joint_template[joint][axis] += weight * template[3 * vertex + axis];
                    let source = &dirs[(3 * vertex + axis) * components..][..components];
                    let target = &mut joint_dirs[(3 * joint + axis) * components..][..components];
                    for (t, s) in target.iter_mut().zip(source) {
                        *t += weight * s;
                    }
                }
            }
        }

        // smplx (body_models.py) splits shapedirs this way: 300 shape and 100
        // expression components in a 2020 model (400 columns), otherwise 10
        // and the next 10.
        let (shape_dims, expression_start, expression_end) = if components >= 400 {
            (300, 300, 400)
        } else {
            (components.min(10), 10, 20)
        };
        let expression_dims = expression_end
            .min(components)
            .saturating_sub(expression_start);
        Ok(SmplxModel {
            joint_template,
            joint_dirs,
            components,
            shape_dims,
            expression_start,
            expression_dims,
            hand_components,
            hands_mean,
            vertex_count,
        })
    }

    /// Number of mesh vertices (V).
    pub fn vertex_count(&self) -> usize {
        self.vertex_count
    }

    /// Number of shape coefficients the model uses (S: 300 or 10).
    pub fn shape_dims(&self) -> usize {
        self.shape_dims
    }

    /// Number of expression coefficients the model uses (100 or 10).
    pub fn expression_dims(&self) -> usize {
        self.expression_dims
    }

    /// Number of hand PCA components of one hand (45 in official files).
    pub fn hand_component_count(&self, side: Side) -> usize {
        self.hand_components[side as usize].len()
    }

    /// The model's mean hand pose (`hands_meanl`/`hands_meanr`), 45-D axis-angle.
    pub fn hands_mean(&self, side: Side) -> &[f64; HAND_POSE_DIM] {
        &self.hands_mean[side as usize]
    }

    /// Rest joint positions (metres) for shape coefficients `betas` and a
    /// neutral expression: J_regressor · (v_template + shapedirs · β). Only
    /// the first min(β.len(), S) coefficients count, as smplx's `num_betas`.
    pub fn rest_joints(&self, betas: &[f64]) -> SmplxJoints {
        self.rest_joints_with_expression(betas, &[])
    }

    /// Rest joint positions with expression coefficients ψ too (they move
    /// mainly the jaw and eyes): the first min(ψ.len(), E) count.
    pub fn rest_joints_with_expression(&self, betas: &[f64], expression: &[f64]) -> SmplxJoints {
        let betas = &betas[..betas.len().min(self.shape_dims)];
        let expression = &expression[..expression.len().min(self.expression_dims)];
        let mut joints = self.joint_template;
        for (joint, position) in joints.iter_mut().enumerate() {
            for axis in 0..3 {
                let dirs =
                    &self.joint_dirs[(3 * joint + axis) * self.components..][..self.components];
                let shape: f64 = betas.iter().zip(dirs).map(|(b, d)| b * d).sum();
                let face: f64 = expression
                    .iter()
                    .zip(&dirs[self.expression_start.min(self.components)..])
                    .map(|(e, d)| e * d)
                    .sum();
                position[axis] += shape + face;
            }
        }
        joints
    }

    /// World joint positions (metres) of `pose` (SMPL-X joint order) on the
    /// skeleton `rest`, translated by `transl_m`: smplx's `J_transformed +
    /// transl`, the first 55 rows of its `output.joints`.
    pub fn joints(&self, rest: &SmplxJoints, pose: &FullPose, transl_m: [f64; 3]) -> SmplxJoints {
        let mut rotation = [Matrix3::identity(); JOINT_COUNT];
        let mut position = [Vector3::zeros(); JOINT_COUNT];
        rotation[PELVIS] = rodrigues(pose[PELVIS]);
        position[PELVIS] = rest[PELVIS];
        // PARENTS lists every parent before its children.
        for joint in 1..JOINT_COUNT {
            let p = parent(joint);
            position[joint] = position[p] + rotation[p] * (rest[joint] - rest[p]);
            rotation[joint] = rotation[p] * rodrigues(pose[joint]);
        }
        let transl = Vector3::from(transl_m);
        position.map(|x| x + transl)
    }

    /// A hand's 45-D axis-angle pose from PCA coefficients:
    /// coefficients · components[..n], plus `hands_mean` for [`HandMean::Model`].
    /// SHOW stores 12 coefficients and uses the mean.
    ///
    /// Errors: [`SmplxError::HandCoefficients`] for more coefficients than
    /// the model has components.
    pub fn expand_hand_pca(
        &self,
        side: Side,
        coefficients: &[f64],
        mean: HandMean,
    ) -> Result<[f64; HAND_POSE_DIM], SmplxError> {
        let components = &self.hand_components[side as usize];
        if coefficients.len() > components.len() {
            return Err(SmplxError::HandCoefficients {
                side,
                given: coefficients.len(),
                available: components.len(),
            });
        }
        let mut pose = [0.0; HAND_POSE_DIM];
        for (c, row) in coefficients.iter().zip(components) {
            for (p, r) in pose.iter_mut().zip(row) {
                *p += c * r;
            }
        }
        if mean == HandMean::Model {
            for (p, m) in pose.iter_mut().zip(&self.hands_mean[side as usize]) {
                *p += m;
            }
        }
        Ok(pose)
    }

    /// Adds `hands_mean` to both hands of a full pose whose hands are
    /// axis-angle relative to the mean (smplx with `use_pca=False,
    /// flat_hand_mean=False`); does nothing for [`HandMean::Flat`].
    pub fn apply_hand_mean(&self, pose: &mut FullPose, mean: HandMean) {
        if mean == HandMean::Flat {
            return;
        }
        for side in Side::BOTH {
            let start = HAND_START[side as usize];
            let joints = pose[start..start + 15].iter_mut().flatten();
            for (value, m) in joints.zip(&self.hands_mean[side as usize]) {
                *value += m;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::synthetic::{f64_array, synthetic_joint};
    use super::*;
    use gestadapt_formats::npz::{write_npz, Compression};
    use gestadapt_testkit::shared;
    use nalgebra::Rotation3;

    fn model() -> SmplxModel {
        SmplxModel::from_entries(Path::new("synthetic"), &synthetic_model()).unwrap()
    }

    fn v(p: [f64; 3]) -> Vector3<f64> {
        Vector3::from(p)
    }

    fn max_abs(m: Matrix3<f64>) -> f64 {
        m.iter().fold(0.0f64, |a, x| a.max(x.abs()))
    }

    #[test]
    fn rodrigues_matches_nalgebra_from_small_angles_to_beyond_pi() {
        let axes = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, -1.0],
            [0.6, -0.8, 0.0],
            [1.0 / 3f64.sqrt(), 1.0 / 3f64.sqrt(), -1.0 / 3f64.sqrt()],
        ];
        let angles = [
            0.0,
            1e-300,
            1e-12,
            1e-9,
            1e-6,
            9.99e-5,
            1e-4,
            1.01e-4,
            1e-3,
            0.1,
            1.0,
            2.0,
            std::f64::consts::PI - 1e-7,
            std::f64::consts::PI,
            3.5,
            2.0 * std::f64::consts::PI,
            7.0,
        ];
        let mut worst = 0.0f64;
        for axis in axes {
            for angle in angles {
                let r = v(axis) * angle;
                let ours = rodrigues([r.x, r.y, r.z]);
                let theirs = Rotation3::from_scaled_axis(r).into_inner();
                let diff = max_abs(ours - theirs);
                worst = worst.max(diff);
                assert!(diff < 1e-14, "axis {axis:?} angle {angle}: {diff}");
                // A rotation: orthonormal with determinant 1.
                assert!(max_abs(ours.transpose() * ours - Matrix3::identity()) < 1e-14);
                assert!((ours.determinant() - 1.0).abs() < 1e-14);
            }
        }
        eprintln!("rodrigues vs nalgebra: max |Δ| = {worst:.2e}");
    }

    #[test]
    fn rodrigues_is_exact_at_zero_and_first_order_near_it() {
        assert_eq!(rodrigues([0.0; 3]), Matrix3::identity());
        // For θ = 1e-9, R = I + [r]× up to θ²/2 = 5e-19.
        let r = [1e-9, -2e-9, 0.5e-9];
        let expected = Matrix3::identity() + v(r).cross_matrix();
        assert!(max_abs(rodrigues(r) - expected) < 1e-17);
        // Quarter turn about Z takes +X to +Y, by hand.
        let quarter = rodrigues([0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        assert!((quarter * Vector3::x() - Vector3::y()).norm() < 1e-15);
    }

    #[test]
    fn joint_names_and_parents_equal_the_shared_kinematics_json() {
        let test = "joint_names_and_parents_equal_the_shared_kinematics_json";
        let Some(path) = shared(test, "samples/smplx/smplx_55_kinematics.json") else {
            return;
        };
        let text = std::fs::read_to_string(&path).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let joints = json["joints"].as_array().unwrap();
        assert_eq!(joints.len(), JOINT_COUNT);
        for (joint, entry) in joints.iter().enumerate() {
            let parent = PARENTS[joint].map_or(-1, |p| p as i64);
            assert_eq!(
                (
                    entry["index"].as_u64(),
                    entry["name"].as_str(),
                    entry["parent"].as_i64()
                ),
                (Some(joint as u64), Some(JOINT_NAMES[joint]), Some(parent)),
                "joint {joint}"
            );
        }
    }

    #[test]
    fn parents_precede_children_and_hands_start_at_their_index1() {
        for (joint, p) in PARENTS.iter().enumerate() {
            assert_eq!(p.is_none(), joint == PELVIS);
            assert!(p.is_none_or(|p| p < joint));
        }
        assert_eq!(JOINT_NAMES[HAND_START[Side::Left as usize]], "left_index1");
        assert_eq!(
            JOINT_NAMES[HAND_START[Side::Right as usize]],
            "right_index1"
        );
        assert_eq!(JOINT_NAMES[LEFT_ELBOW], "left_elbow");
        assert_eq!(JOINT_NAMES[JAW], "jaw");
    }

    #[test]
    fn synthetic_rest_joints_at_zero_betas_are_the_documented_proportions() {
        let rest = model().rest_joints(&[]);
        for (joint, position) in rest.iter().enumerate() {
            assert!(
                (position - v(synthetic_joint(joint))).norm() < 1e-15,
                "{}",
                JOINT_NAMES[joint]
            );
        }
        let length = |a: usize, b: usize| (rest[a] - rest[b]).norm();
        assert!((length(LEFT_SHOULDER, LEFT_ELBOW) - 0.27).abs() < 1e-3);
        assert!((length(LEFT_ELBOW, LEFT_WRIST) - 0.25).abs() < 1e-3);
        // Left is +X, the arms are level, and the hands mirror each other.
        assert!(rest[LEFT_WRIST].x > 0.6 && rest[RIGHT_WRIST].x < -0.6);
        assert_eq!(rest[LEFT_WRIST].y, rest[LEFT_SHOULDER].y);
        for k in 0..15 {
            let (l, r) = (rest[25 + k], rest[40 + k]);
            assert!((l.x + r.x).abs() < 1e-15 && l.y == r.y && l.z == r.z);
        }
        // The thumb reaches forward (+Z) of the index, the pinky sits behind.
        assert!(rest[39].z > rest[25].z && rest[31].z < rest[28].z);
    }

    #[test]
    fn shape_components_change_proportions_plausibly() {
        let model = model();
        assert_eq!((model.shape_dims(), model.expression_dims()), (300, 100));
        let base = model.rest_joints(&[]);
        let unit = |k: usize| {
            let mut betas = vec![0.0; 10];
            betas[k] = 1.0;
            model.rest_joints(&betas)
        };
        let height = |j: &SmplxJoints| j[HEAD].y - j[7].y;
        let arm = |j: &SmplxJoints| (j[LEFT_WRIST] - j[LEFT_SHOULDER]).norm();
        let shoulders = |j: &SmplxJoints| (j[LEFT_SHOULDER] - j[RIGHT_SHOULDER]).norm();
        // Stature: every length 4 % longer.
        let tall = unit(0);
        assert!((height(&tall) / height(&base) - 1.04).abs() < 1e-12);
        assert!((arm(&tall) / arm(&base) - 1.04).abs() < 1e-12);
        // Shoulder breadth: 2 × 1.2 cm wider, arms unchanged.
        assert!((shoulders(&unit(1)) - shoulders(&base) - 0.024).abs() < 1e-12);
        assert!((arm(&unit(1)) - arm(&base)).abs() < 1e-12);
        // Arm length: 2 cm longer (1 cm per segment).
        assert!((arm(&unit(2)) - arm(&base) - 0.02).abs() < 1e-12);
        // β beyond S are ignored; short β vectors are zero-padded.
        let mut long = vec![0.0; 500];
        long[0] = 1.0;
        long[450] = 9.0;
        assert_eq!(model.rest_joints(&long), tall);
        // Detail components move joints by millimetres only.
        let mut detail = vec![0.0; 300];
        detail[10..].fill(1.0);
        let moved = model.rest_joints(&detail);
        let max = (0..JOINT_COUNT)
            .map(|j| (moved[j] - base[j]).norm())
            .fold(0.0, f64::max);
        assert!(max > 1e-4 && max < 0.05, "{max}");
        // Expressions move the jaw and eyes only.
        let face = model.rest_joints_with_expression(&[], &[1.0; 100]);
        for joint in 0..JOINT_COUNT {
            let moved = (face[joint] - base[joint]).norm();
            assert_eq!(
                moved > 0.0,
                matches!(joint, JAW | LEFT_EYE | RIGHT_EYE),
                "{}",
                JOINT_NAMES[joint]
            );
        }
    }

    /// Left elbow bent 90° about −Y: the forearm, along +X, turns to +Z
    /// (forward); everything below the elbow turns rigidly about it.
    #[test]
    fn bending_the_left_elbow_moves_only_the_forearm_and_hand() {
        let model = model();
        let rest = model.rest_joints(&[]);
        let mut pose = [[0.0; 3]; JOINT_COUNT];
        pose[LEFT_ELBOW] = [0.0, -std::f64::consts::FRAC_PI_2, 0.0];
        let posed = model.joints(&rest, &pose, [0.0; 3]);
        // R_y(−90°) by hand: (x, y, z) → (−z, y, x).
        let turn = |d: Vector3<f64>| Vector3::new(-d.z, d.y, d.x);
        // Elbow (0.45, 0.44, −0.02), wrist (0.70, 0.44, −0.01): the forearm
        // (0.25, 0, 0.01) becomes (−0.01, 0, 0.25), so the wrist is at
        // (0.44, 0.44, 0.23).
        assert!((posed[LEFT_WRIST] - Vector3::new(0.44, 0.44, 0.23)).norm() < 1e-12);
        let elbow = rest[LEFT_ELBOW];
        for joint in 0..JOINT_COUNT {
            let below = joint == LEFT_WRIST || (25..=39).contains(&joint);
            let expected = if below {
                elbow + turn(rest[joint] - elbow)
            } else {
                rest[joint]
            };
            assert!(
                (posed[joint] - expected).norm() < 1e-12,
                "{}: {:?} vs {:?}",
                JOINT_NAMES[joint],
                posed[joint],
                expected
            );
        }
    }

    /// The global orientation turns the body about the rest pelvis (not the
    /// origin), and transl is added last.
    #[test]
    fn global_orient_turns_about_the_pelvis_and_transl_adds() {
        let model = model();
        let rest = model.rest_joints(&[]);
        let mut pose = [[0.0; 3]; JOINT_COUNT];
        pose[PELVIS] = [std::f64::consts::PI, 0.0, 0.0];
        let transl = [0.1, -0.2, 3.0];
        let posed = model.joints(&rest, &pose, transl);
        let pelvis = rest[PELVIS];
        for joint in 0..JOINT_COUNT {
            // R_x(π): (x, y, z) → (x, −y, −z), the camera frame of SHOW.
            let d = rest[joint] - pelvis;
            let expected = pelvis + Vector3::new(d.x, -d.y, -d.z) + v(transl);
            assert!(
                (posed[joint] - expected).norm() < 1e-12,
                "{}",
                JOINT_NAMES[joint]
            );
        }
        assert!(
            posed[HEAD].y < posed[PELVIS].y,
            "head below the pelvis: Y down"
        );
    }

    #[test]
    fn talkshow_layout_puts_global_and_jaw_at_joints_0_and_22() {
        let mut values: Vec<f64> = (0..FULL_POSE_DIM).map(|k| 1000.0 + k as f64).collect();
        values[9..12].copy_from_slice(&[1.0, 2.0, 3.0]); // global
        values[0..3].copy_from_slice(&[4.0, 5.0, 6.0]); // jaw
        let pose = full_pose_from_vector(&values, PoseLayout::TalkShow).unwrap();
        assert_eq!(pose[PELVIS], [1.0, 2.0, 3.0]);
        assert_eq!(pose[JAW], [4.0, 5.0, 6.0]);
        assert_eq!(pose[LEFT_EYE], [1003.0, 1004.0, 1005.0]);
        assert_eq!(pose[RIGHT_EYE], [1006.0, 1007.0, 1008.0]);
        assert_eq!(pose[1], [1012.0, 1013.0, 1014.0]); // body starts at 12
        assert_eq!(pose[RIGHT_WRIST], [1072.0, 1073.0, 1074.0]); // body ends at 75
        assert_eq!(pose[25], [1075.0, 1076.0, 1077.0]); // left hand at 75
        assert_eq!(pose[54], [1162.0, 1163.0, 1164.0]);
        // Every value lands once, and the inverse restores the vector.
        assert_eq!(
            full_pose_to_vector(&pose, PoseLayout::TalkShow).to_vec(),
            values
        );
        let smplx = full_pose_from_vector(&values, PoseLayout::SmplX).unwrap();
        assert_eq!(smplx[PELVIS], [4.0, 5.0, 6.0]);
        assert_eq!(smplx[JAW], [1066.0, 1067.0, 1068.0]);
        assert_eq!(
            full_pose_from_vector(&values[..99], PoseLayout::TalkShow)
                .unwrap_err()
                .to_string(),
            "pose vector has 99 values, expected 165 (55 joints × 3)"
        );
    }

    #[test]
    fn hand_pca_expands_to_mean_plus_component_rows() {
        let model = model();
        let entries = synthetic_model();
        let rows = |key: &str| match &entries.iter().find(|(n, _)| n == key).unwrap().1.data {
            ArrayData::F64(v) => v.clone(),
            _ => unreachable!(),
        };
        for (side, key) in [
            (Side::Left, "hands_componentsl"),
            (Side::Right, "hands_componentsr"),
        ] {
            let components = rows(key);
            let mean = *model.hands_mean(side);
            assert_eq!(
                model
                    .expand_hand_pca(side, &[0.0; 12], HandMean::Model)
                    .unwrap(),
                mean
            );
            assert_eq!(
                model.expand_hand_pca(side, &[], HandMean::Flat).unwrap(),
                [0.0; 45]
            );
            for k in 0..12 {
                let mut coefficients = [0.0; 12];
                coefficients[k] = 1.0;
                let with_mean = model
                    .expand_hand_pca(side, &coefficients, HandMean::Model)
                    .unwrap();
                let flat = model
                    .expand_hand_pca(side, &coefficients, HandMean::Flat)
                    .unwrap();
                for i in 0..45 {
                    assert_eq!(flat[i], components[45 * k + i]);
                    assert!((with_mean[i] - components[45 * k + i] - mean[i]).abs() < 1e-15);
                }
            }
            assert_eq!(
                model
                    .expand_hand_pca(side, &[0.0; 46], HandMean::Flat)
                    .unwrap_err()
                    .to_string(),
                format!("{side:?} hand: 46 PCA coefficients, but the model has 45 components")
            );
            // Orthonormal rows.
            for a in 0..45 {
                for b in 0..45 {
                    let dot: f64 = (0..45)
                        .map(|i| components[45 * a + i] * components[45 * b + i])
                        .sum();
                    assert!(
                        (dot - f64::from(u8::from(a == b))).abs() < 1e-13,
                        "{a}·{b} = {dot}"
                    );
                }
            }
        }
    }

    /// The mean hand curls the fingers towards the palm (−Y, palms down).
    #[test]
    fn hands_mean_curls_the_fingers_towards_the_palm() {
        let model = model();
        let rest = model.rest_joints(&[]);
        let mut pose = [[0.0; 3]; JOINT_COUNT];
        model.apply_hand_mean(&mut pose, HandMean::Model);
        let posed = model.joints(&rest, &pose, [0.0; 3]);
        for side in Side::BOTH {
            for finger in 0..4 {
                let tip = HAND_START[side as usize] + 3 * finger + 2;
                assert!(
                    posed[tip].y < rest[tip].y - 0.005,
                    "{} not curled",
                    JOINT_NAMES[tip]
                );
                assert!((posed[tip] - rest[tip]).norm() < 0.05);
            }
        }
        let mut flat = [[0.0; 3]; JOINT_COUNT];
        model.apply_hand_mean(&mut flat, HandMean::Flat);
        assert_eq!(flat, [[0.0; 3]; JOINT_COUNT]);
    }

    fn write_model(dir: &Path, entries: &[(String, Array)]) -> PathBuf {
        let path = dir.join("model.npz");
        let refs: Vec<(&str, &Array)> = entries.iter().map(|(n, a)| (n.as_str(), a)).collect();
        write_npz(&path, &refs, Compression::Stored).unwrap();
        path
    }

    #[test]
    fn loading_the_written_synthetic_model_gives_the_same_joints() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("SMPLX_SYNTHETIC.npz");
        write_synthetic_model(&path).unwrap();
        let loaded = SmplxModel::load(&path).unwrap();
        assert_eq!(loaded.vertex_count(), 235);
        let betas: Vec<f64> = (0..300).map(|k| (k as f64 * 0.37).sin()).collect();
        assert_eq!(loaded.rest_joints(&betas), model().rest_joints(&betas));
    }

    #[test]
    fn bad_model_files_name_the_file_and_key() {
        let dir = tempfile::tempdir().unwrap();
        let replace = |key: &str, array: Array| {
            let mut entries = synthetic_model();
            entries.iter_mut().find(|(n, _)| n == key).unwrap().1 = array;
            entries
        };
        let cases: Vec<(Vec<(String, Array)>, String)> = vec![
            (
                synthetic_model().into_iter().filter(|(n, _)| n != "J_regressor").collect(),
                "no entry \"J_regressor\" (entries: v_template, shapedirs, posedirs, weights, kintree_table, f, hands_componentsl, hands_componentsr, hands_meanl, hands_meanr)".into(),
            ),
            (
                replace("J_regressor", f64_array(vec![52, 235], vec![0.0; 52 * 235])),
                "J_regressor: expected shape (55, 235), found [52, 235]".into(),
            ),
            (
                replace("shapedirs", f64_array(vec![235, 2, 4], vec![0.0; 235 * 8])),
                "shapedirs: expected shape (235, 3, C), found [235, 2, 4]".into(),
            ),
            (
                replace("hands_meanr", Array { shape: vec![45], data: ArrayData::Bytes { width: 1, data: vec![b'x'; 45] } }),
                "hands_meanr: expected numbers, found dtype |S1".into(),
            ),
            (
                replace("v_template", {
                    let mut values = vec![0.0; 235 * 3];
                    values[7] = f64::NAN;
                    f64_array(vec![235, 3], values)
                }),
                "v_template: element 7 is NaN, not a finite number".into(),
            ),
            (
                replace("kintree_table", {
                    let mut tree: Vec<i64> = PARENTS.iter().map(|p| p.map_or(-1, |p| p as i64)).collect();
                    tree.extend(0..55);
                    tree[20] = 16;
                    Array { shape: vec![2, 55], data: ArrayData::I64(tree) }
                }),
                "kintree_table: joint left_wrist has parent 16, SMPL-X has 18 (left_elbow)".into(),
            ),
            (
                replace("kintree_table", Array { shape: vec![2, 55], data: ArrayData::I64(vec![0; 110]) }),
                "kintree_table: joint pelvis has parent 0, SMPL-X has none (-1 or 4294967295)".into(),
            ),
        ];
        for (entries, expected) in cases {
            let path = write_model(dir.path(), &entries);
            let error = SmplxModel::load(&path).unwrap_err().to_string();
            assert_eq!(error, format!("{}: {expected}", path.display()));
        }
        // A root parent of -1 (int32 files) is as good as 4294967295.
        let mut tree: Vec<i32> = PARENTS.iter().map(|p| p.map_or(-1, |p| p as i32)).collect();
        tree.extend(0..55);
        let path = write_model(
            dir.path(),
            &replace(
                "kintree_table",
                Array {
                    shape: vec![2, 55],
                    data: ArrayData::I32(tree),
                },
            ),
        );
        assert!(SmplxModel::load(&path).is_ok());
    }
}
