//! The commander: frames in, joint commands out at the control rate, each
//! at its playback time, with the deadlines kept and measured.
//!
//! Playback time: tick i of the stream plays at t = (i − B)/rate seconds of
//! speech time, B the ticks of the blend in; the speech's first sample is
//! t = 0. The first command goes out as soon as the first tick of the first
//! window is retargeted, so speech time 0 plays B/rate seconds later: the
//! blend in, at least `blend_s`, is also the slack that later windows have
//! on their deadlines (a window is due one frame before its first frame,
//! when the ticks between the windows need it).

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use gestadapt_dataset::metrics::FPS;
use gestadapt_dataset::shard::TARGET;
use gestadapt_learning::sample::sampler::Method;
use gestadapt_robots::solve::{Follow, Retargeter};
use gestadapt_robots::targets::{Converter, FrameTarget, Resampling};
use gestadapt_robots::workspace::{NormalisedBox, WorkspaceBox};
use serde::Serialize;

use super::speech::Speech;
use super::{blend, Clock, Event, LiveError, Plan};

/// Where a tick is in the stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase {
    BlendIn,
    Gesture,
    BlendOut,
}

/// One message of the stream: a line of stdout, a UDP datagram.
#[derive(Debug, Serialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Message<'a> {
    Start {
        robot: &'a str,
        joints: &'a [String],
        rate_hz: f64,
        blend_in_ticks: usize,
        /// Wall-clock time (Unix seconds) at which speech time 0 plays;
        /// `null` with a virtual clock.
        t0_unix_s: Option<f64>,
    },
    Tick {
        tick: usize,
        /// Playback time, seconds of speech time.
        t: f64,
        phase: Phase,
        /// The pose of the tick before, held: its window was late.
        held: bool,
        q: &'a [f64],
    },
    End {
        summary: &'a Summary,
    },
}

/// When one window's stages happened, seconds since reading began.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindowTiming {
    pub window: usize,
    /// Its speech was known.
    pub audio_available_s: f64,
    /// Generated.
    pub generated_s: f64,
    pub generate_s: f64,
    /// Its first tick was retargeted and emitted (`null`: none was).
    pub first_tick_retargeted_s: Option<f64>,
    pub first_tick_emitted_s: Option<f64>,
    /// Its ticks held because it was late.
    pub held_ticks: usize,
}

/// What a live run did.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub robot: String,
    pub joints: Vec<String>,
    pub rate_hz: f64,
    pub clock: Clock,
    pub lookahead_s: Option<f64>,
    pub sampler: Method,
    /// Denoiser calls per window.
    pub steps: usize,
    pub guidance: f64,
    pub seed: u64,
    /// Speech heard, seconds.
    pub speech_s: f64,
    pub frames: usize,
    pub windows: usize,
    pub blend_in_ticks: usize,
    pub gesture_ticks: usize,
    pub blend_out_ticks: usize,
    pub ticks: usize,
    /// Deadline misses: gesture ticks whose window was not ready at their
    /// playback time (the pose before held).
    pub held_ticks: usize,
    /// Windows with at least one held tick.
    pub late_windows: usize,
    /// Joint values outside their range, steps faster than the velocity
    /// limit (tick × joint) over the whole stream. Must be 0.
    pub range_violations: usize,
    pub velocity_violations: usize,
    /// First command out after the first window's speech was known, s.
    pub time_to_first_command_s: Option<f64>,
    /// Speech time 0 plays this long after the first window's speech was
    /// known, s (a speaking robot delays its voice by it).
    pub playback_delay_s: Option<f64>,
    pub generate_s_mean: f64,
    pub generate_s_max: f64,
    /// Generation time over speech time: below 1 keeps up.
    pub real_time_factor: f64,
    /// Latest a command went out after its playback time, ms (wall clock).
    pub late_emission_ms_max: f64,
    /// Retargeting of one gesture tick (its QPs), µs.
    pub retarget_us_mean: f64,
    pub retarget_us_max: f64,
    pub per_window: Vec<WindowTiming>,
    /// Why generation stopped early, when it did.
    pub error: Option<String>,
}

