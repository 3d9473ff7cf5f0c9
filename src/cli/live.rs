//! `gestadapt live --checkpoint DIR --robot NAME (--audio FILE.wav | --stdin)
//! --workspace B --out DIR|-`: gestures to speech as it arrives, retargeted
//! tick by tick onto a robot, as a stream of timestamped joint commands
//! (JSON lines on stdout or in DIR, and UDP to subscribers).

use std::io::Write;
use std::net::SocketAddr;
use std::path::PathBuf;

use anyhow::Context;
use clap::{ArgGroup, Args};
use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::workspace::NormalisedBox;
use gestadapt_formats::limits::limits;
use gestadapt_learning::checkpoint;
use gestadapt_learning::sample::sampler::{Sampler, DEFAULT_DIVERGENCE_BOUND};
use gestadapt_learning::sample::Workspaces;
use gestadapt_live::publish::{Publisher, MAX_DATAGRAM};
use gestadapt_live::speech::{self, Speech};
use gestadapt_live::{Clock, Message, Plan, Summary};

use super::sample::{sampler_settings, SamplerKind};
use super::{positive, UsageError};

/// The files `live --out DIR` writes.
pub const COMMANDS: &str = "commands.jsonl";
pub const SUMMARY: &str = "summary.json";

#[derive(Args, Debug)]
#[command(group(ArgGroup::new("speech").required(true).args(["audio", "stdin"])))]
#[command(group(ArgGroup::new("boxes").required(true).args(["workspace", "workspaces"])))]
pub struct LiveArgs {
    /// The training run directory (its checkpoint.safetensors).
    #[arg(long, value_name = "DIR")]
    checkpoint: PathBuf,
    /// Robot profile: a built-in name (g1, gr3, reachy2, demo) or a profile file.
    #[arg(long, value_name = "NAME")]
    robot: String,
    /// The robot's URDF (optional for `demo`).
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// Speech from a WAV (any rate; mixed to mono, resampled to 16 kHz).
    #[arg(long, value_name = "FILE.wav")]
    audio: Option<PathBuf>,
    /// Speech from stdin as it arrives: raw PCM16, little-endian, mono, 16 kHz.
    #[arg(long)]
    stdin: bool,
    /// The wrist box of every window: lx,ux,ly,uy,lz,uz in arm lengths (0.69 m).
    #[arg(long, value_name = "B", allow_hyphen_values = true)]
    workspace: Option<String>,
    /// A box per 30-frame window (one lx,ux,ly,uy,lz,uz line each); the last
    /// holds for the windows after it.
    #[arg(long, value_name = "FILE")]
    workspaces: Option<PathBuf>,
    /// A motion file whose last 4 frames precede the speech (default: the
    /// checkpoint's mean pose).
    #[arg(long, value_name = "FILE")]
    history: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = SamplerKind::Ddim)]
    sampler: SamplerKind,
    /// Denoiser steps per window (ddim; default 10).
    #[arg(long, value_name = "N")]
    steps: Option<usize>,
    /// Guidance strength G; 0 disables it.
    #[arg(long, value_name = "G", default_value_t = 96.0)]
    guidance: f64,
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// A window diverges when its clean estimate leaves ±this.
    #[arg(long, value_name = "X", default_value_t = DEFAULT_DIVERGENCE_BOUND)]
    divergence_bound: f64,
    /// Control rate, Hz (at most the `max_control_rate` limit).
    #[arg(long, value_name = "HZ", default_value_t = 50.0, value_parser = positive("rate"))]
    rate: f64,
    /// Listening: each window knows only the first S seconds of its own
    /// speech (silence after), so it can start S + its generation time
    /// after the speech instead of 2 s + that. Default: all of it.
    #[arg(long, value_name = "S", allow_negative_numbers = true)]
    lookahead: Option<f64>,
    /// Play the WAV at real time (as a microphone or a TTS engine would
    /// deliver it) and emit each command at its playback time. Without it a
    /// WAV is read at once and commands go out as fast as computed.
    #[arg(long)]
    realtime: bool,
    /// Shortest blend from the neutral pose into the gesture and back, s;
    /// also the slack every later window has on its deadline.
    #[arg(long, value_name = "S", default_value_t = gestadapt_live::DEFAULT_BLEND_S)]
    blend: f64,
    /// Publish every message as a UDP datagram to the subscribers of this
    /// address (send any datagram to it to subscribe, `bye` to leave).
    #[arg(long, value_name = "ADDR")]
    publish: Option<SocketAddr>,
    /// `-`: JSON lines on stdout; a directory: commands.jsonl and summary.json.
    #[arg(long, value_name = "DIR|-")]
    out: String,
}

