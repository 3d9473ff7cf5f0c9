//! Guided sampling (paper §IV-C): gestures for a whole audio track inside
//! a requested wrist box, from a trained checkpoint.
//!
//! - [`guidance`]: the wrist decoder, the cost C_W and its gradient;
//! - [`sampler`]: the DDPM and DDIM reverse processes for a batch of
//!   windows, with the guidance and the divergence check;
//! - this file: long-form generation — windows of 30 frames one after the
//!   other over the audio, each conditioned on the last 4 frames generated
//!   before it (the first on `--history` or a rest pose).
//!
//! Frames: the output is in one "recording frame" (canonical axes, spine3
//! at the origin of each frame), that of the history. Each window is
//! generated as training saw windows: turned so that the subject faces +Z
//! at its last history frame (the build's yaw, `unify::facing_yaw_rad`),
//! and turned back after. Its box and its Violation are in that window
//! frame; Jerk is measured in the recording frame, over the history and
//! every generated frame, so seams count.
//!
//! Length: a track of n samples at 16 kHz gets ⌈15n/16000⌉ frames; window w
//! makes frames [30w, 30w + 30) (the last cut short) and hears the audio
//! from frame 30w − 4, zero before the track's start and after its end.

pub mod guidance;
pub mod sampler;

use nalgebra::{Rotation3, Vector3};

use crate::model::config::Representation;
use crate::model::data::to_representation;
use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_dataset::features::{self, EncodeError, Joints, FEATURE_DIM};
use gestadapt_dataset::metrics;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::{HISTORY, TARGET};
use gestadapt_dataset::skeleton::{
    CANONICAL_LENGTH_M, JOINT_COUNT, LEFT_WRIST, PARENTS, RIGHT_WRIST,
};
use gestadapt_dataset::workspace::NormalisedBox;
use sampler::{Divergence, Generated, Request, Sampler, Settings};

/// One frame of the 123-D features.
pub type Frame = [f32; FEATURE_DIM];

/// The boxes to generate in.
#[derive(Clone, Debug, PartialEq)]
pub enum Workspaces {
    /// One box for every window.
    All(NormalisedBox),
    /// A box per window, in order.
    PerWindow(Vec<NormalisedBox>),
}

impl Workspaces {
    /// The box of window `window`.
    pub fn get(&self, window: usize) -> [f64; 6] {
        match self {
            Workspaces::All(b) => b.bounds(),
            Workspaces::PerWindow(boxes) => boxes[window].bounds(),
        }
    }
}

/// A long-form generation to run.
#[derive(Clone, Debug)]
pub struct LongFormRequest<'a> {
    /// Mono 16 kHz samples in [−1, 1].
    pub audio_16k: &'a [f32],
    /// Frames before the audio starts (its last 4 are used), or `None` for
    /// the rest pose.
    pub history: Option<&'a [Frame]>,
    pub workspaces: &'a Workspaces,
    pub seed: u64,
}

/// What one window did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct WindowReport {
    pub index: usize,
    /// First output frame it made.
    pub first_frame: usize,
    /// Output frames it made (30, fewer for the last).
    pub frames: usize,
    /// Its box, arm lengths.
    pub workspace: [f64; 6],
    /// The heading removed to generate it, radians.
    pub yaw_rad: f64,
    /// Over its kept frames, in its own frame.
    pub violation_cm: f64,
}

/// A generated track.
#[derive(Clone, Debug, PartialEq)]
pub struct LongForm {
    /// The 4 history frames it started from.
    pub history: Vec<Frame>,
    /// One frame per 15 Hz frame of the audio.
    pub features: Vec<Frame>,
    pub windows: Vec<WindowReport>,
}

/// Why a track could not be generated.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    #[error("window {window} (frames {first_frame}..) diverged at {}: {}", step_name(.divergence.step), .divergence.reason)]
    Diverged {
        window: usize,
        first_frame: usize,
        divergence: Divergence,
    },
    #[error("window {window}: generated frame {frame} cannot be encoded: {source}")]
    Degenerate {
        window: usize,
        frame: usize,
        source: EncodeError,
    },
    #[error("{given} workspace boxes given, the audio needs {needed} windows")]
    Workspaces { given: usize, needed: usize },
    #[error("the history needs at least {HISTORY} frames, found {0}")]
    ShortHistory(usize),
    #[error("the rest pose from the checkpoint's mean cannot be encoded: {0}")]
    RestPose(EncodeError),
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}

