//! `gestadapt eval --checkpoint DIR ... --fgd DIR --shards DIR`: generates
//! every window of a split with each checkpoint and guidance strength,
//! several runs, and prints FGD, BC, Jerk and Violation as the paper's
//! tables (Markdown, or JSON with `--json`).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use gestadapt_formats::limits::limits;
use gestadapt_learning::checkpoint;
use gestadapt_learning::eval::{self, table, Audio, Boxes, EvalError, EvalOptions, Model, Report};

use super::sample::{check_guidance, sampler_settings, SamplerKind};
use super::{print_json, UsageError};

/// The files `eval` writes into `--out`.
pub const MARKDOWN: &str = "eval.md";
pub const JSON: &str = "eval.json";

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BoxesArg {
    /// Each window's own wrist envelope (Table I).
    Reference,
    /// The envelope of a window of another recording (the user study's
    /// unseen workspaces).
    Swap,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum AudioArg {
    /// Each window's own audio.
    Own,
    /// The audio of a window of another recording, BC still scored against
    /// the window's own: shows whether the model listens.
    Swap,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Training run directories, one row each (several: Table III's rows).
    #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
    pub checkpoint: Vec<PathBuf>,
    /// Row labels, one per --checkpoint (default: described from each
    /// checkpoint, e.g. "BEAT expert", "all corpora, w/o workspace").
    #[arg(long, value_name = "NAME", num_args = 1..)]
    pub label: Vec<String>,
    /// The FGD extractor's directory (from `gestadapt train-fgd`).
    #[arg(long, value_name = "DIR")]
    pub fgd: PathBuf,
    /// The build directory.
    #[arg(long, value_name = "DIR")]
    pub shards: PathBuf,
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Runs per row (their seeds are --seed, --seed + 1, …), 1 to 1000.
    #[arg(long, value_name = "N", default_value_t = 5)]
    pub runs: usize,
    /// Guidance strengths, one row each per checkpoint (Table III (b)).
    #[arg(long, value_name = "G", num_args = 1.., default_values_t = [96.0], allow_negative_numbers = true)]
    pub guidance: Vec<f64>,
    #[arg(long, value_enum, default_value_t = SamplerKind::Ddpm)]
    pub sampler: SamplerKind,
    /// Denoiser steps per window: ddpm runs all K; ddim defaults to 20.
    #[arg(long, value_name = "N")]
    pub steps: Option<usize>,
    #[arg(long, value_enum, default_value_t = BoxesArg::Reference)]
    pub boxes: BoxesArg,
    /// Which audio each window is generated from.
    #[arg(long, value_enum, default_value_t = AudioArg::Own)]
    pub audio: AudioArg,
    /// Listening: each window hears its history's audio and only the first
    /// S seconds of its own speech, silence after (as `live --lookahead S`).
    #[arg(long, value_name = "S")]
    pub lookahead: Option<f64>,
    /// Evaluate only N windows, spread evenly over the split. (Named
    /// `--windows`, as `train --windows`: `--limit` is the global flag that
    /// sets the input caps, and clap cannot give one name to both.)
    #[arg(long = "windows", value_name = "N")]
    pub limit: Option<usize>,
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Windows per denoiser call (at most the `max_batch` limit, 4096
    /// unless `--limit` raises it).
    #[arg(long, value_name = "N", default_value_t = 64)]
    pub batch: usize,
    /// As for `sample`: a window diverges beyond ±this.
    #[arg(long, value_name = "X", default_value_t = gestadapt_learning::sample::sampler::DEFAULT_DIVERGENCE_BOUND)]
    pub divergence_bound: f64,
    /// Print the report as JSON on stdout instead of the Markdown table.
    #[arg(long)]
    pub json: bool,
    /// Also write eval.md and eval.json into DIR.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

fn usage(message: String) -> anyhow::Error {
    UsageError(message).into()
}

/// The options of a command line, checked.
pub fn options(args: &EvalArgs) -> anyhow::Result<EvalOptions> {
    if !args.label.is_empty() && args.label.len() != args.checkpoint.len() {
        return Err(usage(format!(
            "{} labels for {} checkpoints: give one per --checkpoint or none",
            args.label.len(),
            args.checkpoint.len()
        )));
    }
    if args.runs == 0 || args.limit == Some(0) {
        return Err(usage("--runs and --windows must be positive".into()));
    }
    // Each run generates every window again and keeps its metrics.
    if args.runs > eval::MAX_RUNS {
        return Err(usage(format!(
            "--runs {} is above the most an evaluation takes, {}",
            args.runs,
            eval::MAX_RUNS
        )));
    }
    limits()
        .check_batch("--batch", args.batch)
        .map_err(|e| usage(e.to_string()))?;
    for &g in &args.guidance {
        check_guidance(g)?;
    }
    // Every checkpoint must share K for one sampler setting (evaluate
    // checks the others); only the first one's metadata is read here.
    let k = checkpoint::load_meta(&args.checkpoint[0])?
        .config
        .diffusion
        .steps;
    if let Some(s) = args.lookahead {
        if !s.is_finite() || s < 0.0 {
            return Err(usage(format!("--lookahead {s}: needs seconds ≥ 0")));
        }
    }
    let settings = sampler_settings(
        args.sampler,
        args.steps,
        args.guidance[0],
        args.divergence_bound,
        k,
    )?;
    let models = args
        .checkpoint
        .iter()
        .enumerate()
        .map(|(i, dir)| Model {
            checkpoint: dir.clone(),
            label: args.label.get(i).cloned(),
        })
        .collect();
    Ok(EvalOptions {
        models,
        fgd: args.fgd.clone(),
        shards: args.shards.clone(),
        split: args.split.clone(),
        runs: args.runs,
        guidance: args.guidance.clone(),
        settings,
        boxes: match args.boxes {
            BoxesArg::Reference => Boxes::Reference,
            BoxesArg::Swap => Boxes::Swap,
        },
        audio: match args.audio {
            AudioArg::Own => Audio::Own,
            AudioArg::Swap => Audio::Swap,
        },
        lookahead_s: args.lookahead,
        limit: args.limit,
        seed: args.seed,
        batch: args.batch,
    })
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let report = run_eval(&options(&args)?)?;
    if let Some(dir) = &args.out {
        write(&report, dir)?;
    }
    if args.json {
        print_json(&report)
    } else {
        print!("{}", table::markdown(&report));
        Ok(())
    }
}

/// eval.md and eval.json into `dir`, each written atomically.
pub fn write(report: &Report, dir: &std::path::Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let json = serde_json::to_string_pretty(report)? + "\n";
    for (name, text) in [(MARKDOWN, table::markdown(report)), (JSON, json)] {
        let path = dir.join(name);
        gestadapt_formats::atomic::write(&path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// Evaluates with a progress bar on stderr.
pub fn run_eval(options: &EvalOptions) -> anyhow::Result<Report> {
    let bar =
        super::train::progress_bar("{bar:30} {pos}/{len} windows generated, {elapsed} (ETA {eta})");
    let report = eval::evaluate(options, &mut |p| {
        bar.set_length(p.total);
        bar.set_position(p.done);
    })
    .map_err(|e| match e {
        EvalError::Request(message) => usage(message),
        other => anyhow::Error::new(other),
    });
    bar.finish_and_clear();
    report
}
