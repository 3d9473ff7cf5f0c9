//! Subcommand arguments (clap derive, one `Args` struct per subcommand) and
//! the dispatch to each subcommand's `run`.

mod audit;
mod build;
mod check_representation;
mod convert;
mod demo;
mod estimate;
mod eval;
mod inspect;
mod live;
mod lock;
mod render;
mod retarget;
mod sample;
mod scan;
mod split;
mod stats;
mod synth;
mod train;
mod train_fgd;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use clap::{Args, Parser, Subcommand};
use gestadapt_dataset::alignment::AlignmentConfig;
use gestadapt_dataset::inspect::InspectError;
use gestadapt_dataset::spec::{CorpusSpec, SpecError};
use gestadapt_formats::limits::Limits;

/// Co-speech gesture corpora on one skeleton: reads native recordings (BEAT,
/// Trinity and ZEGGS BVH takes, SHOW and Streamer pickles, BEAT2 npz,
/// TED-Expressive exports) into the unified 38-joint skeleton and its 123-D
/// representation at 15 Hz.
#[derive(Parser, Debug)]
#[command(name = "gestadapt", version, propagate_version = true)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
    /// More log output on stderr (-v info, -vv debug).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    /// Only errors on stderr.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Raise or lower one of the caps that inputs are checked against, for
    /// this run (repeatable), e.g. `--limit max_duration_s=86400`; the caps
    /// and their defaults are in docs/cli.md#limits.
    #[arg(long = "limit", value_name = "NAME=VALUE", global = true)]
    limits: Vec<String>,
    /// Worker threads for everything that computes in parallel (default:
    /// `RAYON_NUM_THREADS`, else one per core); `build --jobs` and
    /// `stats --jobs` still choose their own.
    #[arg(long, value_name = "N", global = true)]
    threads: Option<std::num::NonZeroUsize>,
}

impl Cli {
    pub fn log_level(&self) -> log::LevelFilter {
        match (self.quiet, self.verbose) {
            (true, _) => log::LevelFilter::Error,
            (false, 0) => log::LevelFilter::Warn,
            (false, 1) => log::LevelFilter::Info,
            (false, _) => log::LevelFilter::Debug,
        }
    }
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Describe one recording: corpus, frame rates, frames, duration, and
    /// which unified joints its skeleton has.
    Inspect(inspect::InspectArgs),
    /// Convert one recording into a 15 Hz motion file (Parquet).
    Convert(convert::ConvertArgs),
    /// Measure how well the 123-D representation keeps a recording's geometry.
    CheckRepresentation(check_representation::CheckArgs),
    /// Write synthetic data: the synthetic SMPL-X model (for --smplx-model)
    /// and small corpora of all seven sources in their native layouts.
    Synth(synth::SynthArgs),
    /// List a corpus's native release tree: one row per recording (ids,
    /// speaker, paths, fps, length, audio, official split) and per stray file.
    Scan(scan::ScanArgs),
    /// Report what the scans decided about each recording's motion and
    /// audio (ok, trimmed, repaired, skipped, with the durations and frame
    /// rates), before a build.
    Audit(audit::AuditArgs),
    /// Split scanned recordings into train and test, per corpus and by
    /// group (a take with its mirror, a TED video), seeded or official.
    Split(split::SplitArgs),
    /// Estimate the build's candidate windows per corpus from the release
    /// manifests, beside the paper's 799,996, before a build.
    Estimate(estimate::EstimateArgs),
    /// Build the dataset's shards from scan and split tables.
    Build(build::BuildArgs),
    /// Pack the parts of a `build --part I/N` run into one build.
    Merge(build::MergeArgs),
    /// Report on a build's shards: the funnel, per-corpus tables, the
    /// paper's Fig. 2 views, the cross-recording envelope analysis, and
    /// integrity checks (exit 1 when one fails).
    Stats(stats::StatsArgs),
    /// Show what differs between two builds: config, inputs, funnel, shard
    /// checksums and per-corpus statistics.
    Compare(stats::CompareArgs),
    /// Put a motion file on a robot (G1, GR3, Reachy2 or the demo robot):
    /// one QP per control tick with a soft wrist box and hard joint,
    /// velocity and self-collision limits.
    Retarget(retarget::RetargetArgs),
    /// Train the workspace-conditioned diffusion model on a build's train
    /// shards (resumable; `--preset tiny` for a CPU).
    Train(train::TrainArgs),
    /// Generate gestures for a whole audio track inside a wrist box from a
    /// trained checkpoint (guided DDPM, or the fast DDIM sampler).
    Sample(sample::SampleArgs),
    /// Gesture to speech as it arrives: each window generated as soon as
    /// its speech is known, retargeted tick by tick onto a robot, streamed
    /// as timestamped joint commands (stdout, a file, UDP subscribers).
    Live(live::LiveArgs),
    /// Train the FGD feature extractor (a gesture autoencoder over 34-frame
    /// windows) on a build's train shards.
    TrainFgd(train_fgd::TrainFgdArgs),
    /// Evaluate checkpoints on a split: FGD, BC, Jerk and Violation over
    /// several runs, as the paper's Tables I and III.
    Eval(eval::EvalArgs),
    /// Draw motions side by side (front and side views, wrist boxes, the
    /// speech's waveform) as an animated GIF, an MP4 or PNG frames.
    Render(render::RenderArgs),
    /// Run the pipeline on synthetic corpora it writes first (synth, scan,
    /// split, build, stats, retarget, train, sample, train-fgd, eval,
    /// render), reusing what an earlier run
    /// over the same directory made.
    Demo(demo::DemoArgs),
}

