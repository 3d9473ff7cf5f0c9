//! Speech plans and the gesture-like motion and speech-like audio they drive.
//!
//! A [`SpeechPlan`] is a timeline of voiced segments (with syllables) and
//! pauses, some of them long silent stretches. [`GestureTrack`] turns it
//! into upper-body motion in anatomical terms ([`Pose`]): small beats on
//! stressed syllables, strokes with preparation, stroke, hold and retraction,
//! with both hands or one, finger curls and torso lean. Between gestures the
//! body rests exactly still, so silent stretches are stationary.
//! [`speech_audio`] renders the same plan as harmonic bursts with syllable
//! envelopes, silent in the pauses. Everything is a pure function of a seed.

use std::f64::consts::PI;

use gestadapt_dataset::rng::SplitMix64;

/// One syllable of a voiced segment, in seconds from the start of the take.
#[derive(Clone, Debug, PartialEq)]
pub struct Syllable {
    pub start_s: f64,
    pub end_s: f64,
    /// Relative loudness in (0, 1]; stressed syllables are above 0.8.
    pub stress: f64,
    /// Fundamental frequency in Hz.
    pub f0_hz: f64,
}

/// A stretch of continuous speech.
#[derive(Clone, Debug, PartialEq)]
pub struct Segment {
    pub start_s: f64,
    pub end_s: f64,
    pub syllables: Vec<Syllable>,
}

/// Voiced segments separated by pauses, over `duration_s` seconds.
#[derive(Clone, Debug, PartialEq)]
pub struct SpeechPlan {
    pub duration_s: f64,
    pub segments: Vec<Segment>,
}

impl SpeechPlan {
    /// A plan of `duration_s` seconds: segments of 1–4 s at about 4.5
    /// syllables per second, pauses of 0.2–0.9 s, and now and then a silent
    /// stretch of 2.5–4.5 s (at least one, unless the take is too short). The take starts and ends with a short silence.
    pub fn new(duration_s: f64, rng: &mut SplitMix64) -> SpeechPlan {
        let f0_base = rng.range(105.0, 210.0);
        let mut segments = Vec::new();
        let mut t = rng.range(0.3, 0.8);
        let mut had_silence = false;
        while t < duration_s - 1.5 {
            let end = (t + rng.range(1.0, 4.0)).min(duration_s - 0.5);
            let mut syllables = Vec::new();
            let mut s = t;
            while s < end - 0.1 {
                let len = rng.range(0.16, 0.28).min(end - s);
                let stress = if rng.chance(0.3) {
                    rng.range(0.85, 1.0)
                } else {
                    rng.range(0.35, 0.75)
                };
                // Declination: f0 falls over the segment, stressed syllables rise.
                let fall = 1.0 - 0.15 * (s - t) / (end - t).max(1e-9);
                let f0_hz = f0_base * fall * (1.0 + 0.2 * (stress - 0.5));
                syllables.push(Syllable {
                    start_s: s,
                    end_s: s + len,
                    stress,
                    f0_hz,
                });
                s += len + rng.range(0.0, 0.06);
            }
            segments.push(Segment {
                start_s: t,
                end_s: end,
                syllables,
            });
            // At least one silent stretch per take, past its middle.
            let long = rng.chance(0.15) || (!had_silence && end > duration_s / 2.0);
            had_silence |= long;
            t = end
                + if long {
                    rng.range(2.5, 4.5)
                } else {
                    rng.range(0.2, 0.9)
                };
        }
        SpeechPlan {
            duration_s,
            segments,
        }
    }

    /// Share of the duration inside voiced segments, in [0, 1].
    pub fn voiced_share(&self) -> f64 {
        let voiced: f64 = self.segments.iter().map(|s| s.end_s - s.start_s).sum();
        voiced / self.duration_s
    }
}

/// Left or right.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    Left,
    Right,
}

