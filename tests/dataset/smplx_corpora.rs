//! The SMPL-X corpora (SHOW, Streamer, BEAT2) through the whole loader, on
//! the synthetic model: the real SHOW clip, and constructed takes whose
//! answer is known by hand.

use std::path::{Path, PathBuf};
use std::process::Command;

use gestadapt_dataset::features::encode;
use gestadapt_dataset::smplx::write_synthetic_model;
use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{read_npz, write_npz, Compression};
use gestadapt_formats::pickle;
use nalgebra::{Rotation3, Vector3};

use crate::common::{python_has, shared};

const SHOW_SAMPLE: &str = "samples/show/seth_demo_all.pkl";
const SHOW_ARRAYS: &str = "samples/show/seth_demo_all.arrays.npz";

fn model(dir: &Path) -> PathBuf {
    let path = dir.join("SMPLX_SYNTHETIC.npz");
    write_synthetic_model(&path).unwrap();
    path
}

fn spec_with_model(name_or_toml: &str, model: &Path) -> CorpusSpec {
    let mut spec = if name_or_toml.contains('\n') {
        CorpusSpec::from_toml(name_or_toml, "test spec").unwrap()
    } else {
        CorpusSpec::find(name_or_toml).unwrap()
    };
    spec.smplx.as_mut().unwrap().model = model.to_path_buf();
    spec
}

fn f64_array(shape: &[usize], values: Vec<f64>) -> Array {
    Array {
        shape: shape.to_vec(),
        data: ArrayData::F64(values),
    }
}

#[test]
fn show_pickle_arrays_equal_the_npz_copy_bit_for_bit() {
    let test = "show_pickle_arrays_equal_the_npz_copy";
    let (Some(pkl), Some(npz)) = (shared(test, SHOW_SAMPLE), shared(test, SHOW_ARRAYS)) else {
        return;
    };
    let value = pickle::load(&pkl).unwrap();
    let arrays = read_npz(&npz).unwrap();
    let mut compared = 0;
    for (name, array) in &arrays {
        if let Some(ours) = value.get(name).and_then(|v| v.as_array()) {
            assert_eq!(ours, array, "{name}");
            compared += 1;
        }
    }
    assert!(compared >= 14, "compared {compared} arrays");
    assert_eq!(
        value
            .get("global_orient")
            .unwrap()
            .as_array()
            .unwrap()
            .shape,
        [300, 1, 3]
    );
    assert!(matches!(
        value.get("losses_to_log"),
        Some(pickle::Value::Dict(_))
    ));
}

#[test]
fn show_sample_converts_to_150_frames_with_the_spine_up() {
    let Some(pkl) = shared("show_sample_converts", SHOW_SAMPLE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let spec = spec_with_model("show", &model(dir.path()));
    let take = load(&pkl, &spec, None).unwrap();
    assert_eq!((take.source_frames, take.frames.len()), (300, 150));
    for frame in take.recording_frames() {
        let f = encode(&frame).unwrap();
        // spine3→neck points up; the left wrist is on the subject's left.
        assert!(f[1] > 0.8, "spine3→neck {:?}", &f[0..3]);
        assert!(frame[6].x > 0.0 && frame[7].x < 0.0);
    }
}

/// Two frames: the rest pose, then only the left elbow (joint 18) bent −90°
/// about +Y. Known answer: the forearm, along +X at rest, turns to +Z
/// (forward), R_y(−90°)·x̂ = ẑ; the upper arm and everything above the elbow stay.
fn assert_elbow_answer(frames: &[gestadapt_dataset::features::Joints]) {
    let (rest, bent) = (&frames[0], &frames[1]);
    let forearm = |j: &gestadapt_dataset::features::Joints| (j[6] - j[4]).normalize();
    let expected = Rotation3::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2)
        * forearm(rest);
    assert!(
        (forearm(bent) - expected).norm() < 1e-6,
        "{} vs {expected}",
        forearm(bent)
    );
    assert!(forearm(bent).z > 0.99, "{}", forearm(bent));
    for j in [0, 1, 2, 3, 4, 5, 7] {
        assert!((rest[j] - bent[j]).norm() < 1e-6, "joint {j} moved");
    }
}

fn elbow_poses(layout_offset_of_elbow: usize) -> Vec<f64> {
    let mut poses = vec![0.0; 2 * 165];
    poses[165 + layout_offset_of_elbow + 1] = -std::f64::consts::FRAC_PI_2;
    poses
}

