//! SMPL-X forward kinematics against `scripts/smplx_lbs_oracle.py`, a NumPy
//! port of the joint part of the smplx package's `lbs` (shape blend, joint
//! regression, Rodrigues, the kinematic chain), on the synthetic model: seeded random
//! poses beyond π, and the real SHOW clip's 300 frames.

use std::path::Path;
use std::process::Command;

use gestadapt_dataset::rng::SplitMix64;
use gestadapt_dataset::skeleton::Side;
use gestadapt_dataset::smplx::{
    synthetic_model, write_synthetic_model, FullPose, HandMean, PoseParts, SmplxJoints, SmplxModel,
    HEAD, JOINT_COUNT, PELVIS,
};
use gestadapt_formats::array::Array;
use gestadapt_formats::npz::{read_npy_file, write_npy_file, NpzReader};
use gestadapt_testkit::{python_has, root, shared};

use crate::common::f64_array;

fn model() -> SmplxModel {
    SmplxModel::from_entries(Path::new("synthetic"), &synthetic_model()).unwrap()
}

/// Runs the NumPy oracle; returns its (T, 55, 3) joints.
fn oracle(
    dir: &Path,
    model: &Path,
    poses: &[FullPose],
    betas: &[f64],
    extra: &[(&str, Array)],
    eps: f64,
) -> Vec<f64> {
    let poses_path = dir.join("poses.npy");
    let flat: Vec<f64> = poses.iter().flatten().flatten().copied().collect();
    write_npy_file(
        &poses_path,
        &f64_array(vec![poses.len(), JOINT_COUNT, 3], flat),
    )
    .unwrap();
    let betas_path = dir.join("betas.npy");
    write_npy_file(&betas_path, &f64_array(vec![betas.len()], betas.to_vec())).unwrap();
    let out = dir.join("joints.npy");
    let script = root().join("scripts/smplx_lbs_oracle.py");
    let mut command = Command::new("python3");
    command
        .arg(&script)
        .arg("--model")
        .arg(model)
        .arg("--poses")
        .arg(&poses_path)
        .arg("--betas")
        .arg(&betas_path)
        .arg("--rodrigues-eps")
        .arg(eps.to_string())
        .arg("--out")
        .arg(&out);
    for (flag, array) in extra {
        let path = dir.join(format!("{flag}.npy"));
        write_npy_file(&path, array).unwrap();
        command.arg(format!("--{flag}")).arg(&path);
    }
    let output = command.output().expect("python3 runs");
    assert!(
        output.status.success(),
        "oracle failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let joints = read_npy_file(&out).unwrap();
    assert_eq!(joints.shape, [poses.len(), JOINT_COUNT, 3]);
    joints.to_f64().unwrap()
}

fn max_difference(ours: &[SmplxJoints], theirs: &[f64]) -> f64 {
    ours.iter()
        .flatten()
        .flat_map(|p| p.iter().copied())
        .zip(theirs)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

/// Seeded random poses (angles up to 4 rad, beyond π), betas and
/// translations against the oracle, with exact Rodrigues (eps 0).
/// Both sides are f64; the chain is 8 joints deep at most, so rounding
/// stays near 1e-15 m; we allow 1e-12.
#[test]
fn seeded_random_poses_match_the_numpy_oracle() {
    let test = "seeded_random_poses_match_the_numpy_oracle";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let model_path = dir.path().join("model.npz");
    write_synthetic_model(&model_path).unwrap();
    let model = model();
    let mut random = SplitMix64::from_state(7);
    let poses: Vec<FullPose> = (0..40)
        .map(|_| [[0.0; 3]; JOINT_COUNT].map(|_| [0.0; 3].map(|_| 2.3 * random.range(-1.0, 1.0))))
        .collect();
    let betas: Vec<f64> = (0..300).map(|_| 2.0 * random.range(-1.0, 1.0)).collect();
    let transl: Vec<f64> = (0..3 * poses.len())
        .map(|_| random.range(-1.0, 1.0))
        .collect();
    let theirs = oracle(
        dir.path(),
        &model_path,
        &poses,
        &betas,
        &[("transl", f64_array(vec![poses.len(), 3], transl.clone()))],
        0.0,
    );
    let rest = model.rest_joints(&betas);
    let ours: Vec<SmplxJoints> = poses
        .iter()
        .enumerate()
        .map(|(t, pose)| {
            model.joints(
                &rest,
                pose,
                [transl[3 * t], transl[3 * t + 1], transl[3 * t + 2]],
            )
        })
        .collect();
    let worst = max_difference(&ours, &theirs);
    eprintln!(
        "{test}: max |Δ| = {worst:.3e} m over {} frames",
        poses.len()
    );
    assert!(worst < 1e-12, "{worst}");
}

/// All 300 frames of the real SHOW clip on the synthetic model: 300
/// betas, per-frame expression, 12-D PCA hands with the mean
/// (flat_hand_mean=False), transl. With exact Rodrigues the two f64
/// computations differ by rounding only (held to 1e-12 m); with smplx's
/// 1e-8 epsilon each rotation is off by up to ~1.7e-8 rad, so on ~1 m
/// lever arms and 8-joint chains the difference stays below 1e-7 m —
/// both well inside the 1e-5 m asked for.
#[test]
fn show_sample_matches_the_numpy_oracle() {
    let test = "show_sample_matches_the_numpy_oracle";
    let Some(sample) = shared(test, "samples/show/seth_demo_all.arrays.npz") else {
        return;
    };
    if !python_has(test, &["numpy"]) {
        return;
    }
    let mut reader = NpzReader::open(&sample).unwrap();
    let mut read = |key: &str| reader.read(key).unwrap().to_f64().unwrap();
    let (global, body, jaw, leye, reye) = (
        read("global_orient"),
        read("body_pose_axis"),
        read("jaw_pose"),
        read("leye_pose"),
        read("reye_pose"),
    );
    let (left, right, betas, expression, transl) = (
        read("left_hand_pose"),
        read("right_hand_pose"),
        read("betas"),
        read("expression"),
        read("transl"),
    );
    let frames = jaw.len() / 3;
    assert_eq!(frames, 300);
    let model = model();
    let triple = |v: &[f64], t: usize| [v[3 * t], v[3 * t + 1], v[3 * t + 2]];
    let poses: Vec<FullPose> = (0..frames)
        .map(|t| {
            PoseParts {
                global_orient: triple(&global, t),
                body: body[63 * t..63 * (t + 1)].try_into().unwrap(),
                jaw: triple(&jaw, t),
                leye: triple(&leye, t),
                reye: triple(&reye, t),
                left_hand: model
                    .expand_hand_pca(Side::Left, &left[12 * t..12 * (t + 1)], HandMean::Model)
                    .unwrap(),
                right_hand: model
                    .expand_hand_pca(Side::Right, &right[12 * t..12 * (t + 1)], HandMean::Model)
                    .unwrap(),
            }
            .to_full_pose()
        })
        .collect();
    let betas = &betas[..model.shape_dims()];
    let ours: Vec<SmplxJoints> = (0..frames)
        .map(|t| {
            let rest =
                model.rest_joints_with_expression(betas, &expression[100 * t..100 * (t + 1)]);
            model.joints(&rest, &poses[t], triple(&transl, t))
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    let model_path = dir.path().join("model.npz");
    write_synthetic_model(&model_path).unwrap();
    let extra = [
        (
            "expression",
            f64_array(vec![frames, 100], expression.clone()),
        ),
        ("transl", f64_array(vec![frames, 3], transl.clone())),
    ];
    let exact = max_difference(
        &ours,
        &oracle(dir.path(), &model_path, &poses, betas, &extra, 0.0),
    );
    let smplx_eps = max_difference(
        &ours,
        &oracle(dir.path(), &model_path, &poses, betas, &extra, 1e-8),
    );
    eprintln!("{test}: max |Δ| = {exact:.3e} m (exact Rodrigues), {smplx_eps:.3e} m (smplx's 1e-8 epsilon)");
    assert!(exact < 1e-12, "{exact}");
    assert!(smplx_eps < 1e-7, "{smplx_eps}");
    // SHOW fits in the camera frame: the head is below the pelvis (Y down)
    // and the body faces −Z.
    for joints in &ours {
        assert!(joints[HEAD].y < joints[PELVIS].y);
    }
}