/// The recording and how to read it, shared by the single-file subcommands.
#[derive(Args, Debug)]
struct SourceArgs {
    /// The recording (a native corpus file, e.g. a BVH take).
    file: PathBuf,
    /// Frame rate of the file, overriding its header and the corpus default.
    #[arg(long, value_name = "F", value_parser = positive("frame rate"))]
    fps: Option<f64>,
    /// SMPL-X model `.npz` for the SMPL-X corpora, overriding the spec's.
    #[arg(long, value_name = "PATH")]
    smplx_model: Option<PathBuf>,
}

impl SourceArgs {
    /// `--fps`, checked against the frame-rate limits (a usage error).
    fn fps(&self) -> anyhow::Result<Option<f64>> {
        if let Some(fps) = self.fps {
            gestadapt_formats::limits::limits()
                .check_fps("--fps", fps)
                .map_err(|e| UsageError(e.to_string()))?;
        }
        Ok(self.fps)
    }

    /// The corpus spec with this command line's overrides applied.
    fn spec(&self, corpus: &str) -> anyhow::Result<CorpusSpec> {
        let mut spec = find_spec(corpus)?;
        if let Some(model) = &self.smplx_model {
            let smplx = spec.smplx.as_mut().ok_or_else(|| {
                UsageError(format!(
                    "--smplx-model: corpus `{}` is not an SMPL-X corpus",
                    spec.name
                ))
            })?;
            smplx.model = model.clone();
        }
        Ok(spec)
    }
}

/// How closely motion and audio must agree (`scan`, and `inspect` and
/// `convert` with `--audio`).
#[derive(Args, Debug)]
struct AlignmentArgs {
    /// Largest relative difference |audio / motion − 1| between the audio's
    /// and the motion's durations that is kept (windows are then cut only
    /// over the overlap); beyond it the frame rate is repaired, or the
    /// recording skipped.
    #[arg(long, value_name = "F", default_value_t = AlignmentConfig::default().tolerance, value_parser = positive("tolerance"))]
    duration_tolerance: f64,
    /// Skip a recording whose motion and audio disagree instead of
    /// repairing its frame rate.
    #[arg(long)]
    strict_fps: bool,
}

/// The duration of the WAV at `path` (`--audio`), read from its header.
fn audio_seconds(path: &std::path::Path) -> anyhow::Result<f64> {
    Ok(gestadapt_formats::wav::wav_info(path)?.duration_s())
}