fn step_name(step: usize) -> String {
    if step == 0 {
        "the output".into()
    } else {
        format!("step {step}")
    }
}

/// Samples of a window's audio slice that a listener with `lookahead_s`
/// seconds knows: its 4 history frames and that much of its own speech
/// (live's `--lookahead`, eval's listening condition); the rest is silence.
pub fn listening_cut(lookahead_s: f64) -> usize {
    let rate = f64::from(DATASET_RATE_HZ);
    let cut = (HISTORY as f64 / 15.0 + lookahead_s.max(0.0)) * rate;
    (cut.round() as usize).min(gestadapt_dataset::shard::AUDIO_SAMPLES)
}

/// 15 Hz frames for `samples` at 16 kHz: ⌈15·samples/16000⌉.
pub fn frames_for(samples: usize) -> usize {
    (15 * samples).div_ceil(DATASET_RATE_HZ as usize)
}

/// Windows needed for `frames`.
pub fn windows_for(frames: usize) -> usize {
    frames.div_ceil(TARGET)
}

/// Joint positions (canonical lengths, spine3 at the origin) of one frame of
/// `representation`.
pub fn joints_of(frame: &[f32], representation: Representation) -> Joints {
    let wide: Vec<f64> = frame.iter().map(|&v| v as f64).collect();
    match representation {
        Representation::Factorised => {
            features::decode(wide.as_slice().try_into().expect("a 123-D frame"))
        }
        Representation::Holistic => {
            let mut joints = [Vector3::zeros(); JOINT_COUNT];
            for j in 1..JOINT_COUNT {
                let parent = PARENTS[j].expect("every joint but spine3 has a parent");
                let d = Vector3::new(wide[3 * (j - 1)], wide[3 * j - 2], wide[3 * j - 1]);
                let norm = d.norm();
                let unit = if norm > 1e-6 && norm.is_finite() {
                    d / norm
                } else {
                    Vector3::zeros()
                };
                joints[j] = joints[parent] + unit * CANONICAL_LENGTH_M[j];
            }
            joints
        }
    }
}

/// A frame of the model's output as valid features: decoded, then encoded
/// again, so directions are unit and palm frames orthonormal.
pub fn tidy(frame: &[f32], representation: Representation) -> Result<Frame, EncodeError> {
    let encoded = features::encode(&joints_of(frame, representation))?;
    Ok(encoded.map(|v| v as f32))
}

/// `frame` turned by `yaw` about +Y: the body directions and palm axes
/// turn; finger directions, in their palm's frame, do not.
fn turned(frame: &Frame, yaw: f64) -> Frame {
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
    let mut out = *frame;
    // 7 body directions and 2 × 2 palm axes: the first 33 dimensions.
    for v in out[..33].chunks_exact_mut(3) {
        let r = turn * Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64);
        v.copy_from_slice(&[r.x as f32, r.y as f32, r.z as f32]);
    }
    out
}

/// Left and right wrist (metres) of each frame, canonical decoding.
pub fn wrists_m(frames: &[Frame]) -> Vec<f64> {
    frames
        .iter()
        .flat_map(|f| {
            let joints = features::decode(&f.map(f64::from));
            [joints[LEFT_WRIST], joints[RIGHT_WRIST]]
        })
        .flat_map(|p| [p.x, p.y, p.z])
        .collect()
}

/// The rest pose: the checkpoint's mean frame made valid (a data-driven
/// neutral pose, in distribution for the model).
pub fn rest_pose(sampler: &Sampler, representation: Representation) -> Result<Frame, SampleError> {
    tidy(&sampler.normaliser().mean, representation).map_err(SampleError::RestPose)
}

/// Generates gestures for the whole of `request.audio_16k` with `sampler`.
pub fn generate(
    sampler: &Sampler,
    representation: Representation,
    request: &LongFormRequest,
    settings: &Settings,
    mut on_step: impl FnMut(),
) -> Result<LongForm, SampleError> {
    let rest = match request.history {
        Some(_) => None,
        None => Some(rest_pose(sampler, representation)?),
    };
    generate_with(representation, request, rest, |window| {
        Ok(sampler
            .sample(vec![window], settings, &mut on_step)?
            .pop()
            .expect("one result per request"))
    })
}

