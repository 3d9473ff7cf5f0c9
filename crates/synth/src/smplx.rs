//! Synthetic SMPL-X parameter corpora in their native release layouts:
//! SHOW (TalkSHOW), Streamer (GestureHYDRA) and BEAT2, plus a TED-Expressive
//! export (keypoints from the synthetic SMPL-X model), driven by the same
//! speech plan and gesture track as the BVH corpora ([`super::gesture`]).
//! Everything is a pure function of [`SynthConfig`].
//!
//! ```text
//! show/oliver/<video>/train/<clip>/<clip>.{pkl,wav}            30 fps, ≤10 s; 22,050 Hz stereo PCM16
//! streamer/train/gestures/000/<md5>/<start>_<end>.pkl          25 fps, 10 s
//! streamer/train/anon_audios/000/<md5>/<start>_<end>.wav       22,050 Hz mono float32
//! beat2/beat_english_v2.0.0/smplxflame_30/2_scott_0_1_1.npz    30 fps (mocap_frame_rate), model/gender as <U9/<U7
//! beat2/beat_english_v2.0.0/wave16k/2_scott_0_1_1.wav          16 kHz mono PCM16
//! beat2/beat_english_v2.0.0/train_test_split.csv                `id,type` per take
//! ted_expressive/train/<vid>/0000.npz                          25 fps, audio_raw 16 kHz inside
//! ted_expressive/index.csv
//! ```
//!
//! The TED clips' 38 body and hand keypoints are the synthetic model's FK
//! joints (betas per clip) in the camera frame (Y down, facing −Z, not
//! root-centred); the 5 face points are invented offsets in the head's
//! frame. The second TED clip has 8 all-zero (undetected) frames in its
//! middle, so it loads as two segments. `audio_raw` is not rounded to
//! float16 as the real LMDB's is.
//!
//! The anatomical [`Pose`] becomes SMPL-X local joint rotations with the same
//! conventions as the BVH skeletons (the synthetic model's rest pose is a
//! T-pose, Y up, facing +Z, left at +X, with world-aligned joint frames):
//! spine1–3 share lean and twist, neck and head the nod, the gleno-humeral
//! `left/right_shoulder` (16/17) carry the arm (collars 13/14 stay at zero),
//! elbows, wrists and finger phalanges follow. SHOW stores its hands as 12
//! PCA coefficients: the least-squares fit (the rows are orthonormal, so a
//! projection) of `pose − hands_mean` onto the synthetic model's first 12
//! components. SHOW and Streamer are in the camera frame (`global_orient`
//! π about X, or Streamer's "front" orientation); BEAT2 in the body frame.

use std::path::Path;

use nalgebra::{Matrix3, Rotation3, Vector3};

use crate::config::SynthConfig;
use crate::error::SynthError;
use crate::gesture::{self, GestureTrack, Pose, Side, SpeechPlan};
use crate::output::{create_dir, interleave};
use crate::report::{SynthCorpus, SynthTake};
use gestadapt_dataset::rng::SplitMix64;
use gestadapt_dataset::smplx::{
    rodrigues, FullPose, SmplxJoints, SmplxModel, HAND_POSE_DIM, HAND_START, HEAD, JOINT_COUNT,
    LEFT_ELBOW, LEFT_SHOULDER, LEFT_WRIST, NECK, RIGHT_ELBOW, RIGHT_SHOULDER, RIGHT_WRIST,
};
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{write_npz, Compression};
use gestadapt_formats::pickle::{self, Value};
use gestadapt_formats::wav::{self, SampleFormat};

/// Number of PCA coefficients per hand in SHOW.
pub const SHOW_HAND_PCA: usize = 12;

const SPINE: [usize; 3] = [3, 6, 9];

fn side_sign(side: Side) -> f64 {
    match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    }
}

fn rx(deg: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::x_axis(), deg.to_radians())
}
fn ry(deg: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::y_axis(), deg.to_radians())
}
fn rz(deg: f64) -> Rotation3<f64> {
    Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians())
}

fn aa(r: Rotation3<f64>) -> [f64; 3] {
    r.scaled_axis().into()
}