#[test]
fn beat2_npz_pose_in_smplx_order_gives_the_known_answer() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec_with_model("beat2", &model(dir.path()));
    let path = dir.path().join("2_scott_0_1_1.npz");
    let poses = f64_array(&[2, 165], elbow_poses(3 * 18));
    let trans = f64_array(&[2, 3], vec![0.1, 0.9, 0.2, 0.1, 0.9, 0.2]);
    let betas = f64_array(&[10], vec![0.0; 10]);
    // BEAT2 files carry their rate; 15 here keeps both frames.
    let rate = Array {
        shape: vec![],
        data: ArrayData::I64(vec![15]),
    };
    write_npz(
        &path,
        &[
            ("poses", &poses),
            ("trans", &trans),
            ("betas", &betas),
            ("mocap_frame_rate", &rate),
        ],
        Compression::Deflated,
    )
    .unwrap();
    let take = load(&path, &spec, None).unwrap();
    assert_eq!(
        take.frame_rate.source,
        gestadapt_dataset::resample::FpsSource::Header
    );
    assert_elbow_answer(&take.recording_frames());
}

#[test]
fn talkshow_order_puts_the_same_pose_at_other_offsets() {
    let dir = tempfile::tempdir().unwrap();
    let text = include_str!("../../loaders/beat2.toml")
        .replace("pose_layout = \"smplx\"", "pose_layout = \"talkshow\"");
    let spec = spec_with_model(&text, &model(dir.path()));
    let path = dir.path().join("talkshow.npz");
    // TalkSHOW order: jaw, leye, reye, then global and body: joint 18 at 9 + 3·18.
    let poses = f64_array(&[2, 165], elbow_poses(9 + 3 * 18));
    let betas = f64_array(&[1, 10], vec![0.0; 10]);
    write_npz(
        &path,
        &[("poses", &poses), ("betas", &betas)],
        Compression::Stored,
    )
    .unwrap();
    assert_elbow_answer(&load(&path, &spec, Some(15.0)).unwrap().recording_frames());
}

/// Writes a SHOW-style pickle with numpy: `frames` frames, camera frame
/// (global_orient π about X), the left elbow's Y angle `elbow(t)` radians at
/// time t, `hand_width` hand values (12 PCA or 45 axis-angle).
fn write_show_pickle(path: &Path, frames: usize, fps: f64, elbow: &str, hand_width: usize) -> bool {
    let script = format!(
        r#"
import pickle, numpy as np, sys
T = {frames}
t = np.arange(T) / {fps}
body = np.zeros((T, 63))
body[:, 3 * 17 + 1] = {elbow}
d = dict(global_orient=np.tile([np.pi, 0, 0], (T, 1)).reshape(T, 1, 3), body_pose_axis=body,
         jaw_pose=np.zeros((T, 3)), leye_pose=np.zeros((T, 3)), reye_pose=np.zeros((T, 3)),
         left_hand_pose=np.zeros((T, {hand_width}), np.float32), right_hand_pose=np.zeros((T, {hand_width}), np.float32),
         betas=np.zeros((1, 300), np.float32), transl=np.zeros((T, 3), np.float32), speaker_name='test')
pickle.dump([d], open(sys.argv[1], 'wb'), protocol=2)
"#
    );
    Command::new("python3")
        .args(["-c", &script])
        .arg(path)
        .status()
        .is_ok_and(|s| s.success())
}

#[test]
fn show_camera_frame_pickle_gives_the_known_answer() {
    let test = "show_camera_frame_pickle";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let spec = spec_with_model("show", &model(dir.path()));
    let path = dir.path().join("clip.pkl");
    assert!(write_show_pickle(
        &path,
        2,
        30.0,
        "np.array([0.0, -np.pi / 2])",
        12
    ));
    // ÷2 keeps only frame 0; at --fps 15 both frames are kept.
    let take = load(&path, &spec, Some(15.0)).unwrap();
    assert_elbow_answer(&take.recording_frames());
}

