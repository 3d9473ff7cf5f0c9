//! Cutting one recording into training windows (paper §III-C, docs/data-contract.md
//! "Windows, envelopes, filters"): candidates every `stride` frames, each
//! re-expressed facing +Z at its last history frame, encoded to 123-D,
//! decoded with the canonical lengths for its wrists and envelope, and
//! passed through the filters in order, every drop counted by reason.

use nalgebra::{Rotation3, Vector3};

use crate::features::{self, Joints, FEATURE_DIM};
use crate::shard::config::BuildConfig;
use crate::shard::manifest::{DropReason, Funnel};
use crate::shard::writer::Window;
use crate::shard::{audio_start, AUDIO_SAMPLES, HISTORY, SPAN, STORED};
use crate::skeleton::{ARM_LENGTH_M, JOINT_COUNT, LEFT_WRIST, RIGHT_WRIST, SPINE3};
use crate::unify::facing_yaw_rad;

/// An axis-aligned box as (lx, ux, ly, uy, lz, uz).
type Bounds = [f64; 6];

fn empty_bounds() -> Bounds {
    [
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    ]
}

fn include(bounds: &mut Bounds, p: &Vector3<f64>) {
    for axis in 0..3 {
        bounds[2 * axis] = bounds[2 * axis].min(p[axis]);
        bounds[2 * axis + 1] = bounds[2 * axis + 1].max(p[axis]);
    }
}

fn largest_side(bounds: &Bounds) -> f64 {
    (0..3)
        .map(|axis| bounds[2 * axis + 1] - bounds[2 * axis])
        .fold(0.0, f64::max)
}

fn to_arm_lengths(bounds: &Bounds) -> [f32; 6] {
    bounds.map(|b| (b / ARM_LENGTH_M) as f32)
}

/// A candidate's frames re-expressed facing +Z at its last history frame
/// (yaw about +Y removed; spine3 at the origin of every frame), encoded,
/// and decoded with the canonical lengths. `None` if a frame cannot be
/// encoded.
fn normalise(frames: &[Joints]) -> Option<(Vec<[f64; FEATURE_DIM]>, Vec<Joints>)> {
    let yaw = facing_yaw_rad(&frames[HISTORY - 1]).unwrap_or(0.0);
    let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), -yaw);
    let mut encoded = Vec::with_capacity(frames.len());
    let mut decoded = Vec::with_capacity(frames.len());
    for frame in frames {
        let origin = frame[SPINE3];
        let turned: Joints = std::array::from_fn(|j| turn * (frame[j] - origin));
        let features = features::encode(&turned).ok()?;
        decoded.push(features::decode(&features));
        encoded.push(features);
    }
    Some((encoded, decoded))
}

/// Cuts a recording: `timeline` is its 15 Hz frames in canonical axes and
/// metres (`None` where the source has no frame), `audio_16k` its audio.
/// Each kept window goes to `keep`, in start order.
pub fn cut(
    timeline: &[Option<Joints>],
    audio_16k: &[f32],
    config: &BuildConfig,
    mut keep: impl FnMut(Window),
) -> Funnel {
    let mut funnel = Funnel::default();
    // Rounded to int16 once: the windows overlap, and each stores a slice.
    let audio = gestadapt_formats::wav::to_i16(audio_16k);
    let mut start = 0;
    while start + STORED <= timeline.len() {
        funnel.candidates += 1;
        match window(timeline, &audio, start, config) {
            Ok(w) => {
                funnel.kept += 1;
                keep(w);
            }
            Err(drop) => funnel.count(drop),
        }
        start += config.stride;
    }
    funnel
}