/// The SMPL-X local rotations (axis-angle) of `pose`, global orientation
/// zero, hands fully posed (no `hands_mean` removed).
pub fn pose_to_smplx(pose: &Pose) -> FullPose {
    let mut out = [[0.0; 3]; JOINT_COUNT];
    for j in SPINE {
        out[j] = aa(ry(pose.torso_twist / 3.0) * rx(pose.torso_lean / 3.0));
    }
    out[NECK] = aa(rx(0.4 * pose.head_nod));
    out[HEAD] = aa(rx(0.6 * pose.head_nod));
    for (side, shoulder, elbow, wrist) in [
        (Side::Left, LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST),
        (Side::Right, RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST),
    ] {
        let arm = pose.arm(side);
        let s = side_sign(side);
        // Lower from the T-pose in the frontal plane, then swing forward.
        out[shoulder] = aa(rx(-arm.shoulder_flexion) * rz(-s * (90.0 - arm.shoulder_abduction)));
        out[elbow] = aa(ry(-s * arm.elbow_flexion));
        out[wrist] = aa(rz(-s * arm.wrist_flexion) * ry(-s * arm.wrist_deviation));
        let hand = HAND_START[side as usize];
        // index, middle, pinky, ring: three phalanges each; then the thumb.
        for k in 0..12 {
            out[hand + k] = aa(rz(-s * arm.finger_curl));
        }
        let c = arm.finger_curl;
        for k in 12..15 {
            out[hand + k] = aa(rz(-s * 0.4 * c) * ry(-s * 0.3 * c));
        }
    }
    out
}

/// One hand's 45 values from a full pose.
fn hand45(full: &FullPose, side: Side) -> [f64; HAND_POSE_DIM] {
    let start = HAND_START[side as usize];
    std::array::from_fn(|i| full[start + i / 3][i % 3])
}

/// The synthetic model's hand PCA rows and means, per side.
struct HandBasis {
    components: [Vec<f64>; 2],
    mean: [Vec<f64>; 2],
}

impl HandBasis {
    fn synthetic() -> HandBasis {
        let entries = gestadapt_dataset::smplx::synthetic_model();
        let get = |name: &str| -> Vec<f64> {
            entries
                .iter()
                .find(|(n, _)| n == name)
                .and_then(|(_, a)| a.to_f64())
                .expect("the synthetic model has its hand arrays")
        };
        HandBasis {
            components: [get("hands_componentsl"), get("hands_componentsr")],
            mean: [get("hands_meanl"), get("hands_meanr")],
        }
    }

    /// Least-squares PCA coefficients of `hand` (the rows are orthonormal).
    fn coefficients(&self, side: Side, hand: &[f64; HAND_POSE_DIM]) -> [f64; SHOW_HAND_PCA] {
        let (rows, mean) = (&self.components[side as usize], &self.mean[side as usize]);
        std::array::from_fn(|k| {
            (0..HAND_POSE_DIM)
                .map(|i| rows[k * HAND_POSE_DIM + i] * (hand[i] - mean[i]))
                .sum()
        })
    }
}

fn io_other(path: &Path, message: String) -> SynthError {
    SynthError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(message),
    }
}

fn f32_array(shape: Vec<usize>, values: impl IntoIterator<Item = f64>) -> Array {
    Array {
        shape,
        data: ArrayData::F32(values.into_iter().map(|v| v as f32).collect()),
    }
}

fn f64_array(shape: Vec<usize>, values: Vec<f64>) -> Array {
    Array {
        shape,
        data: ArrayData::F64(values),
    }
}

/// A clip's poses at `fps`, its speech audio at `rate_hz` and its plan.
fn clip(duration_s: f64, fps: f64, rate_hz: u32, seed: u64) -> (Vec<Pose>, Vec<f32>, f64) {
    let frames = (duration_s * fps).round() as usize;
    let mut rng = SplitMix64::new(seed);
    let plan = SpeechPlan::new(frames as f64 / fps, &mut rng);
    let track = GestureTrack::new(&plan, &mut rng);
    let poses = (0..frames).map(|i| track.pose(i as f64 / fps)).collect();
    let audio = gesture::speech_audio(&plan, rate_hz, &mut rng);
    (poses, audio, plan.voiced_share())
}

/// A slow sway of the subject (metres), the same in every frame layout.
fn sway(t: f64, phase: f64) -> [f64; 3] {
    [
        0.02 * (0.31 * t + phase).sin(),
        0.005 * (0.7 * t + 2.0 * phase).sin(),
        0.015 * (0.23 * t + 3.0 * phase).cos(),
    ]
}

/// Deterministic 300 betas: the first 10 near ±1, the rest small.
fn betas(rng: &mut SplitMix64, count: usize) -> Vec<f64> {
    (0..count)
        .map(|k| {
            let scale = if k < 10 { 0.8 } else { 0.05 };
            rng.range(-scale, scale)
        })
        .collect()
}

fn hex32(rng: &mut SplitMix64) -> String {
    format!("{:016x}{:016x}", rng.next_u64(), rng.next_u64())
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Hands {
    Pca12,
    AxisAngle45,
}

/// How one SHOW or Streamer clip is stored.
struct PickleClip<'a> {
    fps: f64,
    /// The camera-frame orientation of the body, every frame.
    global_orient: [f64; 3],
    /// Mean camera-frame translation, metres.
    transl0: [f64; 3],
    betas: &'a [f64],
    hands: Hands,
    speaker: &'a str,
    expression_dims: usize,
    /// Phase of the sway and jaw motion.
    phase: f64,
}