/// One arm and hand, in degrees, relative to the torso.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Arm {
    /// Elevation of the upper arm away from the body in the frontal plane:
    /// 0 hanging down, 90 horizontal (the T-pose).
    pub shoulder_abduction: f64,
    /// Forward swing of the upper arm: 0 at the side, 90 pointing ahead.
    pub shoulder_flexion: f64,
    /// Elbow bend: 0 straight.
    pub elbow_flexion: f64,
    /// Wrist bend towards the palm (negative: extension).
    pub wrist_flexion: f64,
    /// Wrist deviation towards the thumb (negative: towards the little finger).
    pub wrist_deviation: f64,
    /// Curl of each finger joint: 0 flat, 90 a fist.
    pub finger_curl: f64,
}

/// The upper body in anatomical terms, degrees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub left: Arm,
    pub right: Arm,
    /// Forward lean of the whole torso, spread over the spine joints.
    pub torso_lean: f64,
    /// Rotation of the torso towards the subject's left (about the vertical).
    pub torso_twist: f64,
    /// Forward nod of the head.
    pub head_nod: f64,
}

/// Arms relaxed at the sides, fingers slightly curled.
pub const REST_ARM: Arm = Arm {
    shoulder_abduction: 8.0,
    shoulder_flexion: 4.0,
    elbow_flexion: 14.0,
    wrist_flexion: 5.0,
    wrist_deviation: 0.0,
    finger_curl: 18.0,
};

impl Pose {
    pub const REST: Pose = Pose {
        left: REST_ARM,
        right: REST_ARM,
        torso_lean: 2.0,
        torso_twist: 0.0,
        head_nod: 0.0,
    };

    pub fn arm(&self, side: Side) -> &Arm {
        match side {
            Side::Left => &self.left,
            Side::Right => &self.right,
        }
    }

    /// The left-right mirror image: the arms swap, the twist reverses.
    pub fn mirrored(&self) -> Pose {
        Pose {
            left: self.right,
            right: self.left,
            torso_twist: -self.torso_twist,
            ..*self
        }
    }
}

/// A change of one arm (degrees, added to the rest pose) at full strength.
#[derive(Clone, Copy, Debug, PartialEq)]
struct ArmDelta([f64; 6]);

impl ArmDelta {
    fn apply(&self, arm: &mut Arm, weight: f64) {
        let d = self.0.map(|x| x * weight);
        arm.shoulder_abduction += d[0];
        arm.shoulder_flexion += d[1];
        arm.elbow_flexion += d[2];
        arm.wrist_flexion += d[3];
        arm.wrist_deviation += d[4];
        arm.finger_curl += d[5];
    }
}