/// Joint values may pass their limits by this much (rounding in q + Δq).
const LIMIT_TOLERANCE: f64 = 1e-9;

/// The commander's view of the motion: the targets known so far.
struct Track {
    targets: Vec<FrameTarget>,
    converter: Converter,
    total: Option<usize>,
    failed: Option<String>,
    /// The generator is gone without saying why.
    gone: bool,
    timings: Vec<WindowTiming>,
    generate_s: Vec<f64>,
    /// Held ticks of windows not generated yet, by window.
    pending: BTreeMap<usize, usize>,
}

impl Track {
    /// A tick of window `w` was held before the window came.
    fn pending_held(&mut self, w: usize) {
        *self.pending.entry(w).or_default() += 1;
    }

    fn absorb(&mut self, event: Event, origin: Instant) {
        match event {
            Event::Window {
                index,
                frames,
                available,
                generated,
            } => {
                let name = format!("live window {index}");
                for frame in &frames {
                    let at = self.targets.len();
                    match self.converter.frame(frame, at, Path::new(&name)) {
                        Ok(target) => self.targets.push(target),
                        Err(e) => {
                            self.failed = Some(e.to_string());
                            return;
                        }
                    }
                }
                let since = |t: Instant| t.duration_since(origin).as_secs_f64();
                let generate_s = generated.duration_since(available).as_secs_f64();
                self.generate_s.push(generate_s);
                self.timings.push(WindowTiming {
                    window: index,
                    audio_available_s: since(available),
                    generated_s: since(generated),
                    generate_s,
                    first_tick_retargeted_s: None,
                    first_tick_emitted_s: None,
                    held_ticks: 0,
                });
            }
            Event::Ended { frames } => {
                self.targets.truncate(frames);
                self.total = Some(frames);
            }
            Event::Failed(message) => self.failed = Some(message),
        }
    }

    /// Tick `k` can be retargeted now.
    fn ready(&self, k: usize, at: &Resampling) -> bool {
        match self.total {
            Some(frames) => k < at.ticks(frames),
            None => self.targets.len() >= at.frames_needed(k),
        }
    }

    /// No tick from `k` on will ever be.
    fn over(&self, k: usize, at: &Resampling) -> bool {
        self.failed.is_some()
            || (self.gone && !self.ready(k, at))
            || matches!(self.total, Some(frames) if k >= at.ticks(frames))
    }

    /// Waits for tick `k` until `deadline` (forever without one).
    fn wait(
        &mut self,
        k: usize,
        at: &Resampling,
        rx: &Receiver<Event>,
        deadline: Option<Instant>,
        origin: Instant,
    ) {
        while !self.ready(k, at) && !self.over(k, at) {
            let event = match deadline {
                None => rx.recv().map_err(|_| RecvTimeoutError::Disconnected),
                Some(d) => rx.recv_timeout(d.saturating_duration_since(Instant::now())),
            };
            match event {
                Ok(event) => self.absorb(event, origin),
                Err(RecvTimeoutError::Timeout) => return,
                Err(RecvTimeoutError::Disconnected) => {
                    self.gone = true;
                    if self.failed.is_none() && self.total.is_none() {
                        self.failed = Some("the generator stopped".into());
                    }
                }
            }
        }
    }
}

/// The window of the frame tick `k` starts from.
fn window_of(k: usize, at: &Resampling) -> usize {
    at.frame(k) / TARGET
}

/// Emits ticks and counts their limits.
struct Emitter<'s, 'p> {
    sink: &'s mut dyn FnMut(&Message) -> std::io::Result<()>,
    plan: &'p Plan<'p>,
    clock: Clock,
    /// Playback instant of speech time 0 (wall clock).
    t0: Option<Instant>,
    blend_in: usize,
    ticks: usize,
    last: Option<Vec<f64>>,
    range_violations: usize,
    velocity_violations: usize,
    late_ms: f64,
    first_at: Option<Instant>,
}