/// The SHOW/Streamer pickle dict of `poses` in the camera frame.
fn separate_pickle(poses: &[Pose], clip: &PickleClip, basis: &HandBasis) -> Value {
    let PickleClip {
        fps,
        global_orient,
        transl0,
        betas,
        hands,
        speaker,
        expression_dims,
        phase,
    } = *clip;
    let t = poses.len();
    let full: Vec<FullPose> = poses.iter().map(pose_to_smplx).collect();
    let global = Rotation3::from_scaled_axis(Vector3::from(global_orient));
    let mut body = Vec::with_capacity(63 * t);
    let (mut go, mut jaw, mut transl) = (Vec::new(), Vec::new(), Vec::new());
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for (i, f) in full.iter().enumerate() {
        let time = i as f64 / fps;
        go.extend(global_orient);
        body.extend(f[1..22].iter().flatten());
        // The jaw opens a little now and then.
        jaw.extend([0.05 * (1.0 + (7.0 * time + phase).sin()), 0.0, 0.0]);
        // The sway is in the body frame; the camera sees it rotated.
        let s = global * Vector3::from(sway(time, phase));
        transl.extend([transl0[0] + s.x, transl0[1] + s.y, transl0[2] + s.z]);
        for (side, out) in [(Side::Left, &mut left), (Side::Right, &mut right)] {
            let h = hand45(f, side);
            match hands {
                Hands::Pca12 => out.extend(basis.coefficients(side, &h)),
                Hands::AxisAngle45 => out.extend(h),
            }
        }
    }
    let hand_width = match hands {
        Hands::Pca12 => SHOW_HAND_PCA,
        Hands::AxisAngle45 => HAND_POSE_DIM,
    };
    let key = |k: &str| Value::Str(k.into());
    let arr = |a: Array| Value::Array(a);
    Value::Dict(vec![
        (key("global_orient"), arr(f32_array(vec![t, 1, 3], go))),
        (key("body_pose_axis"), arr(f32_array(vec![t, 63], body))),
        (key("jaw_pose"), arr(f32_array(vec![t, 3], jaw))),
        (
            key("leye_pose"),
            arr(f32_array(vec![t, 3], vec![0.0; 3 * t])),
        ),
        (
            key("reye_pose"),
            arr(f32_array(vec![t, 3], vec![0.0; 3 * t])),
        ),
        (
            key("left_hand_pose"),
            arr(f32_array(vec![t, hand_width], left)),
        ),
        (
            key("right_hand_pose"),
            arr(f32_array(vec![t, hand_width], right)),
        ),
        (
            key("betas"),
            arr(f32_array(vec![1, betas.len()], betas.iter().copied())),
        ),
        (
            key("expression"),
            arr(f32_array(
                vec![t, expression_dims],
                vec![0.0; expression_dims * t],
            )),
        ),
        (key("transl"), arr(f32_array(vec![t, 3], transl))),
        (key("speaker_name"), Value::Str(speaker.into())),
    ])
}

fn write_pickle(path: &Path, value: &Value) -> Result<(), SynthError> {
    create_dir(path.parent().expect("a file has a directory"))?;
    pickle::write(path, value).map_err(|e| io_other(path, e.to_string()))
}

fn write_audio(
    path: &Path,
    rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    mono: &[f32],
) -> Result<(), SynthError> {
    create_dir(path.parent().expect("a file has a directory"))?;
    wav::write_wav(
        path,
        rate_hz,
        channels,
        format,
        &interleave(mono, channels),
        None,
    )?;
    Ok(())
}

/// Seconds per clip and the number of clips for a share of the budget.
fn clips(budget_s: f64, clip_s: f64) -> (usize, f64) {
    let n = (budget_s / clip_s).ceil().max(1.0) as usize;
    (n, (budget_s / n as f64).min(clip_s))
}

/// The TED-Expressive face points (nose, right eye, left eye, right ear,
/// left ear) in the head's frame relative to the head joint, metres (body
/// frame: Y up, facing +Z, left at +X). Invented.
const FACE_OFFSETS: [[f64; 3]; 5] = [
    [0.0, 0.03, 0.11],
    [-0.032, 0.055, 0.085],
    [0.032, 0.055, 0.085],
    [-0.075, 0.02, 0.0],
    [0.075, 0.02, 0.0],
];