/// One gesture: a smooth rise (preparation) from `start_s` to `peak_s`,
/// a hold to `hold_end_s`, and a retraction to `end_s`.
#[derive(Clone, Debug, PartialEq)]
struct Gesture {
    start_s: f64,
    peak_s: f64,
    hold_end_s: f64,
    end_s: f64,
    left: Option<ArmDelta>,
    right: Option<ArmDelta>,
    lean: f64,
    twist: f64,
    nod: f64,
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Gesture {
    /// Strength in [0, 1] at time `t` (seconds).
    fn weight(&self, t: f64) -> f64 {
        if t <= self.start_s || t >= self.end_s {
            0.0
        } else if t < self.peak_s {
            smoothstep((t - self.start_s) / (self.peak_s - self.start_s))
        } else if t <= self.hold_end_s {
            1.0
        } else {
            1.0 - smoothstep((t - self.hold_end_s) / (self.end_s - self.hold_end_s))
        }
    }
}

/// Which hands a gesture uses: both most of the time, else one.
fn hands(rng: &mut SplitMix64) -> (bool, bool) {
    let u = rng.unit();
    if u < 0.5 {
        (true, true)
    } else if u < 0.75 {
        (false, true)
    } else {
        (true, false)
    }
}

/// The gestures of one take, driven by its speech plan.
#[derive(Clone, Debug)]
pub struct GestureTrack {
    gestures: Vec<Gesture>,
    /// Idle sway (breathing-like, degrees and Hz) per side: amplitude,
    /// frequency, phase.
    idle: [(f64, f64, f64); 2],
    /// Stationary stretches (seconds): inside them the idle sway is off, so
    /// with no gesture active the body is exactly still.
    still: Vec<(f64, f64)>,
}

/// Ramp of the idle sway at the edges of a stationary stretch, seconds.
const STILL_RAMP_S: f64 = 0.3;
/// Latest a retraction can run past the end of its segment, seconds.
const RETRACTION_TAIL_S: f64 = 0.9;
/// Earliest a preparation can start before its segment, seconds.
const PREPARATION_LEAD_S: f64 = 0.7;

impl GestureTrack {
    /// Per voiced segment one of: a stroke (large, 45%), beats on the
    /// stressed syllables (35%), or nothing (20%; never for the first
    /// segment, so every take with speech moves). Pauses and silent
    /// stretches get no gestures beyond a retraction running into them.
    pub fn new(plan: &SpeechPlan, rng: &mut SplitMix64) -> GestureTrack {
        let mut gestures = Vec::new();
        for (k, segment) in plan.segments.iter().enumerate() {
            let u = rng.unit();
            let u = if k == 0 { u * 0.8 } else { u };
            if u < 0.45 {
                // Preparation before the stressed syllable, stroke on it, hold, retraction.
                let stressed = segment
                    .syllables
                    .iter()
                    .find(|s| s.stress > 0.8)
                    .or(segment.syllables.first());
                let Some(stroke) = stressed else { continue };
                let (l, r) = hands(rng);
                let mut delta = || {
                    ArmDelta([
                        rng.range(10.0, 45.0),
                        rng.range(25.0, 65.0),
                        rng.range(35.0, 80.0),
                        rng.range(-25.0, 15.0),
                        rng.range(-10.0, 10.0),
                        rng.range(-18.0, 50.0),
                    ])
                };
                let left = l.then(&mut delta);
                let right = r.then(&mut delta);
                let start = (stroke.start_s - rng.range(0.3, 0.6))
                    .max(segment.start_s - 0.3)
                    .max(0.0);
                let peak = stroke.end_s;
                let hold_end = (peak + rng.range(0.2, 1.2)).min(segment.end_s.max(peak + 0.1));
                let end = (hold_end + rng.range(0.4, 0.8)).min(plan.duration_s);
                gestures.push(Gesture {
                    start_s: start,
                    peak_s: peak,
                    hold_end_s: hold_end.min(end),
                    end_s: end,
                    left,
                    right,
                    lean: rng.range(-2.0, 8.0),
                    twist: rng.range(-10.0, 10.0),
                    nod: rng.range(-5.0, 8.0),
                });
            } else if u < 0.8 {
                // Beats: a raised base posture over the segment with small
                // flicks on the stressed syllables.
                let (l, r) = hands(rng);
                let base = ArmDelta([
                    rng.range(5.0, 20.0),
                    rng.range(15.0, 35.0),
                    rng.range(40.0, 70.0),
                    0.0,
                    0.0,
                    rng.range(0.0, 20.0),
                ]);
                gestures.push(Gesture {
                    start_s: (segment.start_s - 0.3).max(0.0),
                    peak_s: segment.start_s,
                    hold_end_s: segment.end_s,
                    end_s: (segment.end_s + 0.5).min(plan.duration_s),
                    left: l.then_some(base),
                    right: r.then_some(base),
                    lean: 0.0,
                    twist: 0.0,
                    nod: 0.0,
                });
                for syllable in segment.syllables.iter().filter(|s| s.stress > 0.6) {
                    let a = syllable.stress;
                    let beat = ArmDelta([0.0, 8.0 * a, 12.0 * a, 14.0 * a, 0.0, 10.0 * a]);
                    gestures.push(Gesture {
                        start_s: syllable.start_s - 0.08,
                        peak_s: syllable.start_s + 0.04,
                        hold_end_s: syllable.start_s + 0.06,
                        end_s: syllable.end_s + 0.1,
                        left: l.then_some(beat),
                        right: r.then_some(beat),
                        lean: 0.0,
                        twist: 0.0,
                        nod: 3.0 * a,
                    });
                }
            }
        }
        // The silent stretches (and the leading and trailing silence) minus
        // the gestures running into them are stationary.
        let mut still = Vec::new();
        let mut previous_end = -RETRACTION_TAIL_S;
        let starts = plan
            .segments
            .iter()
            .map(|s| s.start_s)
            .chain([plan.duration_s + PREPARATION_LEAD_S]);
        for (k, next_start) in starts.enumerate() {
            let a = previous_end + RETRACTION_TAIL_S + STILL_RAMP_S;
            let b = next_start - PREPARATION_LEAD_S - STILL_RAMP_S;
            if b - a > 0.2 {
                still.push((a, b));
            }
            if let Some(segment) = plan.segments.get(k) {
                previous_end = segment.end_s;
            }
        }
        let mut idle = || {
            (
                rng.range(1.0, 2.5),
                rng.range(0.15, 0.35),
                rng.range(0.0, 2.0 * PI),
            )
        };
        let idle = [idle(), idle()];
        GestureTrack {
            gestures,
            idle,
            still,
        }
    }

