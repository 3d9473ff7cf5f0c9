//! `gestadapt train --shards DIR --out DIR`: trains the diffusion model on a
//! build's train shards, with a progress bar, a loss log and resumable
//! checkpoints.

use std::path::PathBuf;

use clap::Args;
use gestadapt_dataset::shard::reader::ReaderError;
use gestadapt_formats::limits::limits;
use gestadapt_learning::model::config::{Config, Representation};
use gestadapt_learning::train::{train, Event, TrainError, TrainOptions};

use super::lock::OutputLock;
use super::{print_json, UsageError};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// The build directory (its build.json and train/ shards).
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    shards: Option<PathBuf>,
    /// Configuration preset: `paper` (the paper's model and 780k updates)
    /// or `tiny` (trains on a CPU in minutes).
    #[arg(
        long,
        value_name = "NAME",
        default_value = "paper",
        conflicts_with = "config"
    )]
    preset: String,
    /// A configuration file (TOML, as configs/paper.toml) instead of a preset.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Train only on these corpora (a single-corpus expert); repeatable.
    #[arg(long, value_name = "NAME", num_args = 1..)]
    corpus: Vec<String>,
    /// Train only on N train windows spread evenly in file order (after
    /// --corpus): overfitting a handful checks the pipeline end to end;
    /// without --corpus, `eval --split train --windows N` scores the same ones.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    windows: Option<u64>,
    /// Total updates (overrides the configuration; with --resume it extends
    /// or shortens the run and stretches its learning-rate schedule).
    #[arg(long, value_name = "N")]
    steps: Option<u64>,
    /// Windows per update (overrides the configuration; at most the
    /// `max_batch` limit, 4096 unless `--limit` raises it).
    #[arg(long, value_name = "N")]
    batch: Option<usize>,
    /// Seed of the initialisation, data order and noise (overrides).
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// The `no_workspace` ablation: no workspace tokens or cross-attention.
    #[arg(long)]
    no_workspace: bool,
    /// The `holistic` ablation: the 111-D bone directions, one output head.
    #[arg(long)]
    holistic: bool,
    /// Continue the run in --out from its checkpoint. Its configuration is
    /// kept: the same command line with --resume added works; a different
    /// configuration is refused; only --steps may change.
    #[arg(long)]
    resume: bool,
    /// Stop after update N (at least 1) with a checkpoint, as a
    /// time-limited job would be stopped; --resume continues.
    // 0 is refused rather than given a meaning: a new run stopped before
    // its first update has no checkpoint to write or to resume from, so
    // "stop after update 0 with a checkpoint" cannot be kept, and printing
    // the path of a checkpoint never written (as it once did) misleads. A
    // user who types 0 has almost surely mistyped, and a usage error says
    // so before anything is read or created.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    stop_after: Option<u64>,
    /// Print the outcome as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Print the resolved configuration (TOML) and exit.
    #[arg(long)]
    print_config: bool,
    /// The run directory: checkpoint.safetensors, config.toml, loss.jsonl.
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    out: Option<PathBuf>,
}

impl TrainArgs {
    /// Whether the command line sets any of the configuration (--steps
    /// aside, which a resumed run may change).
    fn changes_config(&self) -> bool {
        self.config.is_some()
            || self.preset != "paper"
            || self.batch.is_some()
            || self.seed.is_some()
            || self.no_workspace
            || self.holistic
    }

    fn resolved_config(&self) -> anyhow::Result<Config> {
        let usage = |e: gestadapt_learning::model::config::ConfigError| UsageError(e.to_string());
        // Before anything is read or allocated: a batch sizes every update.
        if let Some(batch) = self.batch {
            limits()
                .check_batch("--batch", batch)
                .map_err(|e| UsageError(e.to_string()))?;
        }
        let mut config = match &self.config {
            Some(path) => Config::read(path).map_err(usage)?,
            None => Config::preset(&self.preset).map_err(usage)?,
        };
        let train = &mut config.train;
        train.steps = self.steps.unwrap_or(train.steps);
        train.batch = self.batch.unwrap_or(train.batch);
        train.seed = self.seed.unwrap_or(train.seed);
        if self.no_workspace {
            config.model.workspace = false;
        }
        if self.holistic {
            config.model.representation = Representation::Holistic;
        }
        config.validate().map_err(usage)?;
        config.train.check_sizes().map_err(usage)?;
        Ok(config)
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let config = args.resolved_config()?;
    if args.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    let (Some(shards), Some(out)) = (args.shards.clone(), args.out.clone()) else {
        unreachable!("clap requires --shards and --out without --print-config")
    };
    let _lock = OutputLock::acquire(&out, "train")?;
    let options = TrainOptions {
        shards,
        out,
        // On resume a configuration given on the command line is checked
        // against the checkpoint's; none given keeps it.
        config: (!args.resume || args.changes_config()).then_some(config),
        corpora: args.corpus.clone(),
        windows: args.windows,
        resume: args.resume,
        steps: args.steps,
        stop_after: args.stop_after,
    };
    let outcome = run_training(&options)?;
    if args.json {
        return print_json(&outcome);
    }
    println!(
        "trained {} of {} updates on {} windows ({} parameters), {:.1} s{}",
        outcome.step,
        outcome.steps,
        outcome.windows,
        outcome.parameters,
        outcome.seconds,
        outcome
            .seconds_per_update
            .map(|s| format!(" ({s:.3} s per update)"))
            .unwrap_or_default()
    );
    if let (Some(first), Some(last)) = (outcome.first_loss, outcome.last_loss) {
        println!("loss {first:.4} → {last:.4} (means of the first and last 10 updates)");
    }
    println!("checkpoint {}", outcome.checkpoint.display());
    Ok(())
}

/// A progress bar on stderr (hidden when it is not a terminal) with `template`.
pub fn progress_bar(template: &str) -> indicatif::ProgressBar {
    indicatif::ProgressBar::new(0)
        .with_style(indicatif::ProgressStyle::with_template(template).expect("a valid template"))
}

/// Trains with a progress bar on stderr (hidden when it is not a terminal).
pub fn run_training(options: &TrainOptions) -> anyhow::Result<gestadapt_learning::train::Outcome> {
    gestadapt_learning::train::keep_freed_memory();
    let bar = progress_bar("{bar:30} {pos}/{len} updates, {msg}, {elapsed} (ETA {eta})");
    let mut on = |event: Event| match event {
        Event::Started {
            step,
            steps,
            windows,
            parameters,
        } => {
            bar.set_length(steps);
            bar.set_position(step);
            log::info!("training on {windows} windows, {parameters} parameters");
        }
        Event::Update { step, loss, lr } => {
            bar.set_position(step);
            bar.set_message(format!("loss {loss:.4}, lr {lr:.2e}"));
        }
        Event::Checkpoint { step } => log::info!("checkpoint at update {step}"),
    };
    let outcome = train(options, &mut on).map_err(|e| match e {
        TrainError::Request(message) => UsageError(message).into(),
        e @ TrainError::Reader(ReaderError::Empty { .. }) => UsageError(e.to_string()).into(),
        other => anyhow::Error::new(other),
    });
    bar.finish_and_clear();
    outcome
}