/// [`generate`] with any window generator: `window(request)` makes the 30
/// target frames of one window (raw, in `representation`, in the window
/// frame). `rest` is the history when the request has none.
pub fn generate_with(
    representation: Representation,
    request: &LongFormRequest,
    rest: Option<Frame>,
    mut window: impl FnMut(Request) -> candle_core::Result<Result<Generated, Divergence>>,
) -> Result<LongForm, SampleError> {
    let frames = frames_for(request.audio_16k.len());
    let windows = windows_for(frames);
    if let Workspaces::PerWindow(boxes) = request.workspaces {
        if boxes.len() < windows {
            return Err(SampleError::Workspaces {
                given: boxes.len(),
                needed: windows,
            });
        }
    }
    let mut track = Continuation::new(representation, request.history, rest, request.seed)?;
    for w in 0..windows {
        let keep = TARGET.min(frames - w * TARGET);
        let audio = gestadapt_dataset::shard::audio_slice(
            request.audio_16k,
            Continuation::audio_first_frame(w),
        );
        track.next(audio, request.workspaces.get(w), keep, &mut window)?;
    }
    Ok(track.finish())
}

/// A track generated window after window, each from the audio known so far
/// (live generation; [`generate_with`] runs it over a whole track).
#[derive(Clone, Debug)]
pub struct Continuation {
    representation: Representation,
    root: Rng,
    /// The 4 history frames, then every frame generated.
    out: Vec<Frame>,
    windows: Vec<WindowReport>,
}

impl Continuation {
    /// Before the first window: from the last 4 frames of `history`, or 4
    /// frames of `rest` without one.
    pub fn new(
        representation: Representation,
        history: Option<&[Frame]>,
        rest: Option<Frame>,
        seed: u64,
    ) -> Result<Continuation, SampleError> {
        let history: Vec<Frame> = match (history, rest) {
            (Some(given), _) if given.len() < HISTORY => {
                return Err(SampleError::ShortHistory(given.len()))
            }
            (Some(given), _) => given[given.len() - HISTORY..].to_vec(),
            (None, Some(rest)) => vec![rest; HISTORY],
            (None, None) => panic!("a continuation needs a history or a rest pose"),
        };
        Ok(Continuation {
            representation,
            root: Rng::new(seed),
            out: history,
            windows: Vec::new(),
        })
    }

    /// The windows generated so far.
    pub fn windows(&self) -> usize {
        self.windows.len()
    }

    /// The frame window `w`'s audio starts at: 4 frames before its first.
    pub fn audio_first_frame(w: usize) -> i64 {
        (w * TARGET) as i64 - HISTORY as i64
    }

    /// Samples of 16 kHz audio that window `w` hears: its audio ends there.
    pub fn audio_needed(w: usize) -> usize {
        let first = gestadapt_dataset::shard::audio_start(Continuation::audio_first_frame(w));
        usize::try_from(first + gestadapt_dataset::shard::AUDIO_SAMPLES as i64).unwrap_or(0)
    }

    /// Generates the next window from `audio` (its 36,266 samples,
    /// [`gestadapt_dataset::shard::audio_slice`] of the track at
    /// [`audio_first_frame`]) inside `workspace`, and keeps its first
    /// `keep` frames (30 but for a track's last window). Returns the frames
    /// kept, in the recording frame.
    ///
    /// [`audio_first_frame`]: Continuation::audio_first_frame
    pub fn next(
        &mut self,
        audio: Vec<i16>,
        workspace: [f64; 6],
        keep: usize,
        window: &mut impl FnMut(Request) -> candle_core::Result<Result<Generated, Divergence>>,
    ) -> Result<&[Frame], SampleError> {
        let representation = self.representation;
        let w = self.windows.len();
        let first_frame = w * TARGET;
        let last = &self.out[self.out.len() - HISTORY..];
        let yaw = gestadapt_dataset::unify::facing_yaw_rad(&features::decode(
            &last[HISTORY - 1].map(f64::from),
        ))
        .unwrap_or(0.0);
        let history: Vec<f32> = last
            .iter()
            .flat_map(|f| to_representation(&turned(f, -yaw), representation))
            .collect();
        let generated = window(Request {
            history,
            audio,
            workspace,
            rng: self.root.fork(w as u64),
        })?
        .map_err(|divergence| SampleError::Diverged {
            window: w,
            first_frame,
            divergence,
        })?;
        let made: Vec<Frame> = generated
            .frames
            .chunks_exact(representation.dim())
            .take(keep)
            .enumerate()
            .map(|(frame, f)| {
                tidy(f, representation).map_err(|source| SampleError::Degenerate {
                    window: w,
                    frame,
                    source,
                })
            })
            .collect::<Result<_, _>>()?;
        self.windows.push(WindowReport {
            index: w,
            first_frame,
            frames: made.len(),
            workspace,
            yaw_rad: yaw,
            violation_cm: metrics::violation_cm(&wrists_m(&made), &workspace),
        });
        let from = self.out.len();
        self.out.extend(made.iter().map(|f| turned(f, yaw)));
        Ok(&self.out[from..])
    }