fn usage(err: impl std::fmt::Display) -> anyhow::Error {
    UsageError(err.to_string()).into()
}

pub fn run(args: LiveArgs) -> anyhow::Result<()> {
    limits()
        .check_control_rate("--rate", args.rate)
        .map_err(usage)?;
    if let Some(s) = args.lookahead {
        if !s.is_finite() || s < 0.0 {
            return Err(usage(format!("--lookahead {s}: needs seconds ≥ 0")));
        }
    }
    if !args.blend.is_finite() || !(0.0..=60.0).contains(&args.blend) {
        return Err(usage(format!(
            "--blend {}: needs 0 to 60 seconds",
            args.blend
        )));
    }
    if args.realtime && args.stdin {
        return Err(usage(
            "--realtime paces a WAV; stdin is read as it arrives, always in real time",
        ));
    }
    let workspaces = match (&args.workspace, &args.workspaces) {
        (Some(text), _) => Workspaces::All(text.parse::<NormalisedBox>().map_err(usage)?),
        (None, Some(path)) => {
            Workspaces::PerWindow(gestadapt_dataset::workspace::read_boxes(path).map_err(usage)?)
        }
        (None, None) => unreachable!("clap requires --workspace or --workspaces"),
    };
    let profile = super::retarget::resolve_profile(&args.robot, args.urdf.as_deref())?;
    let boxes = match &workspaces {
        Workspaces::All(b) => vec![*b],
        Workspaces::PerWindow(boxes) => boxes.clone(),
    };
    for b in boxes {
        gestadapt_robots::workspace::WorkspaceBox::checked(b, &profile)
            .map_err(|e| usage(format!("--workspace: {e}")))?;
    }
    let mut publisher = match args.publish {
        Some(address) => {
            Some(Publisher::bind(address).map_err(|e| usage(format!("--publish {address}: {e}")))?)
        }
        None => None,
    };
    let loaded = checkpoint::load(&args.checkpoint)?;
    let representation = loaded.meta.config.model.representation;
    let steps = args.steps.or(match args.sampler {
        SamplerKind::Ddim => Some(10),
        SamplerKind::Ddpm => None,
    });
    let settings = sampler_settings(
        args.sampler,
        steps,
        args.guidance,
        args.divergence_bound,
        loaded.meta.config.diffusion.steps,
    )?;
    let device = gestadapt_learning::model::device();
    let sampler = Sampler::new(&loaded, &device)?;
    let history = match &args.history {
        Some(path) => Some(MotionFile::read(path)?.features),
        None => None,
    };
    let max_samples = (limits().max_duration_s * f64::from(DATASET_RATE_HZ)) as usize;
    let speech = Speech::new();
    let clock = match (&args.audio, args.realtime) {
        (Some(path), realtime) => {
            let audio = gestadapt_dataset::audio::load_16k(path)
                .with_context(|| format!("reading {}", path.display()))?;
            limits()
                .check_duration(
                    &path.display().to_string(),
                    audio.samples.len() as f64 / f64::from(DATASET_RATE_HZ),
                )
                .map_err(|e| anyhow::anyhow!(e))?;
            if audio.samples.is_empty() {
                anyhow::bail!("{}: the WAV holds no audio samples", path.display());
            }
            if realtime {
                speech::feed_paced(speech.clone(), audio.samples);
                Clock::Wall
            } else {
                speech::feed_all(&speech, &audio.samples);
                Clock::Virtual
            }
        }
        (None, _) => {
            speech::feed_pcm16(
                speech.clone(),
                std::io::stdin(),
                "stdin".into(),
                max_samples,
            );
            Clock::Wall
        }
    };
    let plan = Plan {
        profile: &profile,
        sampler: &sampler,
        representation,
        settings,
        history,
        workspaces,
        seed: args.seed,
        rate_hz: args.rate,
        lookahead_s: args.lookahead,
        clock,
        blend_s: args.blend,
    };
    let to_stdout = args.out == "-";
    let out_dir = PathBuf::from(&args.out);
    let _lock = match to_stdout {
        true => None,
        false => Some(super::lock::OutputLock::acquire(&out_dir, "live")?),
    };
    let mut file = match to_stdout {
        true => None,
        false => Some(std::io::BufWriter::new(
            tempfile::NamedTempFile::new_in(&out_dir)
                .with_context(|| format!("creating a file in {}", out_dir.display()))?,
        )),
    };
    let stdout = std::io::stdout();
    let mut sink = |message: &Message| -> std::io::Result<()> {
        let line = serde_json::to_string(message).map_err(std::io::Error::other)?;
        if let Some(publisher) = &mut publisher {
            let start = matches!(message, Message::Start { .. });
            if line.len() <= MAX_DATAGRAM {
                publisher.send(line.as_bytes(), start);
            } else if let Message::End { summary } = message {
                publisher.send(brief_end(summary).as_bytes(), false);
            }
        }
        match &mut file {
            Some(file) => writeln!(file, "{line}"),
            None => {
                let mut out = stdout.lock();
                writeln!(out, "{line}")?;
                // A robot-side reader needs each command now, not a buffer later.
                out.flush()
            }
        }
    };
    let summary = gestadapt_live::run(&plan, &speech, &mut sink)?;
    if let Some(file) = file {
        let temp = file.into_inner().map_err(|e| e.into_error())?;
        let path = out_dir.join(COMMANDS);
        temp.persist(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        let path = out_dir.join(SUMMARY);
        let text = serde_json::to_string_pretty(&summary)? + "\n";
        gestadapt_formats::atomic::write(&path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    report(&summary);
    if let Some(error) = &summary.error {
        anyhow::bail!("live generation stopped: {error} (the robot was blended back to neutral)");
    }
    Ok(())
}

/// The end message cut to its counts, for a datagram.
fn brief_end(summary: &Summary) -> String {
    serde_json::json!({
        "type": "end",
        "summary": {
            "ticks": summary.ticks,
            "held_ticks": summary.held_ticks,
            "error": summary.error,
        }
    })
    .to_string()
}

/// The run in a few lines on stderr (stdout may be the stream).
fn report(summary: &Summary) {
    log::info!(
        "{} ticks at {} Hz on {} ({:.1} s of speech, {} windows): {} held, \
         {} range and {} velocity violations",
        summary.ticks,
        summary.rate_hz,
        summary.robot,
        summary.speech_s,
        summary.windows,
        summary.held_ticks,
        summary.range_violations,
        summary.velocity_violations
    );
    if let Some(first) = summary.time_to_first_command_s {
        log::info!(
            "first command {:.0} ms after its speech; generation {:.3} s per window \
             ({:.2}× real time)",
            first * 1e3,
            summary.generate_s_mean,
            summary.real_time_factor
        );
    }
    if summary.held_ticks > 0 {
        log::warn!(
            "{} ticks of {} windows missed their deadline (the pose before was held)",
            summary.held_ticks,
            summary.late_windows
        );
    }
}