/// The candidate starting at `start`, or the first filter that drops it;
/// `audio` is the recording's, int16.
fn window(
    timeline: &[Option<Joints>],
    audio: &[i16],
    start: usize,
    config: &BuildConfig,
) -> Result<Window, DropReason> {
    if start + SPAN > timeline.len() {
        return Err(DropReason::NoExtension);
    }
    // No zero-padded speech: the window's audio must lie inside the track.
    let first_sample = audio_start(start as i64) as usize;
    if first_sample + AUDIO_SAMPLES > audio.len() {
        return Err(DropReason::AudioEnded);
    }
    let frames: Vec<Joints> = timeline[start..start + SPAN]
        .iter()
        .map(|f| f.ok_or(DropReason::MissingFrames))
        .collect::<Result<_, _>>()?;
    let (encoded, decoded) = normalise(&frames).ok_or(DropReason::MissingFrames)?;

    let wrists = |range: std::ops::Range<usize>| {
        let mut bounds = empty_bounds();
        for joints in &decoded[range] {
            include(&mut bounds, &joints[LEFT_WRIST]);
            include(&mut bounds, &joints[RIGHT_WRIST]);
        }
        bounds
    };
    let target = HISTORY..STORED;
    let envelope = wrists(target.clone());
    let extended = wrists(HISTORY..SPAN);
    let shift = envelope
        .iter()
        .zip(&extended)
        .map(|(a, b)| (a - b).abs() / ARM_LENGTH_M)
        .fold(0.0, f64::max);
    if shift > config.max_envelope_shift {
        return Err(DropReason::UnstableEnvelope);
    }

    let still = [LEFT_WRIST, RIGHT_WRIST].iter().all(|&wrist| {
        let mut bounds = empty_bounds();
        for joints in &decoded[target.clone()] {
            include(&mut bounds, &joints[wrist]);
        }
        largest_side(&bounds) < config.min_wrist_travel_m
    });
    if still {
        return Err(DropReason::Stationary);
    }

    // What `audio_slice` gives, as the audio lies inside the track.
    let audio = &audio[first_sample..first_sample + AUDIO_SAMPLES];
    let voiced = crate::audio::voiced_fraction_i16(
        audio,
        crate::audio::VOICED_FRAME_MS,
        config.voiced_threshold_dbfs,
    );
    if voiced < config.min_voiced_share {
        return Err(DropReason::Silence);
    }

    let mut body = empty_bounds();
    for joints in &decoded[target] {
        for joint in joints.iter().skip(SPINE3 + 1) {
            include(&mut body, joint);
        }
    }
    debug_assert_eq!(decoded[0].len(), JOINT_COUNT);
    Ok(Window {
        start_frame: start as u32,
        motion: encoded[..STORED]
            .iter()
            .flat_map(|f| f.iter().map(|&v| v as f32))
            .collect(),
        wrists: decoded[..STORED]
            .iter()
            .flat_map(|j| {
                let (l, r) = (j[LEFT_WRIST], j[RIGHT_WRIST]);
                [l.x, l.y, l.z, r.x, r.y, r.z].map(|v| v as f32)
            })
            .collect(),
        envelope: to_arm_lengths(&envelope),
        body_envelope: to_arm_lengths(&body),
        audio: audio.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shard::AUDIO_SAMPLES;
    use crate::skeleton::{CANONICAL_LENGTH_M, PARENTS, RIGHT_ELBOW};

    /// The hand-built T-pose with every bone at its canonical length, so
    /// the canonical decoding returns it unchanged.
    fn canonical_pose() -> Joints {
        let t = crate::features::tests::t_pose();
        let mut j = t;
        for k in 1..JOINT_COUNT {
            let p = PARENTS[k].unwrap();
            j[k] = j[p] + (t[k] - t[p]).normalize() * CANONICAL_LENGTH_M[k];
        }
        j
    }

    /// The pose with the right forearm (and hand) turned by `theta` about
    /// +Z at the elbow.
    fn pose(theta: f64) -> Joints {
        let mut j = canonical_pose();
        let elbow = j[RIGHT_ELBOW];
        let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), theta);
        let subtree: Vec<usize> = (0..JOINT_COUNT)
            .filter(|&k| {
                let mut a = Some(k);
                while let Some(x) = a {
                    if x == RIGHT_ELBOW {
                        return k != RIGHT_ELBOW;
                    }
                    a = PARENTS[x];
                }
                false
            })
            .collect();
        for k in subtree {
            j[k] = elbow + turn * (j[k] - elbow);
        }
        j
    }

    /// 116 frames: the forearm swings (period 10 frames) except over frames
    /// 40..84, where it holds still at the swing's centre; frame 5 is
    /// missing; the audio is a tone, silent over frames 10..54.
    fn constructed() -> (Vec<Option<Joints>>, Vec<f32>) {
        let timeline = (0..116)
            .map(|t| {
                let theta = if (40..84).contains(&t) {
                    0.0
                } else {
                    0.5 * (std::f64::consts::TAU * t as f64 / 10.0).sin()
                };
                (t != 5).then(|| pose(theta))
            })
            .collect();
        let samples = 116 * 16_000 / 15;
        let audio = (0..samples)
            .map(|i| {
                let silent = (10 * 16_000 / 15..54 * 16_000 / 15).contains(&i);
                if silent {
                    0.0
                } else {
                    (0.1 * (std::f64::consts::TAU * 220.0 * i as f64 / 16_000.0).sin()) as f32
                }
            })
            .collect();
        (timeline, audio)
    }

    #[test]
    fn the_funnel_of_a_constructed_recording_is_counted_by_reason() {
        let (timeline, audio) = constructed();
        let mut starts = Vec::new();
        let funnel = cut(&timeline, &audio, &BuildConfig::default(), |w| {
            starts.push(w.start_frame)
        });
        // Starts 0, 10, ..., 80 (80 + 34 <= 116): 0 spans the missing frame
        // 5; 10 and 20 hear only silence; 40 is still; 50 is still but its
        // extension swings; 80 + 38 > 116. 30, 60 and 70 are kept.
        assert_eq!(
            funnel,
            Funnel {
                candidates: 9,
                no_extension: 1,
                audio_ended: 0,
                missing_frames: 1,
                unstable_envelope: 1,
                stationary: 1,
                silence: 2,
                kept: 3,
            }
        );
        assert_eq!(starts, [30, 60, 70]);
    }

    #[test]
    fn windows_are_cut_only_where_the_audio_lasts() {
        let (timeline, audio) = constructed();
        let config = BuildConfig::default();
        // The window at 70 hears samples [74,666, 110,932): with the audio
        // one sample shorter it is dropped, at exactly that length kept.
        for (samples, kept, ended) in [
            (110_932, vec![30, 60, 70], 0),
            (110_931, vec![30, 60], 1),
            // The audio ends at frame 100 (86 % of the motion): the same.
            (100 * 16_000 / 15, vec![30, 60], 1),
            // Ending at frame 50, only 0 and 10 fit; 0 spans the missing
            // frame and 10 hears silence.
            (50 * 16_000 / 15, vec![], 6),
        ] {
            let mut starts = Vec::new();
            let funnel = cut(&timeline, &audio[..samples], &config, |w| {
                assert!(audio_start(w.start_frame as i64) + AUDIO_SAMPLES as i64 <= samples as i64);
                starts.push(w.start_frame)
            });
            assert_eq!(starts, kept, "{samples} samples");
            assert_eq!(funnel.audio_ended, ended, "{samples} samples");
            assert_eq!(funnel.no_extension, 1, "{samples} samples");
            assert_eq!(
                funnel.candidates,
                funnel.no_extension
                    + funnel.audio_ended
                    + funnel.missing_frames
                    + funnel.unstable_envelope
                    + funnel.stationary
                    + funnel.silence
                    + funnel.kept
            );
        }
    }

    #[test]
    fn the_envelope_is_the_wrists_box_in_arm_lengths() {
        let (timeline, audio) = constructed();
        let mut kept = Vec::new();
        cut(&timeline, &audio, &BuildConfig::default(), |w| kept.push(w));
        let w = kept.iter().find(|w| w.start_frame == 60).unwrap();
        // The pose faces +Z with spine3 at the origin, so the window frame is
        // the pose's own; the box is taken straight from the built poses.
        let mut expected = empty_bounds();
        for frame in &timeline[64..94] {
            let j = frame.unwrap();
            for p in [j[LEFT_WRIST], j[RIGHT_WRIST]] {
                for a in 0..3 {
                    expected[2 * a] = expected[2 * a].min(p[a] / ARM_LENGTH_M);
                    expected[2 * a + 1] = expected[2 * a + 1].max(p[a] / ARM_LENGTH_M);
                }
            }
        }
        for (got, want) in w.envelope.iter().zip(expected) {
            assert!(
                (*got as f64 - want).abs() < 1e-6,
                "{:?} vs {expected:?}",
                w.envelope
            );
        }
        // The swing moves the right wrist in x and y only.
        assert!(w.envelope[3] - w.envelope[2] > 0.2);
        // Stored wrists are the decoded ones, frame-major, left then right.
        let right_60 = timeline[60].unwrap()[RIGHT_WRIST];
        for a in 0..3 {
            assert!((w.wrists[3 + a] as f64 - right_60[a]).abs() < 1e-6);
        }
        assert_eq!(w.motion.len(), STORED * FEATURE_DIM);
        assert_eq!(w.wrists.len(), STORED * 6);
        assert_eq!(w.audio.len(), AUDIO_SAMPLES);
    }

    #[test]
    fn a_turned_and_moved_copy_gives_the_same_windows() {
        let (timeline, audio) = constructed();
        let turn = Rotation3::from_axis_angle(&Vector3::y_axis(), 2.2);
        let shift = Vector3::new(0.4, 1.1, -2.0);
        let turned: Vec<Option<Joints>> = timeline
            .iter()
            .map(|f| f.map(|j| j.map(|p| turn * p + shift)))
            .collect();
        let config = BuildConfig::default();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        assert_eq!(
            cut(&timeline, &audio, &config, |w| a.push(w)),
            cut(&turned, &audio, &config, |w| b.push(w))
        );
        for (x, y) in a.iter().zip(&b) {
            let worst = x
                .motion
                .iter()
                .zip(&y.motion)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "features differ by {worst}");
            assert!(x
                .envelope
                .iter()
                .zip(&y.envelope)
                .all(|(p, q)| (p - q).abs() < 1e-5));
            assert_eq!(x.audio, y.audio);
        }
    }
}