impl Emitter<'_, '_> {
    /// Sends tick `self.ticks` at its playback time; returns when it went out.
    fn emit(&mut self, q: &[f64], phase: Phase, held: bool) -> std::io::Result<Instant> {
        let rate = self.plan.rate_hz;
        let t = (self.ticks as f64 - self.blend_in as f64) / rate;
        if let (Clock::Wall, Some(t0)) = (self.clock, self.t0) {
            let due = if t >= 0.0 {
                t0 + Duration::from_secs_f64(t)
            } else {
                t0.checked_sub(Duration::from_secs_f64(-t)).unwrap_or(t0)
            };
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            } else {
                self.late_ms = self.late_ms.max((now - due).as_secs_f64() * 1e3);
            }
        }
        let profile = self.plan.profile;
        for (j, v) in profile.kinematics.variables().iter().enumerate() {
            if q[j] < v.lower - LIMIT_TOLERANCE || q[j] > v.upper + LIMIT_TOLERANCE {
                self.range_violations += 1;
            }
            if let Some(last) = &self.last {
                if (q[j] - last[j]).abs() > profile.velocity[j] / rate + LIMIT_TOLERANCE {
                    self.velocity_violations += 1;
                }
            }
        }
        (self.sink)(&Message::Tick {
            tick: self.ticks,
            t,
            phase,
            held,
            q,
        })?;
        let now = Instant::now();
        self.first_at.get_or_insert(now);
        self.ticks += 1;
        self.last = Some(q.to_vec());
        Ok(now)
    }
}

/// The robot boxes of the plan's windows, checked once.
fn robot_boxes(plan: &Plan) -> Result<Vec<WorkspaceBox>, LiveError> {
    let normalised: Vec<[f64; 6]> = match &plan.workspaces {
        gestadapt_learning::sample::Workspaces::All(b) => vec![b.bounds()],
        gestadapt_learning::sample::Workspaces::PerWindow(boxes) => {
            boxes.iter().map(|b| b.bounds()).collect()
        }
    };
    // Through f32, as a motion file stores its box: `retarget` of `sample`'s
    // output follows exactly these bounds.
    normalised
        .into_iter()
        .map(|b| {
            let stored = b.map(|v| f64::from(v as f32));
            Ok(WorkspaceBox::checked(
                NormalisedBox::new(stored)?,
                plan.profile,
            )?)
        })
        .collect()
}