impl AlignmentArgs {
    fn config(&self) -> AlignmentConfig {
        AlignmentConfig {
            tolerance: self.duration_tolerance,
            strict_fps: self.strict_fps,
        }
    }
}

/// A clap value parser for a positive finite number; `what` names it in
/// the error, e.g. "frame rate".
fn positive(what: &'static str) -> impl Fn(&str) -> Result<f64, String> + Clone {
    move |text| match text.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{text}` is not a positive {what}")),
    }
}

/// A usage or configuration error (exit code 2) found after parsing.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
struct UsageError(String);

/// Exit code for an error: 2 for usage and configuration, 1 otherwise.
pub fn exit_code(err: &anyhow::Error) -> u8 {
    if err.chain().any(|e| e.is::<build::StrictFailure>()) {
        return 3;
    }
    let usage = err.chain().any(|e| {
        e.is::<SpecError>()
            || e.is::<UsageError>()
            || matches!(e.downcast_ref(), Some(InspectError::NoCorpus { .. }))
    });
    if usage {
        2
    } else {
        1
    }
}

fn find_spec(corpus: &str) -> anyhow::Result<CorpusSpec> {
    CorpusSpec::find(corpus).with_context(|| format!("corpus spec `{corpus}`"))
}

/// A release manifest by built-in name or `.toml` path: an unknown name is
/// a usage error (exit 2), a file that does not read is bad data (exit 1).
fn find_manifest(name: &str) -> anyhow::Result<gestadapt_dataset::release::Manifest> {
    use gestadapt_dataset::release::{find, ManifestError};
    find(name).map_err(|e| match e {
        ManifestError::Unknown { .. } => UsageError(e.to_string()).into(),
        other => other.into(),
    })
}

/// The resolved corpus spec as JSON, for `--print-config`.
fn spec_json(spec: &CorpusSpec, fps: Option<f64>) -> serde_json::Value {
    let joints: serde_json::Map<String, serde_json::Value> =
        gestadapt_dataset::skeleton::JOINT_NAMES
            .iter()
            .zip(&spec.joints)
            .map(|(unified, source)| (unified.to_string(), source.clone().into()))
            .collect();
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|r| (0..3).map(|c| spec.to_canonical[(r, c)]).collect())
        .collect();
    serde_json::json!({
        "corpus": spec.name,
        "format": spec.format,
        "smplx_model": spec.smplx.as_ref().map(|s| s.model.display().to_string()),
        "fps_command_line": fps,
        "fps_corpus_default": spec.default_fps,
        "metres_per_unit": spec.metres_per_unit,
        "rotation_order": spec.rotation_order,
        "source_to_canonical_rows": rows,
        "joints": joints,
    })
}

fn print_json(value: &impl serde::Serialize) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(value)?);
    Ok(())
}

/// Runs the parsed command.
pub fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let limits = Limits::default()
        .with_overrides(&cli.limits)
        .map_err(UsageError)?;
    // Nothing has read the limits yet, so this is the first and only set.
    let _ = gestadapt_formats::limits::set(limits);
    gestadapt_learning::threads::configure(cli.threads).map_err(UsageError)?;
    match cli.command {
        Command::Inspect(args) => inspect::run(args),
        Command::Convert(args) => convert::run(args),
        Command::CheckRepresentation(args) => check_representation::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Scan(args) => scan::run(args),
        Command::Audit(args) => audit::run(args),
        Command::Split(args) => split::run(args),
        Command::Estimate(args) => estimate::run(args),
        Command::Build(args) => build::run(args),
        Command::Merge(args) => build::run_merge(args),
        Command::Stats(args) => stats::run(args),
        Command::Compare(args) => stats::run_compare(args),
        Command::Retarget(args) => retarget::run(args),
        Command::Train(args) => train::run(args),
        Command::Sample(args) => sample::run(args),
        Command::Live(args) => live::run(args),
        Command::TrainFgd(args) => train_fgd::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Render(args) => render::run(args),
        Command::Demo(args) => demo::run(args),
    }?;
    Ok(ExitCode::SUCCESS)
}