    /// The track: its history, frames and window reports.
    pub fn finish(mut self) -> LongForm {
        let features = self.out.split_off(HISTORY);
        LongForm {
            history: self.out,
            features,
            windows: self.windows,
        }
    }
}

impl LongForm {
    /// Mean over windows of each window's Violation, cm.
    pub fn violation_cm(&self) -> f64 {
        let total: f64 = self.windows.iter().map(|w| w.violation_cm).sum();
        total / self.windows.len().max(1) as f64
    }

    /// The largest window Violation, cm.
    pub fn violation_max_cm(&self) -> f64 {
        self.windows
            .iter()
            .map(|w| w.violation_cm)
            .fold(0.0, f64::max)
    }

    /// Jerk over every generated frame (backward differences reach into the
    /// history), cm/s³.
    pub fn jerk_cm_s3(&self) -> Option<f64> {
        let all: Vec<Frame> = self.history.iter().chain(&self.features).copied().collect();
        metrics::jerk_cm_s3(&wrists_m(&all), HISTORY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_listener_knows_the_history_and_its_lookahead() {
        // 4 frames at 15 Hz: 4266.7 samples, rounded.
        assert_eq!(listening_cut(0.0), 4267);
        assert_eq!(listening_cut(0.5), 4267 + 8000);
        assert_eq!(listening_cut(-1.0), 4267);
        // Beyond the window's end: all of its audio.
        assert_eq!(listening_cut(2.5), gestadapt_dataset::shard::AUDIO_SAMPLES);
        assert_eq!(
            listening_cut(2.0),
            36_267.min(gestadapt_dataset::shard::AUDIO_SAMPLES)
        );
        // Window w hears 36,266 samples from frame 30w − 4: window 0 from
        // sample −4267 (zeros before the track), so it needs the first
        // 31,999; window 1 from sample 27,733.
        assert_eq!(Continuation::audio_needed(0), 31_999);
        assert_eq!(Continuation::audio_needed(1), 27_733 + 36_266);
    }

    #[test]
    fn frames_cover_the_audio_at_15_hz() {
        assert_eq!(frames_for(16_000), 15);
        assert_eq!(frames_for(16_001), 16);
        assert_eq!(frames_for(0), 0);
        assert_eq!(windows_for(15 * 8), 4);
        assert_eq!(windows_for(121), 5);
    }

    #[test]
    fn turning_keeps_fingers_and_moves_the_body() {
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let t = j as f64;
            joints[j] = joints[p] + Vector3::new(0.1 * t.sin(), 0.05 + 0.01 * t, 0.1 * t.cos());
        }
        let frame = features::encode(&joints).unwrap().map(|v| v as f32);
        let yaw = 0.7;
        let turned_frame = turned(&frame, yaw);
        let decoded = features::decode(&turned_frame.map(f64::from));
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
        let original = features::decode(&frame.map(f64::from));
        for j in 0..JOINT_COUNT {
            assert!((decoded[j] - turn * original[j]).norm() < 1e-6, "joint {j}");
        }
    }

    /// A pose facing `yaw` with the arms somewhere in front.
    fn posed(yaw: f64, t: f64) -> Frame {
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let a = j as f64 + t;
            joints[j] = joints[p] + Vector3::new(0.1 * a.sin(), -0.05, 0.1 + 0.02 * a.cos());
        }
        // Shoulders across: left at +X before the turn.
        joints[gestadapt_dataset::skeleton::LEFT_SHOULDER] =
            joints[gestadapt_dataset::skeleton::NECK] + Vector3::new(0.2, -0.05, 0.0);
        joints[gestadapt_dataset::skeleton::RIGHT_SHOULDER] =
            joints[gestadapt_dataset::skeleton::NECK] + Vector3::new(-0.2, -0.05, 0.0);
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), yaw);
        let turned: Joints = std::array::from_fn(|j| turn * joints[j]);
        features::encode(&turned).unwrap().map(|v| v as f32)
    }

    /// Long-form generation with a generator that holds the last history
    /// frame it is given: the output must continue the history exactly
    /// (the seams are where the history is used), in the recording frame
    /// (the turn to the window frame and back cancels), for as many frames
    /// as the audio has.
    #[test]
    fn long_form_continues_each_window_from_the_last_frames() {
        let history: Vec<Frame> = (0..6).map(|t| posed(0.9, 0.1 * t as f64)).collect();
        let audio = vec![0.1f32; 16_000 * 5 + 123]; // 5.01 s: 76 frames
        let workspaces =
            Workspaces::All(NormalisedBox::new([-2.0, 2.0, -2.0, 2.0, -2.0, 2.0]).unwrap());
        let request = LongFormRequest {
            audio_16k: &audio,
            history: Some(&history),
            workspaces: &workspaces,
            seed: 3,
        };
        let mut seen = Vec::new();
        let long = generate_with(Representation::Factorised, &request, None, |window| {
            // The window frame faces +Z at its last history frame.
            let last = &window.history[3 * FEATURE_DIM..];
            let joints = features::decode(
                &last
                    .iter()
                    .map(|&v| v as f64)
                    .collect::<Vec<_>>()
                    .try_into()
                    .unwrap(),
            );
            seen.push(gestadapt_dataset::unify::facing_yaw_rad(&joints).unwrap());
            Ok(Ok(Generated {
                frames: last.repeat(TARGET),
                last_guided_violation: None,
            }))
        })
        .unwrap();
        assert_eq!(long.features.len(), frames_for(audio.len()));
        assert_eq!(long.features.len(), 76);
        assert_eq!(long.windows.len(), 3);
        assert_eq!(long.windows[2].frames, 16);
        for yaw in seen {
            assert!(yaw.abs() < 1e-6, "window frame yaw {yaw}");
        }
        assert!((long.windows[0].yaw_rad - 0.9).abs() < 1e-6);
        let last = features::decode(&history[5].map(f64::from));
        for frame in &long.features {
            let joints = features::decode(&frame.map(f64::from));
            for j in 0..JOINT_COUNT {
                assert!((joints[j] - last[j]).norm() < 1e-5, "joint {j}");
            }
        }
        // Held still, the generated frames have no jerk of their own (the
        // moving history gives the first three some) and no violation.
        let own = metrics::jerk_cm_s3(&wrists_m(&long.features), 3).unwrap();
        assert!(own < 1e-2, "{own}");
        assert!(long.jerk_cm_s3().unwrap() > 1.0);
        assert_eq!(long.violation_cm(), 0.0);
    }

    #[test]
    fn per_window_boxes_must_cover_every_window() {
        let audio = vec![0.0f32; 16_000 * 3]; // 45 frames: 2 windows
        let workspaces = Workspaces::PerWindow(vec![NormalisedBox::new([
            -1.0, 1.0, -1.0, 1.0, -1.0, 1.0,
        ])
        .unwrap()]);
        let request = LongFormRequest {
            audio_16k: &audio,
            history: None,
            workspaces: &workspaces,
            seed: 0,
        };
        let rest = Some(posed(0.0, 0.0));
        let error = generate_with(
            Representation::Factorised,
            &request,
            rest,
            |_| unreachable!(),
        )
        .unwrap_err();
        assert_eq!(
            error.to_string(),
            "1 workspace boxes given, the audio needs 2 windows"
        );
    }

    #[test]
    fn holistic_joints_are_the_features_joints() {
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let t = j as f64;
            joints[j] = joints[p] + Vector3::new(0.1 * t.cos(), -0.05, 0.1 * (2.0 * t).sin());
        }
        let frame = features::encode(&joints).unwrap().map(|v| v as f32);
        let holistic = to_representation(&frame, Representation::Holistic);
        let a = joints_of(&frame, Representation::Factorised);
        let b = joints_of(&holistic, Representation::Holistic);
        for j in 0..JOINT_COUNT {
            assert!((a[j] - b[j]).norm() < 1e-6, "joint {j}");
        }
    }
}