/// Runs the commander until the track is played; see the module doc.
pub(crate) fn command(
    plan: &Plan,
    speech: &Speech,
    rx: Receiver<Event>,
    sink: &mut dyn FnMut(&Message) -> std::io::Result<()>,
) -> Result<Summary, LiveError> {
    let profile = plan.profile;
    let boxes = robot_boxes(plan)?;
    let box_of = |k: usize, at: &Resampling| &boxes[window_of(k, at).min(boxes.len() - 1)];
    let at = Resampling {
        fps: FPS,
        rate_hz: plan.rate_hz,
    };
    let period_s = 1.0 / plan.rate_hz;
    let origin = speech.started;
    let mut track = Track {
        targets: Vec::new(),
        converter: Converter::default(),
        total: None,
        failed: None,
        gone: false,
        timings: Vec::new(),
        generate_s: Vec::new(),
        pending: BTreeMap::new(),
    };
    let mut retargeter = Retargeter::new(profile);
    let mut follow = Follow::new(profile);
    let joints: Vec<String> = profile
        .kinematics
        .variables()
        .iter()
        .map(|v| v.name.clone())
        .collect();
    let mut emitter = Emitter {
        sink,
        plan,
        clock: plan.clock,
        t0: None,
        blend_in: 0,
        ticks: 0,
        last: None,
        range_violations: 0,
        velocity_violations: 0,
        late_ms: 0.0,
        first_at: None,
    };
    let mut held_ticks = 0;
    let mut retarget_us: Vec<f64> = Vec::new();
    // The first tick: its pose decides the blend in.
    track.wait(0, &at, &rx, None, origin);
    if track.over(0, &at) && track.failed.is_none() {
        return Err(LiveError::NoSpeech);
    }
    let mut gesture_ticks = 0;
    let mut blend_out_ticks = 0;
    if !track.over(0, &at) {
        let qp_error = |e: gestadapt_robots::qp::QpError| format!("the QP failed at tick 0: {e}");
        let started = Instant::now();
        match retargeter.follow(
            &mut follow,
            &at.target(&track.targets, 0),
            period_s,
            Some(box_of(0, &at)),
        ) {
            Ok(_) => retarget_us.push(started.elapsed().as_secs_f64() * 1e6),
            Err(e) => track.failed = Some(qp_error(e)),
        }
    }
    if track.failed.is_none() {
        let retargeted = Instant::now();
        let first = follow.q.clone();
        let n = blend::ticks(
            &profile.neutral,
            &first,
            &profile.velocity,
            plan.rate_hz,
            plan.blend_s,
        );
        emitter.blend_in = n;
        let now = Instant::now();
        emitter.t0 = Some(now + Duration::from_secs_f64(n as f64 * period_s));
        let t0_unix_s = match plan.clock {
            Clock::Wall => Some(
                (SystemTime::now() + Duration::from_secs_f64(n as f64 * period_s))
                    .duration_since(UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64()),
            ),
            Clock::Virtual => None,
        };
        (emitter.sink)(&Message::Start {
            robot: &profile.name,
            joints: &joints,
            rate_hz: plan.rate_hz,
            blend_in_ticks: n,
            t0_unix_s,
        })?;
        let mut q = Vec::new();
        for i in 0..n {
            blend::at(&profile.neutral, &first, i, n, &mut q);
            emitter.emit(&q, Phase::BlendIn, false)?;
        }
        let emitted = emitter.emit(&first, Phase::Gesture, false)?;
        if let Some(timing) = track.timings.first_mut() {
            timing.first_tick_retargeted_s = Some(retargeted.duration_since(origin).as_secs_f64());
            timing.first_tick_emitted_s = Some(emitted.duration_since(origin).as_secs_f64());
        }
        gesture_ticks = 1;
        let mut k = 1;
        loop {
            let deadline = match plan.clock {
                Clock::Wall => emitter
                    .t0
                    .map(|t0| t0 + Duration::from_secs_f64(k as f64 * period_s)),
                Clock::Virtual => None,
            };
            track.wait(k, &at, &rx, deadline, origin);
            if track.over(k, &at) {
                break;
            }
            let w = window_of(k, &at);
            let held = !track.ready(k, &at);
            let mut retargeted = None;
            if held {
                follow.hold();
                held_ticks += 1;
                // The miss is the window holding the last frame the tick needs.
                let late = (at.frames_needed(k) - 1) / TARGET;
                if let Some(timing) = track.timings.get_mut(late) {
                    timing.held_ticks += 1;
                } else {
                    // Not generated yet: counted when it is.
                    track.pending_held(late);
                }
            } else {
                let target = at.target(&track.targets, k);
                let started = Instant::now();
                if let Err(e) =
                    retargeter.follow(&mut follow, &target, period_s, Some(box_of(k, &at)))
                {
                    track.failed = Some(format!("the QP failed at gesture tick {k}: {e}"));
                    break;
                }
                let now = Instant::now();
                retarget_us.push((now - started).as_secs_f64() * 1e6);
                retargeted = Some(now);
            }
            let emitted = emitter.emit(&follow.q, Phase::Gesture, held)?;
            gesture_ticks += 1;
            if let (Some(retargeted), Some(timing)) = (retargeted, track.timings.get_mut(w)) {
                if timing.first_tick_retargeted_s.is_none() {
                    timing.first_tick_retargeted_s =
                        Some(retargeted.duration_since(origin).as_secs_f64());
                    timing.first_tick_emitted_s =
                        Some(emitted.duration_since(origin).as_secs_f64());
                }
            }
            k += 1;
        }
        // Back to the neutral pose.
        let last = follow.q.clone();
        let n = blend::ticks(
            &last,
            &profile.neutral,
            &profile.velocity,
            plan.rate_hz,
            plan.blend_s,
        );
        for i in 1..=n {
            blend::at(&last, &profile.neutral, i, n, &mut q);
            emitter.emit(&q, Phase::BlendOut, false)?;
        }
        blend_out_ticks = n;
    }
    // Late windows generated after their ticks were held.
    for (w, count) in std::mem::take(&mut track.pending) {
        if let Some(timing) = track.timings.get_mut(w) {
            timing.held_ticks += count;
        }
    }
    let first_available = track.timings.first().map(|t| t.audio_available_s);
    let since = |t: Instant| t.duration_since(origin).as_secs_f64();
    let speech_s = track.total.map_or(track.targets.len(), |f| f) as f64 / FPS;
    let generate_total: f64 = track.generate_s.iter().sum();
    let settings = &plan.settings;
    let summary = Summary {
        robot: profile.name.clone(),
        joints,
        rate_hz: plan.rate_hz,
        clock: plan.clock,
        lookahead_s: plan.lookahead_s,
        sampler: settings.method,
        steps: settings.schedule(plan.sampler.steps()).len(),
        guidance: settings.guidance,
        seed: plan.seed,
        speech_s,
        frames: track.total.unwrap_or(track.targets.len()),
        windows: track.timings.len(),
        blend_in_ticks: emitter.blend_in,
        gesture_ticks,
        blend_out_ticks,
        ticks: emitter.ticks,
        held_ticks,
        late_windows: track.timings.iter().filter(|t| t.held_ticks > 0).count(),
        range_violations: emitter.range_violations,
        velocity_violations: emitter.velocity_violations,
        time_to_first_command_s: emitter
            .first_at
            .zip(first_available)
            .map(|(t, a)| since(t) - a),
        playback_delay_s: emitter.t0.zip(first_available).map(|(t, a)| since(t) - a),
        generate_s_mean: generate_total / track.generate_s.len().max(1) as f64,
        generate_s_max: track.generate_s.iter().copied().fold(0.0, f64::max),
        real_time_factor: if speech_s > 0.0 {
            generate_total / speech_s
        } else {
            0.0
        },
        late_emission_ms_max: emitter.late_ms,
        retarget_us_mean: retarget_us.iter().sum::<f64>() / retarget_us.len().max(1) as f64,
        retarget_us_max: retarget_us.iter().copied().fold(0.0, f64::max),
        per_window: track.timings,
        error: track.failed,
    };
    (emitter.sink)(&Message::End { summary: &summary })?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    use gestadapt_dataset::features::{encode, FEATURE_DIM};
    use gestadapt_dataset::skeleton::{JOINT_COUNT, LEFT_SHOULDER, NECK, PARENTS, RIGHT_SHOULDER};
    use gestadapt_learning::model::config::Config;
    use gestadapt_learning::sample::sampler::Sampler;
    use gestadapt_learning::sample::{Frame, Workspaces};
    use gestadapt_robots::profile::Profile;
    use nalgebra::Vector3;

    fn demo() -> Profile {
        Profile::demo()
    }

    /// Frame `t` of a slow two-handed swing, facing +Z.
    fn frame(t: f64) -> Frame {
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let a = j as f64 + 0.4 * (t * 0.8).sin();
            joints[j] = joints[p] + Vector3::new(0.1 * a.sin(), -0.05, 0.1 + 0.02 * a.cos());
        }
        joints[LEFT_SHOULDER] = joints[NECK] + Vector3::new(0.2, -0.05, 0.0);
        joints[RIGHT_SHOULDER] = joints[NECK] + Vector3::new(-0.2, -0.05, 0.0);
        let f: [f64; FEATURE_DIM] = encode(&joints).unwrap();
        f.map(|v| v as f32)
    }

    fn window(index: usize) -> Event {
        Event::Window {
            index,
            frames: (0..TARGET)
                .map(|i| frame((index * TARGET + i) as f64 / FPS))
                .collect(),
            available: Instant::now(),
            generated: Instant::now(),
        }
    }

    /// Window 1 comes a second after its first tick was due: the stream
    /// holds the last pose (never stopping: every tick goes out, at its
    /// time), counts the misses against window 1, and moves on from the
    /// held pose within the velocity limits when the window comes.
    #[test]
    fn a_late_window_holds_the_pose_and_the_stream_goes_on() {
        let profile = demo();
        let sampler = Sampler::untrained(
            &Config::preset("tiny").unwrap(),
            0,
            &candle_core::Device::Cpu,
        )
        .unwrap();
        let plan = Plan {
            profile: &profile,
            sampler: &sampler,
            representation: gestadapt_learning::model::config::Representation::Factorised,
            settings: gestadapt_learning::sample::sampler::Settings::paper(500),
            history: None,
            workspaces: Workspaces::All(
                NormalisedBox::new([-2.0, 2.0, -2.0, 2.0, -2.0, 2.0]).unwrap(),
            ),
            seed: 0,
            rate_hz: 50.0,
            lookahead_s: None,
            clock: Clock::Wall,
            blend_s: 0.1,
        };
        let speech = Speech::new();
        let (tx, rx) = mpsc::channel();
        tx.send(window(0)).unwrap();
        let feeder = std::thread::spawn(move || {
            // Window 0 covers the ticks to 1.94 s after its blend in; this
            // one comes at 3 s.
            std::thread::sleep(Duration::from_secs(3));
            tx.send(window(1)).unwrap();
            tx.send(Event::Ended { frames: 2 * TARGET }).unwrap();
        });
        let mut ticks: Vec<(usize, f64, Phase, bool, Vec<f64>)> = Vec::new();
        let mut sink = |m: &Message| {
            if let Message::Tick {
                tick,
                t,
                phase,
                held,
                q,
            } = m
            {
                ticks.push((*tick, *t, *phase, *held, q.to_vec()));
            }
            Ok(())
        };
        let summary = command(&plan, &speech, rx, &mut sink).unwrap();
        feeder.join().unwrap();
        assert!(summary.error.is_none(), "{:?}", summary.error);
        // 60 frames at 15 Hz, ticks at 50 Hz up to the last frame.
        assert_eq!(summary.gesture_ticks, 197);
        assert_eq!(summary.ticks, ticks.len());
        assert!(summary.held_ticks >= 20, "{} held", summary.held_ticks);
        assert_eq!(summary.late_windows, 1);
        assert_eq!(summary.per_window[1].held_ticks, summary.held_ticks);
        assert_eq!(summary.range_violations + summary.velocity_violations, 0);
        let held: Vec<_> = ticks.iter().filter(|t| t.3).collect();
        assert_eq!(held.len(), summary.held_ticks);
        // The held ticks are one run, all of one pose, that of the tick before.
        let first = ticks.iter().position(|t| t.3).unwrap();
        assert!(ticks[first..first + held.len()].iter().all(|t| t.3));
        for t in &ticks[first..first + held.len()] {
            assert_eq!(t.4, ticks[first - 1].4);
        }
        // Numbered in order, 20 ms apart, whatever was late.
        for (i, t) in ticks.iter().enumerate() {
            assert_eq!(t.0, i);
            let due = (i as f64 - summary.blend_in_ticks as f64) / 50.0;
            assert!((t.1 - due).abs() < 1e-12);
        }
        // After the window came the robot moves again.
        let after = &ticks[first + held.len()..];
        assert!(after
            .iter()
            .any(|t| t.2 == Phase::Gesture && t.4 != ticks[first - 1].4));
    }
}