/// The 43 TED-Expressive keypoints of one frame: FK joints of the synthetic
/// model for the unified 38 (by name), face points from the head's frame.
fn ted_keypoints(
    model: &SmplxModel,
    rest: &SmplxJoints,
    pose: &FullPose,
    transl: [f64; 3],
) -> [[f64; 3]; 43] {
    let joints = model.joints(rest, pose, transl);
    let mut out = [[0.0; 3]; 43];
    for (k, name) in gestadapt_dataset::skeleton::JOINT_NAMES.iter().enumerate() {
        let j = gestadapt_dataset::smplx::JOINT_NAMES
            .iter()
            .position(|n| n == name)
            .expect("the unified joints are SMPL-X joints");
        out[k] = joints[j].into();
    }
    let mut head = Matrix3::identity();
    for j in [0, 3, 6, 9, NECK, HEAD] {
        head *= rodrigues(pose[j]);
    }
    for (k, offset) in FACE_OFFSETS.iter().enumerate() {
        out[38 + k] = (joints[HEAD] + head * Vector3::from(*offset)).into();
    }
    out
}

fn bytes_scalar(s: &str) -> Array {
    Array {
        shape: vec![],
        data: ArrayData::Bytes {
            width: s.len(),
            data: s.as_bytes().to_vec(),
        },
    }
}

fn scalar<T>(data: impl FnOnce(Vec<T>) -> ArrayData, v: T) -> Array {
    Array {
        shape: vec![],
        data: data(vec![v]),
    }
}

/// Writes the TED-Expressive export (schemas/ted-export.json) under `root`:
/// `train/<vid>/0000.npz` per clip and `index.csv`. The second clip has a
/// run of all-zero (undetected) frames in its middle.
fn write_ted(
    root: &Path,
    budget_s: f64,
    seed: impl Fn(u64) -> u64,
) -> Result<Vec<SynthTake>, SynthError> {
    let model_entries = gestadapt_dataset::smplx::synthetic_model();
    let model = SmplxModel::from_entries(Path::new("synthetic SMPL-X model"), &model_entries)
        .expect("the synthetic model builds");
    let fps = 25.0;
    let (n, clip_s) = clips(budget_s, 10.0);
    let n = n.max(2);
    let clip_s = clip_s.min(budget_s / 2.0).max(4.0);
    let mut names = SplitMix64::new(seed(500));
    let mut takes = Vec::new();
    let mut index = String::from(
        "split,vid,clip_index,path,frames,framerate,start_time,end_time,audio_samples\n",
    );
    for k in 0..n {
        let (poses, audio, _) = clip(clip_s, fps, 16_000, seed(50 + k as u64));
        const ALPHABET: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_";
        let vid: String = (0..11)
            .map(|_| ALPHABET[(names.next_u64() % 64) as usize] as char)
            .collect();
        let mut shape_rng = SplitMix64::new(seed(510 + k as u64));
        let rest = model.rest_joints(&betas(&mut shape_rng, 10));
        let t = poses.len();
        // The gap: frames [t/2, t/2 + 8) undetected, in the second clip.
        let gap = (k == 1).then_some(t / 2..t / 2 + 8);
        let mut values = Vec::with_capacity(129 * t);
        for (i, p) in poses.iter().enumerate() {
            if gap.as_ref().is_some_and(|g| g.contains(&i)) {
                values.extend([0.0; 129]);
                continue;
            }
            let mut full = pose_to_smplx(p);
            // Camera frame: the body turned π about X (Y down, facing −Z).
            full[0] = [std::f64::consts::PI, 0.0, 0.0];
            let time = i as f64 / fps;
            let s = sway(time, k as f64);
            let transl = [0.05 + s[0], 0.15 - s[1], 2.8 - s[2]];
            values.extend(ted_keypoints(&model, &rest, &full, transl).iter().flatten());
        }
        let start_frame = 250 + 400 * k as i64;
        let start_time = start_frame as f64 / fps;
        let end_time = start_time + t as f64 / fps;
        let rel = format!("train/{vid}/0000.npz");
        let path = root.join(&rel);
        create_dir(path.parent().expect("a file has a directory"))?;
        let skeletons = f32_array(vec![t, 43, 3], values);
        let audio_raw = Array {
            shape: vec![audio.len()],
            data: ArrayData::F32(audio.clone()),
        };
        let entries: Vec<(&str, Array)> = vec![
            ("schema", bytes_scalar("gestadapt.ted-export/1")),
            ("skeletons_3d", skeletons),
            ("framerate", scalar(ArrayData::F64, fps)),
            ("audio_raw", audio_raw),
            ("audio_rate", scalar(ArrayData::I32, 16_000)),
            ("vid", bytes_scalar(&vid)),
            ("clip_index", scalar(ArrayData::I32, 0)),
            ("start_time", scalar(ArrayData::F64, start_time)),
            ("end_time", scalar(ArrayData::F64, end_time)),
            ("start_frame_no", scalar(ArrayData::I64, start_frame)),
            (
                "end_frame_no",
                scalar(ArrayData::I64, start_frame + t as i64),
            ),
            ("split", bytes_scalar("train")),
        ];
        let refs: Vec<(&str, &Array)> = entries.iter().map(|(n, a)| (*n, a)).collect();
        write_npz(&path, &refs, Compression::Stored).map_err(|e| io_other(&path, e.to_string()))?;
        index.push_str(&format!(
            "train,{vid},0,{rel},{t},{fps:?},{start_time:?},{end_time:?},{}\n",
            audio.len()
        ));
        takes.push(SynthTake {
            motion: path.clone(),
            // The audio is inside the npz (`audio_raw`).
            audio: path,
            fps,
            frames: t,
            audio_rate_hz: 16_000,
            audio_channels: 1,
            mirror_of: None,
        });
    }
    super::bvh::write_text_atomic(&root.join("index.csv"), index.as_bytes())?;
    Ok(takes)
}

