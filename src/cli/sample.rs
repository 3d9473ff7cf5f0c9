//! `gestadapt sample --checkpoint DIR --audio FILE.wav --workspace B --out DIR`:
//! generates gestures for a whole audio track inside a wrist box, and
//! writes them as a motion file, a BVH of the unified skeleton and a
//! summary with their Violation and Jerk.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;
use clap::{ArgGroup, Args, ValueEnum};
use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::workspace::NormalisedBox;
use gestadapt_formats::limits::limits;
use gestadapt_learning::checkpoint;
use gestadapt_learning::sample::sampler::{Method, Sampler, Settings, DEFAULT_DIVERGENCE_BOUND};
use gestadapt_learning::sample::{
    self, LongForm, LongFormRequest, SampleError, WindowReport, Workspaces,
};
use serde::Serialize;

use super::lock::OutputLock;
use super::{print_json, UsageError};

/// The files `sample` writes into `--out`.
pub const MOTION: &str = "motion.parquet";
pub const BVH: &str = "motion.bvh";
pub const SUMMARY: &str = "summary.json";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum SamplerKind {
    /// The paper's ancestral DDPM over every diffusion step.
    Ddpm,
    /// Deterministic DDIM over --steps evenly spaced steps (fast).
    Ddim,
}

#[derive(Args, Debug)]
#[command(group(ArgGroup::new("boxes").required(true).args(["workspace", "workspaces"])))]
pub struct SampleArgs {
    /// The training run directory (its checkpoint.safetensors).
    #[arg(long, value_name = "DIR")]
    pub checkpoint: PathBuf,
    /// The speech to gesture to (WAV, any rate; mixed to mono, resampled to 16 kHz).
    #[arg(long, value_name = "FILE.wav")]
    pub audio: PathBuf,
    /// The box of every window: lx,ux,ly,uy,lz,uz in arm lengths (0.69 m),
    /// torso-centred.
    #[arg(long, value_name = "B", allow_hyphen_values = true)]
    pub workspace: Option<String>,
    /// A box per window instead: a text file with one lx,ux,ly,uy,lz,uz
    /// line per 30-frame window (# comments allowed).
    #[arg(long, value_name = "FILE")]
    pub workspaces: Option<PathBuf>,
    /// Use only the first SECONDS of the audio (the paper's study clips are
    /// 8 s; at most the `max_duration_s` limit).
    #[arg(long, value_name = "SECONDS", value_parser = super::positive("duration"))]
    pub duration: Option<f64>,
    /// A motion file whose last 4 frames precede the audio (default: the
    /// checkpoint's mean pose).
    #[arg(long, value_name = "FILE")]
    pub history: Option<PathBuf>,
    /// Guidance strength G (λ_k = G·√(1−ᾱ_k) for k ≤ K/2); 0 disables it.
    #[arg(long, value_name = "G", default_value_t = 96.0)]
    pub guidance: f64,
    #[arg(long, value_enum, default_value_t = SamplerKind::Ddpm)]
    pub sampler: SamplerKind,
    /// Denoiser steps per window: ddpm runs all K (500); ddim defaults to 20.
    #[arg(long, value_name = "N")]
    pub steps: Option<usize>,
    /// Seed of the noise (window w uses stream w of it).
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// A window diverges when a value of its clean estimate (k ≤ K/2) or
    /// output goes beyond ±this; features are unit-vector components in
    /// [−1, 1].
    #[arg(long, value_name = "X", default_value_t = DEFAULT_DIVERGENCE_BOUND)]
    pub divergence_bound: f64,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Output directory: motion.parquet, motion.bvh, summary.json.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// What `sample` reports (summary.json, `--json`).
#[derive(Clone, Debug, Serialize)]
pub struct Summary {
    pub checkpoint: String,
    pub audio: String,
    pub audio_s: f64,
    pub frames: usize,
    pub windows: usize,
    pub sampler: Method,
    /// Denoiser calls per window.
    pub steps: usize,
    pub guidance: f64,
    pub guided_until: usize,
    pub seed: u64,
    pub divergence_bound: f64,
    /// Mean over windows of each window's Violation; `null` when diverged.
    pub violation_cm: Option<f64>,
    pub violation_max_cm: Option<f64>,
    pub jerk_cm_s3: Option<f64>,
    pub per_window: Vec<WindowReport>,
    /// Sampling time (the model loaded), seconds.
    pub time_s: f64,
    pub seconds_per_window: f64,
    /// Sampling time over audio duration: below 1 is faster than real time.
    pub real_time_factor: f64,
    /// Set when sampling diverged: nothing but this summary is written.
    pub diverged: Option<String>,
    pub motion: Option<String>,
    pub bvh: Option<String>,
}

pub fn run(args: SampleArgs) -> anyhow::Result<()> {
    // Bad arguments are refused before --out is created for the lock.
    check_arguments(&args)?;
    let _lock = OutputLock::acquire(&args.out, "sample")?;
    let summary = run_sampling(&args)?;
    if args.json {
        print_json(&summary)?;
    }
    if let Some(reason) = &summary.diverged {
        anyhow::bail!(
            "sampling diverged: {reason}; no motion written (summary in {})",
            args.out.join(SUMMARY).display()
        );
    }
    if !args.json {
        print_summary(&summary);
    }
    Ok(())
}

fn usage(err: impl std::fmt::Display) -> anyhow::Error {
    UsageError(err.to_string()).into()
}

/// The checks of the command line that need no file: `--duration` within
/// the `max_duration_s` limit, and a box that parses.
fn check_arguments(args: &SampleArgs) -> anyhow::Result<()> {
    if let Some(seconds) = args.duration {
        limits()
            .check_duration("--duration", seconds)
            .map_err(usage)?;
    }
    if let Some(text) = &args.workspace {
        text.parse::<NormalisedBox>().map_err(usage)?;
    }
    Ok(())
}

/// The sampler settings of a command line, checked against the model's K.
pub fn settings(args: &SampleArgs, steps: usize) -> anyhow::Result<Settings> {
    sampler_settings(
        args.sampler,
        args.steps,
        args.guidance,
        args.divergence_bound,
        steps,
    )
}

/// Settings from `--sampler`, `--steps`, `--guidance` and
/// `--divergence-bound`, checked against the model's K (`steps`).
pub fn sampler_settings(
    kind: SamplerKind,
    requested: Option<usize>,
    guidance: f64,
    divergence_bound: f64,
    steps: usize,
) -> anyhow::Result<Settings> {
    let method = match (kind, requested) {
        (SamplerKind::Ddpm, None) => Method::Ddpm,
        (SamplerKind::Ddpm, Some(n)) if n == steps => Method::Ddpm,
        (SamplerKind::Ddpm, Some(n)) => {
            return Err(usage(format!(
                "--steps {n}: the DDPM sampler runs all {steps} steps of the model's schedule \
                 (use --sampler ddim for fewer)"
            )))
        }
        (SamplerKind::Ddim, n) => {
            let n = n.unwrap_or(20);
            if n == 0 || n > steps {
                return Err(usage(format!("--steps {n}: DDIM takes 1..={steps} steps")));
            }
            Method::Ddim { steps: n }
        }
    };
    check_guidance(guidance)?;
    if !divergence_bound.is_finite() || divergence_bound <= 0.0 {
        return Err(usage(format!(
            "--divergence-bound {divergence_bound}: needs a positive bound"
        )));
    }
    Ok(Settings {
        method,
        guidance,
        divergence_bound,
        ..Settings::paper(steps)
    })
}

/// A usable guidance strength: finite and ≥ 0.
pub fn check_guidance(guidance: f64) -> anyhow::Result<()> {
    if !guidance.is_finite() || guidance < 0.0 {
        return Err(usage(format!(
            "--guidance {guidance}: needs a finite G ≥ 0"
        )));
    }
    Ok(())
}

fn workspaces(args: &SampleArgs) -> anyhow::Result<Workspaces> {
    match (&args.workspace, &args.workspaces) {
        (Some(text), _) => {
            let b = text.parse::<NormalisedBox>().map_err(usage)?;
            Ok(Workspaces::All(b))
        }
        (None, Some(path)) => Ok(Workspaces::PerWindow(
            gestadapt_dataset::workspace::read_boxes(path).map_err(usage)?,
        )),
        (None, None) => unreachable!("clap requires --workspace or --workspaces"),
    }
}

/// Samples with a progress bar and writes the outputs; a divergence comes
/// back as a summary with `diverged` set (and nothing else written).
pub fn run_sampling(args: &SampleArgs) -> anyhow::Result<Summary> {
    check_arguments(args)?;
    let workspaces = workspaces(args)?;
    let loaded = checkpoint::load(&args.checkpoint)?;
    let representation = loaded.meta.config.model.representation;
    let settings = settings(args, loaded.meta.config.diffusion.steps)?;
    let device = gestadapt_learning::model::device();
    let sampler = Sampler::new(&loaded, &device)?;
    let mut audio = gestadapt_dataset::audio::load_16k(&args.audio)
        .with_context(|| format!("reading {}", args.audio.display()))?;
    // A file without samples is bad data (exit 1), as any other broken
    // input file is; a --duration that keeps none is a bad argument.
    if audio.samples.is_empty() {
        anyhow::bail!(
            "{}: the WAV holds no audio samples; nothing to gesture to",
            args.audio.display()
        );
    }
    if let Some(seconds) = args.duration {
        let samples = (seconds * f64::from(DATASET_RATE_HZ)).round() as usize;
        audio.samples.truncate(samples);
    }
    let history = match &args.history {
        Some(path) => Some(MotionFile::read(path)?.features),
        None => None,
    };
    let frames = sample::frames_for(audio.samples.len());
    let windows = sample::windows_for(frames);
    if windows == 0 {
        return Err(usage(format!(
            "--duration {}: keeps no audio sample of {} at 16 kHz",
            args.duration.unwrap_or(0.0),
            args.audio.display()
        )));
    }
    let per_window = settings.schedule(sampler.steps()).len();
    let bar = indicatif::ProgressBar::new((windows * per_window) as u64).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} denoiser steps ({msg}), {elapsed} (ETA {eta})",
        )
        .expect("a valid template"),
    );
    bar.set_message(format!("{windows} windows"));
    let request = LongFormRequest {
        audio_16k: &audio.samples,
        history: history.as_deref(),
        workspaces: &workspaces,
        seed: args.seed,
    };
    let started = Instant::now();
    let result = sample::generate(&sampler, representation, &request, &settings, || bar.inc(1));
    bar.finish_and_clear();
    let time_s = started.elapsed().as_secs_f64();
    let audio_s = audio.samples.len() as f64 / f64::from(DATASET_RATE_HZ);
    let mut summary = Summary {
        checkpoint: args.checkpoint.display().to_string(),
        audio: args.audio.display().to_string(),
        audio_s,
        frames,
        windows,
        sampler: settings.method,
        steps: per_window,
        guidance: settings.guidance,
        guided_until: settings.guided_until,
        seed: args.seed,
        divergence_bound: settings.divergence_bound,
        violation_cm: None,
        violation_max_cm: None,
        jerk_cm_s3: None,
        per_window: Vec::new(),
        time_s,
        seconds_per_window: time_s / windows as f64,
        real_time_factor: time_s / audio_s,
        diverged: None,
        motion: None,
        bvh: None,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    match result {
        Ok(long) => {
            write_motion(args, &workspaces, &long, &mut summary)?;
        }
        Err(e @ SampleError::Diverged { .. }) => {
            summary.diverged = Some(e.to_string());
            // A stale motion from an earlier run must not pass for this one.
            for name in [MOTION, BVH] {
                let path = args.out.join(name);
                if path.exists() {
                    std::fs::remove_file(&path)
                        .with_context(|| format!("removing {}", path.display()))?;
                }
            }
        }
        Err(e @ (SampleError::Workspaces { .. } | SampleError::ShortHistory(_))) => {
            return Err(usage(e))
        }
        Err(e) => return Err(e.into()),
    }
    let path = args.out.join(SUMMARY);
    let text = serde_json::to_string_pretty(&summary)? + "\n";
    gestadapt_formats::atomic::write(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(summary)
}

fn write_motion(
    args: &SampleArgs,
    workspaces: &Workspaces,
    long: &LongForm,
    summary: &mut Summary,
) -> anyhow::Result<()> {
    let file_name = |p: &Path| {
        p.file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let (workspace, window_workspaces) = match workspaces {
        Workspaces::All(b) => (Some(b.bounds().map(|v| v as f32)), None),
        Workspaces::PerWindow(boxes) => (
            None,
            Some(
                boxes[..long.windows.len()]
                    .iter()
                    .map(|b| b.bounds().map(|v| v as f32))
                    .collect(),
            ),
        ),
    };
    let motion = MotionFile {
        fps: gestadapt_dataset::metrics::FPS,
        corpus: "generated".into(),
        source_file: file_name(&args.audio),
        segment: None,
        workspace,
        window_workspaces,
        features: long.features.clone(),
    };
    let motion_path = args.out.join(MOTION);
    motion.write(&motion_path)?;
    let joints: Vec<_> = long
        .features
        .iter()
        .map(|f| gestadapt_dataset::features::decode(&f.map(f64::from)))
        .collect();
    let bvh_path = args.out.join(BVH);
    gestadapt_dataset::unified_bvh::write(&bvh_path, &joints, gestadapt_dataset::metrics::FPS)?;
    summary.violation_cm = Some(long.violation_cm());
    summary.violation_max_cm = Some(long.violation_max_cm());
    summary.jerk_cm_s3 = long.jerk_cm_s3();
    summary.per_window = long.windows.clone();
    summary.motion = Some(motion_path.display().to_string());
    summary.bvh = Some(bvh_path.display().to_string());
    Ok(())
}

fn print_summary(summary: &Summary) {
    let method = match summary.sampler {
        Method::Ddpm => "DDPM".to_string(),
        Method::Ddim { steps } => format!("DDIM {steps}"),
    };
    println!(
        "{} frames ({:.1} s of audio) in {} windows, {method}, G = {}, seed {}",
        summary.frames, summary.audio_s, summary.windows, summary.guidance, summary.seed
    );
    println!(
        "violation {:.3} cm mean, {:.3} cm max over windows; jerk {:.0} cm/s³",
        summary.violation_cm.unwrap_or(f64::NAN),
        summary.violation_max_cm.unwrap_or(f64::NAN),
        summary.jerk_cm_s3.unwrap_or(f64::NAN)
    );
    println!(
        "{:.2} s ({:.3} s per window, {:.2}× real time)",
        summary.time_s, summary.seconds_per_window, summary.real_time_factor
    );
    if let (Some(motion), Some(bvh)) = (&summary.motion, &summary.bvh) {
        println!("wrote {motion} and {bvh}");
    }
}