/// Streamer is 25 fps: its 15 Hz frames slerp joint rotations. An elbow
/// turning at a constant rate about one axis must then equal the same motion
/// sampled at 15 fps.
#[test]
fn streamer_25_fps_interpolates_rotations() {
    let test = "streamer_25_fps_interpolates_rotations";
    if !python_has(test, &["numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let spec = spec_with_model("streamer", &model(dir.path()));
    let (at25, at15) = (dir.path().join("a.pkl"), dir.path().join("b.pkl"));
    assert!(write_show_pickle(&at25, 26, 25.0, "-1.2 * t", 45));
    assert!(write_show_pickle(&at15, 16, 15.0, "-1.2 * t", 45));
    let resampled = load(&at25, &spec, None).unwrap();
    let native = load(&at15, &spec, Some(15.0)).unwrap();
    assert_eq!(resampled.frame_rate.effective, 25.0);
    assert_eq!((resampled.frames.len(), native.frames.len()), (16, 16));
    let worst = resampled
        .frames
        .iter()
        .zip(&native.frames)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(p, q)| (p - q).norm()))
        .fold(0.0, f64::max);
    assert!(worst < 1e-9, "max difference {worst} m");
}

#[test]
fn hostile_pickles_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let spec = spec_with_model("show", &model(dir.path()));
    // `os.system('touch …')` via __reduce__, protocol 2: an opaque value, never run.
    let marker = dir.path().join("pwned");
    let mut evil = b"\x80\x02cposix\nsystem\nq\x00X".to_vec();
    let command = format!("touch {}", marker.display());
    evil.extend((command.len() as u32).to_le_bytes());
    evil.extend(command.as_bytes());
    evil.extend(b"q\x01\x85q\x02Rq\x03.");
    let path = dir.path().join("evil.pkl");
    std::fs::write(&path, &evil).unwrap();
    let err = load(&path, &spec, None).unwrap_err().to_string();
    assert!(
        err.contains("evil.pkl: the pickle holds no dict of SMPL-X parameters"),
        "{err}"
    );
    assert!(!marker.exists());
    // Truncated: an error naming the file and the byte.
    std::fs::write(&path, &evil[..evil.len() / 2]).unwrap();
    let err = load(&path, &spec, None).unwrap_err().to_string();
    assert!(
        err.starts_with(&format!("{}: byte ", path.display())),
        "{err}"
    );
}

#[test]
fn inspect_tells_the_smplx_corpora_apart_without_a_model() {
    let test = "inspect_tells_the_smplx_corpora_apart";
    let dir = tempfile::tempdir().unwrap();
    // BEAT2: an npz with `poses`; no --corpus and no model needed.
    let beat2 = dir.path().join("1_wayne_0_1_1.npz");
    let poses = f64_array(&[4, 165], vec![0.0; 4 * 165]);
    let betas = f64_array(&[10], vec![0.0; 10]);
    write_npz(
        &beat2,
        &[("poses", &poses), ("betas", &betas)],
        Compression::Stored,
    )
    .unwrap();
    let report = gestadapt_dataset::inspect::inspect(&beat2, None, None).unwrap();
    assert_eq!(
        (
            report.corpus.as_str(),
            report.corpus_guessed,
            report.frames,
            report.frames_15hz
        ),
        ("beat2", true, 4, 2)
    );
    if let Some(pkl) = shared(test, SHOW_SAMPLE) {
        let report = gestadapt_dataset::inspect::inspect(&pkl, None, None).unwrap();
        assert_eq!(
            (report.corpus.as_str(), report.frames, report.frames_15hz),
            ("show", 300, 150)
        );
    }
    if !python_has(test, &["numpy"]) {
        return;
    }
    let streamer = dir.path().join("000_010.pkl");
    assert!(write_show_pickle(&streamer, 50, 25.0, "0.0 * t", 45));
    let report = gestadapt_dataset::inspect::inspect(&streamer, None, None).unwrap();
    assert_eq!(
        (report.corpus.as_str(), report.frames, report.frames_15hz),
        ("streamer", 50, 30)
    );
    // Read as SHOW on purpose, the hand width is flagged.
    let show = CorpusSpec::find("show").unwrap();
    let report = gestadapt_dataset::inspect::inspect(&streamer, Some(&show), None).unwrap();
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("hands have 45 values per frame, corpus `show` ships 12")),
        "{:?}",
        report.warnings
    );
    // A hand width neither corpus ships: both open it, neither agrees, so
    // the first in built-in order (SHOW) is guessed and the width flagged.
    let odd = dir.path().join("odd_hands.pkl");
    assert!(write_show_pickle(&odd, 20, 30.0, "0.0 * t", 6));
    let report = gestadapt_dataset::inspect::inspect(&odd, None, None).unwrap();
    assert_eq!(
        (report.corpus.as_str(), report.corpus_guessed),
        ("show", true)
    );
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.contains("hands have 6 values per frame, corpus `show` ships 12")),
        "{:?}",
        report.warnings
    );
}