    /// Strength of the idle sway at `t`: 0 inside stationary stretches,
    /// ramping to 1 over [`STILL_RAMP_S`] outside them.
    fn idle_weight(&self, t: f64) -> f64 {
        self.still
            .iter()
            .map(|&(a, b)| {
                if t < a {
                    smoothstep((a - t) / STILL_RAMP_S)
                } else if t > b {
                    smoothstep((t - b) / STILL_RAMP_S)
                } else {
                    0.0
                }
            })
            .fold(1.0, f64::min)
    }

    /// The stationary stretches, seconds.
    pub fn stationary(&self) -> &[(f64, f64)] {
        &self.still
    }

    /// The pose at time `t` seconds: rest plus every active gesture.
    pub fn pose(&self, t: f64) -> Pose {
        let mut pose = Pose::REST;
        let w = self.idle_weight(t);
        if w > 0.0 {
            for (arm, (amp, hz, phase)) in
                [&mut pose.left, &mut pose.right].into_iter().zip(self.idle)
            {
                let x = w * amp * (2.0 * PI * hz * t + phase).sin();
                arm.shoulder_flexion += x;
                arm.elbow_flexion += 1.5 * x;
            }
            pose.torso_lean += w * 0.5 * (2.0 * PI * 0.25 * t).sin();
        }
        for g in &self.gestures {
            let w = g.weight(t);
            if w == 0.0 {
                continue;
            }
            if let Some(d) = &g.left {
                d.apply(&mut pose.left, w);
            }
            if let Some(d) = &g.right {
                d.apply(&mut pose.right, w);
            }
            pose.torso_lean += g.lean * w;
            pose.torso_twist += g.twist * w;
            pose.head_nod += g.nod * w;
        }
        for arm in [&mut pose.left, &mut pose.right] {
            arm.shoulder_abduction = arm.shoulder_abduction.clamp(0.0, 100.0);
            arm.shoulder_flexion = arm.shoulder_flexion.clamp(-20.0, 110.0);
            arm.elbow_flexion = arm.elbow_flexion.clamp(0.0, 140.0);
            arm.finger_curl = arm.finger_curl.clamp(0.0, 90.0);
        }
        pose
    }
}

/// Speech-like mono audio for `plan` at `rate_hz`: per syllable a harmonic
/// burst (f0 and five overtones with a falling spectrum) plus a little
/// low-passed noise, under a raised-cosine envelope scaled by stress; exact
/// zeros outside syllables. Samples in [-1, 1] (peak about 0.5);
/// `round(duration_s · rate_hz)` of them.
pub fn speech_audio(plan: &SpeechPlan, rate_hz: u32, rng: &mut SplitMix64) -> Vec<f32> {
    let n = (plan.duration_s * rate_hz as f64).round() as usize;
    let mut out = vec![0f32; n];
    let dt = 1.0 / rate_hz as f64;
    let mut noise = 0.0f64;
    for syllable in plan.segments.iter().flat_map(|s| &s.syllables) {
        let first = (syllable.start_s * rate_hz as f64).ceil() as usize;
        let last = ((syllable.end_s * rate_hz as f64) as usize).min(n);
        let len = syllable.end_s - syllable.start_s;
        let mut phase = rng.unit() * 2.0 * PI;
        for (i, sample) in out.iter_mut().enumerate().take(last).skip(first) {
            let t = i as f64 * dt - syllable.start_s;
            let envelope = 0.5 - 0.5 * (2.0 * PI * t / len).cos();
            // Slight pitch glide within the syllable.
            let f0 = syllable.f0_hz * (1.0 + 0.05 * (t / len - 0.5));
            phase += 2.0 * PI * f0 * dt;
            let mut voiced = 0.0;
            for h in 1..=6 {
                voiced += (h as f64 * phase).sin() / h as f64;
            }
            noise = 0.7 * noise + 0.3 * rng.range(-1.0, 1.0);
            let x = envelope * syllable.stress * (0.2 * voiced + 0.1 * noise);
            *sample = x.clamp(-1.0, 1.0) as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_have_speech_and_pauses_and_are_deterministic() {
        let a = SpeechPlan::new(30.0, &mut SplitMix64::new(7));
        let b = SpeechPlan::new(30.0, &mut SplitMix64::new(7));
        let c = SpeechPlan::new(30.0, &mut SplitMix64::new(8));
        assert_eq!(a, b);
        assert_ne!(a, c);
        let share = a.voiced_share();
        assert!(share > 0.4 && share < 0.95, "voiced share {share}");
        for pair in a.segments.windows(2) {
            assert!(pair[1].start_s > pair[0].end_s);
        }
        let syllables: usize = a.segments.iter().map(|s| s.syllables.len()).sum();
        let rate = syllables as f64 / (share * 30.0);
        assert!(rate > 3.0 && rate < 6.5, "{rate} syllables/s");
    }

    #[test]
    fn gestures_start_and_end_at_rest_and_mirror_swaps_arms() {
        let mut rng = SplitMix64::new(3);
        let plan = SpeechPlan::new(20.0, &mut rng);
        let track = GestureTrack::new(&plan, &mut rng);
        assert!(!track.stationary().is_empty());
        let (a, b) = track.stationary()[0];
        assert_eq!(track.pose(a), track.pose(b));
        assert_eq!(track.pose(a), Pose::REST);
        let moved = (0..200).any(|i| track.pose(i as f64 * 0.1) != Pose::REST);
        assert!(moved);
        let p = track.pose(5.0);
        assert_eq!(p.mirrored().left, p.right);
        assert_eq!(p.mirrored().mirrored(), p);
    }

    #[test]
    fn audio_is_silent_in_pauses_and_bounded() {
        let mut rng = SplitMix64::new(5);
        let plan = SpeechPlan::new(10.0, &mut rng);
        let audio = speech_audio(&plan, 16_000, &mut rng);
        assert_eq!(audio.len(), 160_000);
        assert!(audio.iter().all(|x| x.abs() <= 1.0));
        let first = plan.segments[0].start_s;
        assert!(audio[..(first * 16_000.0) as usize]
            .iter()
            .all(|&x| x == 0.0));
        assert!(audio.iter().any(|x| x.abs() > 0.1));
    }
}
