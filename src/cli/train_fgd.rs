//! `gestadapt train-fgd --shards DIR --out DIR`: trains the FGD feature
//! extractor on a build's train windows and freezes it in
//! `DIR/fgd.safetensors`.

use std::path::PathBuf;

use clap::Args;
use gestadapt_dataset::shard::reader::ReaderError;
use gestadapt_formats::limits::limits;
use gestadapt_learning::fgd::train::{train, Event, FgdConfig, FgdError, Outcome, TrainOptions};

use super::lock::OutputLock;
use super::{print_json, UsageError};

#[derive(Args, Debug)]
pub struct TrainFgdArgs {
    /// The build directory (build.json and its train/ shards; test/ for the held-out loss).
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    pub shards: Option<PathBuf>,
    /// A configuration file replacing the shipped one (configs/fgd.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Updates (overrides the configuration's).
    #[arg(long, value_name = "N")]
    pub steps: Option<u64>,
    /// Windows per update (overrides the configuration's; at most the
    /// `max_batch` limit, 4096 unless `--limit` raises it).
    #[arg(long, value_name = "N")]
    pub batch: Option<usize>,
    #[arg(long, value_name = "S")]
    pub seed: Option<u64>,
    /// Print the outcome as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Print the resolved configuration (TOML) and exit.
    #[arg(long)]
    pub print_config: bool,
    /// The extractor's directory: fgd.safetensors, config.toml, loss.jsonl.
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
}

impl TrainFgdArgs {
    pub fn resolved_config(&self) -> anyhow::Result<FgdConfig> {
        // Before anything is read or allocated: a batch sizes every update.
        if let Some(batch) = self.batch {
            limits()
                .check_batch("--batch", batch)
                .map_err(|e| UsageError(e.to_string()))?;
        }
        let mut config = match &self.config {
            Some(path) => FgdConfig::read(path).map_err(|e| UsageError(e.to_string()))?,
            None => FgdConfig::default_config(),
        };
        if let Some(steps) = self.steps {
            config.train.steps = steps;
        }
        if let Some(batch) = self.batch {
            config.train.batch = batch;
        }
        if let Some(seed) = self.seed {
            config.train.seed = seed;
        }
        config
            .validate()
            .and_then(|()| config.train.check_sizes())
            .map_err(|e| UsageError(e.to_string()))?;
        Ok(config)
    }
}

pub fn run(args: TrainFgdArgs) -> anyhow::Result<()> {
    let config = args.resolved_config()?;
    if args.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    let (Some(shards), Some(out)) = (args.shards.clone(), args.out.clone()) else {
        unreachable!("clap requires --shards and --out without --print-config")
    };
    let _lock = OutputLock::acquire(&out, "train-fgd")?;
    let outcome = run_training(&TrainOptions {
        shards,
        out,
        config,
    })?;
    if args.json {
        return print_json(&outcome);
    }
    println!(
        "trained the FGD extractor: {} updates on {} windows ({} parameters), {:.1} s",
        outcome.steps, outcome.windows, outcome.parameters, outcome.seconds
    );
    if let (Some(first), Some(last)) = (outcome.first_loss, outcome.last_loss) {
        println!("loss {first:.4} → {last:.4} (means of the first and last 10 updates)");
    }
    match outcome.held_out_loss {
        Some(v) => println!(
            "held-out loss {v:.4} on {} test windows",
            outcome.held_out_windows
        ),
        None => println!("no test windows: no held-out loss"),
    }
    println!("extractor {}", outcome.checkpoint.display());
    Ok(())
}

/// Trains with a progress bar on stderr.
pub fn run_training(options: &TrainOptions) -> anyhow::Result<Outcome> {
    let bar =
        super::train::progress_bar("{bar:30} {pos}/{len} updates, {msg}, {elapsed} (ETA {eta})");
    let mut on = |event: Event| match event {
        Event::Started {
            steps,
            windows,
            parameters,
        } => {
            bar.set_length(steps);
            log::info!("training the FGD extractor on {windows} windows, {parameters} parameters");
        }
        Event::Update { step, loss } => {
            bar.set_position(step);
            bar.set_message(format!("loss {loss:.4}"));
        }
        Event::Checkpoint {
            step,
            held_out_loss,
        } => {
            log::info!("checkpoint at update {step}, val loss {held_out_loss:?}")
        }
    };
    let outcome = train(options, &mut on).map_err(|e| match e {
        FgdError::Request(message) => UsageError(message).into(),
        e @ FgdError::Reader(ReaderError::Empty { .. }) => UsageError(e.to_string()).into(),
        other => anyhow::Error::new(other),
    });
    bar.finish_and_clear();
    outcome
}
