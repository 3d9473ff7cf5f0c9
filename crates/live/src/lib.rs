//! Live gesturing (`gestadapt live`): speech in, robot joint commands out,
//! in real time.
//!
//! Three threads, data flowing one way:
//! - a reader ([`speech`]) appends 16 kHz speech to a shared buffer as it
//!   arrives (raw PCM16 from a stream, or a WAV paced at real time);
//! - the generator ([`run`]'s, in this file) makes each 30-frame window as
//!   soon as the speech it hears is known, conditioned on the frames before
//!   it, exactly as `sample` does over a whole track;
//! - the commander ([`command`]) turns frames into robot targets, runs the
//!   retargeting QP tick by tick at the control rate with the hard limits,
//!   and emits each command at its playback time: blended in from the
//!   robot's neutral pose first ([`blend`]), held when its window is late,
//!   blended back to neutral at the end. Commands go to a sink (stdout,
//!   a file) and to the UDP subscribers of [`publish`].
//!
//! With a virtual clock (a whole WAV, not paced) nothing waits and nothing
//! can be late: the commands are those of `sample` followed by `retarget`
//! on the same seed, between the two blends.

pub mod blend;
pub mod command;
pub mod publish;
pub mod speech;

use std::sync::mpsc;
use std::time::Instant;

use gestadapt_dataset::shard::{audio_start, TARGET};
use gestadapt_learning::model::config::Representation;
use gestadapt_learning::sample::sampler::{Sampler, Settings};
use gestadapt_learning::sample::{self, Continuation, Frame, Workspaces};
use gestadapt_robots::profile::Profile;

pub use command::{Message, Phase, Summary, WindowTiming};
use speech::{Speech, SpeechError};

/// The shortest blend in and out, seconds, unless told otherwise: also the
/// slack of every later window on its deadline. One second covers `paper`
/// at DDIM 10 on 2 cores, whose windows took 0.9 to 1.6 s there.
pub const DEFAULT_BLEND_S: f64 = 1.0;

/// When commands are emitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Clock {
    /// Each at its playback time; a window not ready by then is a miss.
    Wall,
    /// As soon as computed, each tick waiting for its window (offline).
    Virtual,
}

/// Everything a live run needs besides its speech and sink.
pub struct Plan<'a> {
    pub profile: &'a Profile,
    pub sampler: &'a Sampler,
    pub representation: Representation,
    pub settings: Settings,
    /// Frames before the speech (their last 4 are used); `None`: the
    /// checkpoint's rest pose.
    pub history: Option<Vec<Frame>>,
    /// The wrist box of each window; a list shorter than the speech keeps
    /// its last box for the windows after it.
    pub workspaces: Workspaces,
    pub seed: u64,
    pub rate_hz: f64,
    /// Listening: window w hears only the speech up to S seconds into
    /// itself, silence after (`None`: all of its speech, as `sample`).
    pub lookahead_s: Option<f64>,
    pub clock: Clock,
    /// Shortest blend in from the neutral pose and back to it, seconds.
    pub blend_s: f64,
}

impl Plan<'_> {
    /// The normalised box of window `w`.
    fn workspace(&self, w: usize) -> [f64; 6] {
        match &self.workspaces {
            Workspaces::All(_) => self.workspaces.get(0),
            Workspaces::PerWindow(boxes) => self.workspaces.get(w.min(boxes.len() - 1)),
        }
    }

    /// Samples window `w` may hear.
    fn audio_known(&self, w: usize) -> usize {
        let needed = Continuation::audio_needed(w);
        match self.lookahead_s {
            None => needed,
            Some(s) => {
                let first = audio_start(Continuation::audio_first_frame(w));
                let until = first + sample::listening_cut(s) as i64;
                needed.min(usize::try_from(until).unwrap_or(0))
            }
        }
    }
}

/// What the generator tells the commander.
pub(crate) enum Event {
    Window {
        index: usize,
        frames: Vec<Frame>,
        available: Instant,
        generated: Instant,
    },
    /// The speech ended: the track has this many frames.
    Ended {
        frames: usize,
    },
    Failed(String),
}

/// Why a live run could not start.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("the speech holds no samples: nothing to gesture to")]
    NoSpeech,
    #[error("writing the command stream: {0}")]
    Sink(#[from] std::io::Error),
    #[error(transparent)]
    Reach(#[from] gestadapt_robots::workspace::ReachError),
    #[error(transparent)]
    Workspace(#[from] gestadapt_robots::workspace::WorkspaceError),
}

/// Runs `plan` on `speech` until the speech ends (or generation fails),
/// sending every message to `sink`. A generation failure ends the stream
/// with the blend back to neutral and comes back in the summary's `error`.
pub fn run(
    plan: &Plan,
    speech: &Speech,
    sink: &mut dyn FnMut(&Message) -> std::io::Result<()>,
) -> Result<Summary, LiveError> {
    let (tx, rx) = mpsc::channel();
    std::thread::scope(|scope| {
        scope.spawn(|| generate(plan, speech, tx));
        let result = command::command(plan, speech, rx, sink);
        speech.cancel();
        result
    })
}

/// The generator thread: window after window as the speech allows.
fn generate(plan: &Plan, speech: &Speech, tx: mpsc::Sender<Event>) {
    let fail = |message: String| {
        let _ = tx.send(Event::Failed(message));
    };
    let rest = match &plan.history {
        Some(_) => None,
        None => match sample::rest_pose(plan.sampler, plan.representation) {
            Ok(rest) => Some(rest),
            Err(e) => return fail(e.to_string()),
        },
    };
    let mut track = match Continuation::new(
        plan.representation,
        plan.history.as_deref(),
        rest,
        plan.seed,
    ) {
        Ok(track) => track,
        Err(e) => return fail(e.to_string()),
    };
    loop {
        let w = track.windows();
        let known = match speech.wait(plan.audio_known(w), Continuation::audio_first_frame(w)) {
            Ok(known) => known,
            Err(SpeechError::Cancelled) => return,
            Err(SpeechError::Read(message)) => return fail(message),
        };
        let available = Instant::now();
        let keep = if known.ended {
            let frames = sample::frames_for(known.samples);
            if w >= sample::windows_for(frames) {
                let _ = tx.send(Event::Ended { frames });
                return;
            }
            TARGET.min(frames - w * TARGET)
        } else {
            TARGET
        };
        let made = track.next(known.slice, plan.workspace(w), keep, &mut |request| {
            Ok(plan
                .sampler
                .sample(vec![request], &plan.settings, || {})?
                .pop()
                .expect("one result per request"))
        });
        let frames = match made {
            Ok(frames) => frames.to_vec(),
            Err(e) => return fail(e.to_string()),
        };
        let event = Event::Window {
            index: w,
            frames,
            available,
            generated: Instant::now(),
        };
        if tx.send(event).is_err() {
            return;
        }
    }
}