/// Writes the synthetic SHOW, Streamer, BEAT2 and TED-Expressive corpora
/// under `out/{show,streamer,beat2,ted_expressive}/` (see the module docs)
/// and returns them in that order. `config.minutes` is shared equally by the
/// four; clips are at most 10 s (TED: at least two clips of at least 4 s).
/// A TED take's `audio` is its npz (the audio is `audio_raw` inside).
///
/// Errors: [`SynthError::Minutes`] for a non-positive duration; I/O errors
/// naming the file (pickle and npz writing errors are reported as I/O).
pub fn synthesise_smplx_corpora(
    out: &Path,
    config: &SynthConfig,
) -> Result<Vec<SynthCorpus>, SynthError> {
    if !(config.minutes.is_finite() && config.minutes > 0.0) {
        return Err(SynthError::Minutes(config.minutes));
    }
    let budget_s = config.minutes * 60.0 / 4.0;
    let seed = |k: u64| {
        SplitMix64::new(config.seed.wrapping_mul(0x100_0000_01B3) ^ (0x5A17 + k)).next_u64()
    };
    let basis = HandBasis::synthetic();
    let mut names = SplitMix64::new(seed(999));

    // SHOW: one speaker, one video, clips of up to 8 s.
    let show_root = out.join("show");
    let video = format!(
        "Synthetic_Monologue_{}-{}",
        config.seed,
        &hex32(&mut names)[..11]
    );
    let (n, clip_s) = clips(budget_s, 8.0);
    let mut show = Vec::new();
    let mut show_betas = SplitMix64::new(seed(100));
    let betas_show = betas(&mut show_betas, 300);
    let mut start_s = 12.0;
    for k in 0..n {
        let fps = 30.0;
        let (poses, audio, _) = clip(clip_s, fps, 22_050, seed(k as u64));
        let hms = |s: f64| {
            let s = s as u64;
            format!("{:02}_{:02}_{:02}", s / 3600, s / 60 % 60, s % 60)
        };
        let name = format!("{}-{}-{}", 5000 + k, hms(start_s), hms(start_s + clip_s));
        start_s += clip_s + 3.0;
        let dir = show_root
            .join("oliver")
            .join(&video)
            .join("train")
            .join(&name);
        let motion = dir.join(format!("{name}.pkl"));
        let wav = dir.join(format!("{name}.wav"));
        let clip = PickleClip {
            fps,
            global_orient: [std::f64::consts::PI, 0.0, 0.0],
            transl0: [0.02, 0.28, 3.9],
            betas: &betas_show,
            hands: Hands::Pca12,
            speaker: "oliver",
            expression_dims: 100,
            phase: k as f64,
        };
        let value = separate_pickle(&poses, &clip, &basis);
        write_pickle(&motion, &value)?;
        write_audio(&wav, 22_050, 2, SampleFormat::Pcm16, &audio)?;
        show.push(SynthTake {
            motion,
            audio: wav,
            fps,
            frames: poses.len(),
            audio_rate_hz: 22_050,
            audio_channels: 2,
            mirror_of: None,
        });
    }

    // Streamer: anchor 000, one video md5, 10 s clips at 25 fps.
    let streamer_root = out.join("streamer");
    let md5 = hex32(&mut names);
    let (n, clip_s) = clips(budget_s, 10.0);
    let mut streamer = Vec::new();
    let mut streamer_betas = SplitMix64::new(seed(200));
    let betas_streamer = betas(&mut streamer_betas, 10);
    for k in 0..n {
        let fps = 25.0;
        let (poses, audio, _) = clip(clip_s, fps, 22_050, seed(20 + k as u64));
        let start = (k as f64 * 10.0).round() as u64;
        let end = start + clip_s.round() as u64;
        let name = format!("{start:03}_{end:03}");
        let motion = streamer_root
            .join("train/gestures/000")
            .join(&md5)
            .join(format!("{name}.pkl"));
        let wav = streamer_root
            .join("train/anon_audios/000")
            .join(&md5)
            .join(format!("{name}.wav"));
        let clip = PickleClip {
            fps,
            global_orient: [3.0747, -0.0158, -0.0152],
            transl0: [-0.03, 0.35, 2.6],
            betas: &betas_streamer,
            hands: Hands::AxisAngle45,
            speaker: "000",
            expression_dims: 100,
            phase: 0.5 + k as f64,
        };
        let value = separate_pickle(&poses, &clip, &basis);
        write_pickle(&motion, &value)?;
        write_audio(&wav, 22_050, 1, SampleFormat::Float32, &audio)?;
        streamer.push(SynthTake {
            motion,
            audio: wav,
            fps,
            frames: poses.len(),
            audio_rate_hz: 22_050,
            audio_channels: 1,
            mirror_of: None,
        });
    }

    // BEAT2: one take in the body frame (Y up), 165-D poses in SMPL-X order.
    let beat2_root = out.join("beat2");
    let release = beat2_root.join("beat_english_v2.0.0");
    let fps = 30.0;
    let (poses, audio, _) = clip(budget_s, fps, 16_000, seed(40));
    let stem = "2_scott_0_1_1";
    let motion = release.join("smplxflame_30").join(format!("{stem}.npz"));
    let wav = release.join("wave16k").join(format!("{stem}.wav"));
    let t = poses.len();
    let mut pose_values = Vec::with_capacity(165 * t);
    let mut trans = Vec::with_capacity(3 * t);
    for (i, p) in poses.iter().enumerate() {
        let full = pose_to_smplx(p);
        pose_values.extend(gestadapt_dataset::smplx::full_pose_to_vector(
            &full,
            gestadapt_dataset::smplx::PoseLayout::SmplX,
        ));
        let s = sway(i as f64 / fps, 0.3);
        trans.extend([s[0], 0.0 + s[1], s[2]]);
    }
    let mut beat2_betas = SplitMix64::new(seed(300));
    let poses_a = f64_array(vec![t, 165], pose_values);
    let trans_a = f64_array(vec![t, 3], trans);
    let betas_a = f64_array(vec![300], betas(&mut beat2_betas, 300));
    let expressions_a = f64_array(vec![t, 100], vec![0.0; 100 * t]);
    let rate_a = Array {
        shape: vec![],
        data: ArrayData::I64(vec![30]),
    };
    // numpy unicode scalars, as `np.savez(model='smplx2020', ...)` writes
    // them and as every real BEAT2 file holds them: `<U9` and `<U7`.
    let text = |s: &str| Array {
        shape: vec![],
        data: ArrayData::Unicode {
            width: s.chars().count(),
            data: s.chars().map(u32::from).collect(),
        },
    };
    let (model_a, gender_a) = (text("smplx2020"), text("neutral"));
    create_dir(motion.parent().expect("a file has a directory"))?;
    write_npz(
        &motion,
        &[
            ("betas", &betas_a),
            ("poses", &poses_a),
            ("expressions", &expressions_a),
            ("trans", &trans_a),
            ("model", &model_a),
            ("gender", &gender_a),
            ("mocap_frame_rate", &rate_a),
        ],
        Compression::Stored,
    )
    .map_err(|e| io_other(&motion, e.to_string()))?;
    write_audio(&wav, 16_000, 1, SampleFormat::Pcm16, &audio)?;
    // The release's split table lists every take, including ones a copy
    // may lack.
    super::bvh::write_text_atomic(
        &release.join("train_test_split.csv"),
        format!("id,type\n{stem},train\n2_scott_0_2_2,test\n").as_bytes(),
    )?;
    let beat2 = vec![SynthTake {
        motion,
        audio: wav,
        fps,
        frames: t,
        audio_rate_hz: 16_000,
        audio_channels: 1,
        mirror_of: None,
    }];

    let ted_root = out.join("ted_expressive");
    let ted = write_ted(&ted_root, budget_s, seed)?;

    Ok(vec![
        SynthCorpus {
            corpus: "show".into(),
            root: show_root,
            takes: show,
        },
        SynthCorpus {
            corpus: "streamer".into(),
            root: streamer_root,
            takes: streamer,
        },
        SynthCorpus {
            corpus: "beat2".into(),
            root: beat2_root,
            takes: beat2,
        },
        SynthCorpus {
            corpus: "ted_expressive".into(),
            root: ted_root,
            takes: ted,
        },
    ])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bvh_corpora::tests::{all_files, wrist_range};
    use gestadapt_dataset::audio;
    use gestadapt_dataset::skeleton::{LEFT_WRIST as U_LEFT_WRIST, RIGHT_WRIST as U_RIGHT_WRIST};
    use gestadapt_dataset::source;
    use gestadapt_dataset::spec::CorpusSpec;

    fn spec_with_model(name: &str, model: &Path) -> CorpusSpec {
        let mut spec = CorpusSpec::find(name).unwrap();
        spec.smplx.as_mut().unwrap().model = model.to_path_buf();
        spec
    }

    /// Seeds checked in full on every run (20 seeds were checked once by hand).
    const SEEDS: [u64; 2] = [3, 8];

    #[test]
    fn every_smplx_take_loads_encodes_moves_and_has_matching_audio() {
        let seeds: Vec<u64> = match std::env::var("GESTADAPT_SYNTH_SEEDS") {
            Ok(n) => (0..n.parse().unwrap()).collect(),
            Err(_) => SEEDS.to_vec(),
        };
        for seed in seeds {
            check_every_take(seed);
        }
    }

    fn check_every_take(seed: u64) {
        let dir = tempfile::tempdir().unwrap();
        let model = dir.path().join("model.npz");
        gestadapt_dataset::smplx::write_synthetic_model(&model).unwrap();
        let out = dir.path().join("corpora");
        let corpora = synthesise_smplx_corpora(&out, &SynthConfig { seed, minutes: 2.0 }).unwrap();
        assert_eq!(corpora.len(), 4);
        let mut gapped = 0;
        for corpus in &corpora {
            let ted = corpus.corpus == "ted_expressive";
            let spec = if ted {
                CorpusSpec::find("ted_expressive").unwrap()
            } else {
                spec_with_model(&corpus.corpus, &model)
            };
            let (mut left, mut right) = (0f64, 0f64);
            assert!(!corpus.takes.is_empty());
            for take in &corpus.takes {
                let name = take
                    .motion
                    .strip_prefix(&out)
                    .unwrap()
                    .display()
                    .to_string();
                let segments = source::load_segments(&take.motion, &spec, None).unwrap();
                let gap = ted && segments.len() == 2;
                gapped += usize::from(gap);
                assert!(
                    segments.len() == 1 || gap,
                    "{name}: {} segments",
                    segments.len()
                );
                let expected = take.frames as f64 * 15.0 / take.fps;
                let total: usize = segments.iter().map(|s| s.frames.len()).sum();
                if gap {
                    // 8 missing frames at 25 fps lose about 5 of the 15 Hz grid.
                    assert!(total as f64 > expected - 7.0 && (total as f64) < expected - 3.0);
                    assert!(segments[1].first_frame > segments[0].frames.len());
                } else {
                    assert!(
                        (total as f64 - expected).abs() <= 1.0,
                        "{name}: {total} 15 Hz frames for {} at {}",
                        take.frames,
                        take.fps
                    );
                }
                let (mut l, mut r, mut min_up) = (0f64, 0f64, f64::MAX);
                for loaded in &segments {
                    assert_eq!(loaded.frame_rate.effective, take.fps, "{name}");
                    assert_eq!(loaded.source_frames, take.frames as u64);
                    if take.fps == 30.0 {
                        assert_eq!(loaded.frames.len(), take.frames.div_ceil(2));
                    }
                    assert!(
                        gap || loaded.warnings.is_empty(),
                        "{name}: {:?}",
                        loaded.warnings
                    );
                    let features = loaded.features().unwrap();
                    assert_eq!(features.len(), loaded.frames.len());
                    min_up = features.iter().map(|f| f[1]).fold(min_up, f64::min);
                    let frames = loaded.recording_frames();
                    l = l.max(wrist_range(&frames, U_LEFT_WRIST));
                    r = r.max(wrist_range(&frames, U_RIGHT_WRIST));
                }
                assert!(min_up > 0.8, "{name}: spine3→neck up component {min_up}");
                left = left.max(l);
                right = right.max(r);

                let motion_s = take.frames as f64 / take.fps;
                let samples_16k = if ted {
                    let mut npz = gestadapt_formats::npz::NpzReader::open(&take.motion).unwrap();
                    let raw = npz.read("audio_raw").unwrap();
                    assert!(matches!(raw.data, ArrayData::F32(_)));
                    assert_eq!(
                        npz.read("audio_rate").unwrap().data,
                        ArrayData::I32(vec![16_000])
                    );
                    raw.to_f64()
                        .unwrap()
                        .iter()
                        .map(|&x| x as f32)
                        .collect::<Vec<f32>>()
                } else {
                    let wav = wav::read_wav(&take.audio).unwrap();
                    assert_eq!(
                        (wav.rate_hz, wav.channels),
                        (take.audio_rate_hz, take.audio_channels)
                    );
                    assert!(
                        (wav.frames as f64 / wav.rate_hz as f64 - motion_s).abs() <= 1.0 / take.fps
                    );
                    audio::load_16k(&take.audio).unwrap().samples
                };
                assert!((samples_16k.len() as f64 / 16_000.0 - motion_s).abs() <= 1.0 / take.fps);
                let voiced = audio::voiced_fraction(
                    &samples_16k,
                    audio::VOICED_FRAME_MS,
                    audio::VOICED_THRESHOLD_DBFS,
                );
                assert!(voiced > 0.2 && voiced < 0.95, "{name}: voiced {voiced}");
                println!(
                    "{name}: {} frames at {} fps, wrists {l:.3}/{r:.3} m, up ≥ {min_up:.3}, voiced {voiced:.2}",
                    take.frames, take.fps
                );
            }
            println!(
                "{}: wrist range left {left:.3} m, right {right:.3} m",
                corpus.corpus
            );
            assert!(
                left > 0.1 && right > 0.1,
                "{}: {left} {right}",
                corpus.corpus
            );
        }
        assert_eq!(gapped, 1, "one TED clip splits in two");
    }

    #[test]
    fn show_hands_are_12_pca_coefficients_that_vary_with_the_curl() {
        let dir = tempfile::tempdir().unwrap();
        let corpora = synthesise_smplx_corpora(
            dir.path(),
            &SynthConfig {
                seed: 5,
                minutes: 0.3,
            },
        )
        .unwrap();
        let take = &corpora[0].takes[0];
        let value = pickle::load(&take.motion).unwrap();
        for (key, shape) in [
            ("global_orient", vec![take.frames, 1, 3]),
            ("body_pose_axis", vec![take.frames, 63]),
            ("left_hand_pose", vec![take.frames, 12]),
            ("right_hand_pose", vec![take.frames, 12]),
            ("betas", vec![1, 300]),
            ("expression", vec![take.frames, 100]),
            ("transl", vec![take.frames, 3]),
        ] {
            let a = value.get(key).and_then(Value::as_array).unwrap();
            assert_eq!(a.shape, shape, "{key}");
            assert!(matches!(a.data, ArrayData::F32(_)), "{key}");
        }
        assert_eq!(
            value.get("speaker_name").and_then(Value::as_str),
            Some("oliver")
        );
        let left = value
            .get("left_hand_pose")
            .and_then(Value::as_array)
            .unwrap();
        let first = left.to_f64().unwrap();
        let c0: Vec<f64> = first.chunks(12).map(|c| c[0]).collect();
        let spread =
            c0.iter().fold(f64::MIN, |a, &b| a.max(b)) - c0.iter().fold(f64::MAX, |a, &b| a.min(b));
        assert!(
            spread > 0.1,
            "the first coefficient follows the curl: {spread}"
        );
        // Round trip through the model's PCA reproduces the finger curl.
        let basis = HandBasis::synthetic();
        let mut pose = Pose::REST;
        pose.left.finger_curl = 40.0;
        let h = hand45(&pose_to_smplx(&pose), Side::Left);
        let c = basis.coefficients(Side::Left, &h);
        let rebuilt: Vec<f64> = (0..HAND_POSE_DIM)
            .map(|i| {
                basis.mean[0][i]
                    + (0..12)
                        .map(|k| c[k] * basis.components[0][k * HAND_POSE_DIM + i])
                        .sum::<f64>()
            })
            .collect();
        // Index1's curl (z) is well reproduced by 12 components.
        assert!(
            (rebuilt[2] - h[2]).abs() < 0.1,
            "{} vs {}",
            rebuilt[2],
            h[2]
        );
    }

    #[test]
    fn the_same_seed_gives_the_same_bytes() {
        let config = SynthConfig {
            seed: 11,
            minutes: 0.3,
        };
        let (a, b, c) = (
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
            tempfile::tempdir().unwrap(),
        );
        synthesise_smplx_corpora(a.path(), &config).unwrap();
        synthesise_smplx_corpora(b.path(), &config).unwrap();
        synthesise_smplx_corpora(c.path(), &SynthConfig { seed: 12, ..config }).unwrap();
        let (fa, fb, fc) = (
            all_files(a.path()),
            all_files(b.path()),
            all_files(c.path()),
        );
        assert!(fa.len() >= 6);
        assert!(fa == fb, "same seed, same bytes");
        assert!(fa != fc, "another seed, other files");
    }

    #[test]
    fn a_non_positive_duration_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = synthesise_smplx_corpora(
            dir.path(),
            &SynthConfig {
                seed: 0,
                minutes: -1.0,
            },
        )
        .unwrap_err();
        assert!(matches!(err, SynthError::Minutes(_)));
    }
}
