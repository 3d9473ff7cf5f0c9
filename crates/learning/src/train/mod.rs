//! Training the diffusion model from a build's shards: the reader feeds
//! shuffled train windows, the normalisation is measured once at the start
//! and kept with the checkpoint, each update draws its diffusion steps and
//! noise from the run's seeded generator, and checkpoints are written
//! atomically every `checkpoint_every` updates and at the end. A run
//! resumed from its checkpoint ends with the same weights, bit for bit, as
//! one that never stopped (on the same device and thread count).
//!
//! A run directory holds `checkpoint.safetensors`, `config.toml` (the
//! resolved configuration, for reading) and `loss.jsonl` (one line per
//! update: step, loss, learning rate, gradient norm, seconds; the lines of
//! the first update, every `checkpoint_every`-th and the last also carry
//! the [`probe`]'s
//! per-bucket figures on held-out windows).

pub mod probe;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Tensor};

use crate::checkpoint::{self, CheckpointError, Meta, State};
use crate::model::config::Config;
use crate::model::data::{to_representation, Batch, Moments, Normaliser};
use crate::model::diffusion::{self, Schedule};
use crate::model::network::{Denoiser, Inputs};
use crate::model::params::Params;
use crate::optimizer::{learning_rate, AdamW};
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::manifest::BuildJson;
use gestadapt_dataset::shard::reader::{Reader, ReaderError, Split};
use gestadapt_dataset::shard::{HISTORY, STORED, TARGET};
use probe::Probe;

/// What to train.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    /// The build directory (with `build.json` and `train/` shards).
    pub shards: PathBuf,
    /// The run directory.
    pub out: PathBuf,
    /// The configuration of a new run. On resume, `None` keeps the
    /// checkpoint's; a given one must equal it (`train.steps` aside).
    pub config: Option<Config>,
    /// Train only on these corpora (empty: all).
    pub corpora: Vec<String>,
    /// Train only on this many of those windows, spread evenly in file
    /// order ([`Reader::spread_windows`]); on resume it must be the run's
    /// own or absent.
    pub windows: Option<u64>,
    /// Continue the run in `out` from its checkpoint.
    pub resume: bool,
    /// Total updates, overriding the configuration's (on resume it may
    /// extend or shorten the run; the schedule stretches with it).
    pub steps: Option<u64>,
    /// Stop (with a checkpoint) after this update, as if interrupted.
    pub stop_after: Option<u64>,
}

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error(transparent)]
    Reader(#[from] ReaderError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Params(#[from] crate::model::params::ParamsError),
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Options that do not fit the inputs or the run (the CLI treats it as a
    /// usage error).
    #[error("{0}")]
    Request(String),
    #[error("the loss became {loss} at update {step}; lower train.lr or raise train.clip_norm (no checkpoint was written for it)")]
    Diverged { step: u64, loss: f64 },
}

/// Progress reports.
#[derive(Clone, Debug)]
pub enum Event {
    Started {
        step: u64,
        steps: u64,
        windows: u64,
        parameters: usize,
    },
    Update {
        step: u64,
        loss: f64,
        lr: f64,
    },
    Checkpoint {
        step: u64,
    },
}

/// How a run ended.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Outcome {
    pub step: u64,
    pub steps: u64,
    pub windows: u64,
    pub parameters: usize,
    /// Mean loss of this invocation's first and last (up to) 10 updates.
    pub first_loss: Option<f64>,
    pub last_loss: Option<f64>,
    pub seconds: f64,
    pub seconds_per_update: Option<f64>,
    pub checkpoint: PathBuf,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The train shards' checksums, which a resumed run must find unchanged.
fn shard_sums(dir: &Path) -> Result<Vec<String>, TrainError> {
    let build = BuildJson::read(dir).map_err(|e| {
        TrainError::Reader(ReaderError::NotABuild {
            dir: dir.to_path_buf(),
            message: e.to_string(),
        })
    })?;
    Ok(build
        .shards
        .iter()
        .filter(|s| s.path.starts_with("train/"))
        .map(|s| s.sha256.clone())
        .collect())
}

/// Measures the normalisation over the reader's spread sample.
pub fn measure_normaliser(reader: &Reader, config: &Config) -> Result<Normaliser, TrainError> {
    let representation = config.model.representation;
    let mut moments = Moments::new(representation.dim());
    for motion in reader.stats_sample(config.train.stats_windows)? {
        moments.add(&to_representation(&motion, representation));
    }
    Ok(moments.normaliser(config.train.min_std))
}

/// The probe of a run: windows of the test split (of the run's corpora),
/// or of the train split when the build has no test windows.
fn make_probe(run: &Run, shards: &Path) -> Result<Probe, TrainError> {
    let corpora = &run.meta.corpora;
    for split in ["test", "train"] {
        let mut windows = Split::open(shards, split)?;
        windows
            .entries
            .retain(|e| corpora.is_empty() || corpora.contains(&e.corpus));
        if !windows.entries.is_empty() {
            return Ok(Probe::new(
                probe::spread_windows(&windows)?,
                split,
                &run.meta.config,
                &run.normaliser,
                run.meta.config.train.seed ^ PROBE_SEED,
            ));
        }
    }
    Err(TrainError::Reader(ReaderError::Empty {
        dir: shards.to_path_buf(),
        corpora: corpora.clone(),
    }))
}

/// Mixed into the run's seed for the probe's noise, which must not share
/// a stream with the run's own draws.
const PROBE_SEED: u64 = 0x70_72_6f_62_65;

/// The model, optimiser, generator and reader of a run, fresh or resumed.
struct Run {
    meta: Meta,
    params: Params,
    model: Denoiser,
    optimiser: AdamW,
    normaliser: Normaliser,
    reader: Reader,
}

fn start(options: &TrainOptions) -> Result<Run, TrainError> {
    let sums = shard_sums(&options.shards)?;
    if options.resume {
        resume(options, sums)
    } else {
        fresh(options, sums)
    }
}

/// The run in `options.out`, from its checkpoint, after checking that the
/// command line and the shards still fit it.
fn resume(options: &TrainOptions, sums: Vec<String>) -> Result<Run, TrainError> {
    let loaded = checkpoint::load(&options.out)?;
    let mut meta = loaded.meta.clone();
    if !options.corpora.is_empty() && options.corpora != meta.corpora {
        return Err(TrainError::Request(format!(
            "--corpus {} differs from the checkpoint's run ({})",
            options.corpora.join(" "),
            if meta.corpora.is_empty() {
                "all corpora".to_string()
            } else {
                meta.corpora.join(" ")
            }
        )));
    }
    if options.windows.is_some() && options.windows != meta.windows {
        return Err(TrainError::Request(format!(
            "--windows differs from the checkpoint's run ({})",
            meta.windows
                .map_or("all windows".to_string(), |n| format!("{n} windows"))
        )));
    }
    if meta.shards != sums {
        return Err(TrainError::Request(format!(
            "{}: the train shards differ from those the checkpoint in {} was trained on",
            options.shards.display(),
            options.out.display()
        )));
    }
    if let Some(given) = &options.config {
        let mut given = given.clone();
        given.train.steps = meta.config.train.steps;
        if given != meta.config {
            return Err(TrainError::Request(format!(
                    "the configuration given differs from the one the run in {} was started with; drop it (--resume keeps the checkpoint's, only --steps may change) or choose another --out",
                    options.out.display()
                )));
        }
    }
    if let Some(steps) = options.steps {
        meta.config.train.steps = steps;
    }
    // The checkpoint's batch and buffers size this run's memory (its weights
    // and moments were checked finite as it was read).
    meta.config
        .train
        .check_sizes()
        .map_err(|e| CheckpointError::Invalid {
            path: loaded.path.clone(),
            message: e.to_string(),
        })?;
    let (params, model) = loaded.model(DType::F32, &crate::model::device())?;
    let optimiser = loaded.optimiser(&params)?;
    let train = &meta.config.train;
    let mut reader = Reader::open(
        &options.shards,
        &meta.corpora,
        train.shuffle_buffer,
        train.seed,
    )?;
    if let Some(n) = meta.windows {
        reader = reader.spread_windows(n);
    }
    reader.restore(&meta.reader)?;
    truncate_log(&options.out.join("loss.jsonl"), meta.step)?;
    write_config(&options.out, &meta.config)?;
    Ok(Run {
        meta,
        params,
        model,
        optimiser,
        normaliser: loaded.normaliser,
        reader,
    })
}

fn write_config(dir: &Path, config: &Config) -> Result<(), TrainError> {
    let path = dir.join("config.toml");
    gestadapt_formats::atomic::write(&path, config.to_toml().as_bytes()).map_err(io(&path))
}

/// A new run in `options.out`, which must not hold one.
fn fresh(options: &TrainOptions, sums: Vec<String>) -> Result<Run, TrainError> {
    if options.out.join(checkpoint::FILE).exists() {
        return Err(TrainError::Request(format!(
            "{} holds a run already; pass --resume to continue it, or another --out",
            options.out.display()
        )));
    }
    let mut config = options
        .config
        .clone()
        .ok_or_else(|| TrainError::Request("a new run needs a configuration".into()))?;
    if let Some(steps) = options.steps {
        config.train.steps = steps;
    }
    config
        .validate()
        .and_then(|()| config.train.check_sizes())
        .map_err(|e| TrainError::Request(e.to_string()))?;
    let train = &config.train;
    let mut reader = Reader::open(
        &options.shards,
        &options.corpora,
        train.shuffle_buffer,
        train.seed,
    )?;
    if let Some(n) = options.windows {
        reader = reader.spread_windows(n);
    }
    let normaliser = measure_normaliser(&reader, &config)?;
    let root = Rng::new(train.seed);
    let mut params = Params::fresh(root.fork(2), DType::F32, &crate::model::device());
    let model = Denoiser::new(&mut params, &config.model)?;
    let optimiser = AdamW::new(params.vars(), train);
    std::fs::create_dir_all(&options.out).map_err(io(&options.out))?;
    write_config(&options.out, &config)?;
    let log = options.out.join("loss.jsonl");
    gestadapt_formats::atomic::write(&log, b"").map_err(io(&log))?;
    let meta = Meta {
        schema: checkpoint::SCHEMA_VERSION.to_string(),
        gestadapt_version: env!("CARGO_PKG_VERSION").to_string(),
        step: 0,
        config,
        corpora: options.corpora.clone(),
        windows: options.windows,
        shards: sums,
        rng: root.fork(3),
        reader: reader.position(),
    };
    Ok(Run {
        meta,
        params,
        model,
        optimiser,
        normaliser,
        reader,
    })
}

/// Keeps the lines of the loss log up to `step` (a killed run may have
/// logged updates after its last checkpoint, which the resumed run redoes).
fn truncate_log(path: &Path, step: u64) -> Result<(), TrainError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => String::new(),
        Err(e) => return Err(io(path)(e)),
    };
    let kept: String = text
        .lines()
        .filter(|line| {
            serde_json::from_str::<serde_json::Value>(line)
                .ok()
                .and_then(|v| v["step"].as_u64())
                .is_some_and(|s| s <= step)
        })
        .map(|line| format!("{line}\n"))
        .collect();
    gestadapt_formats::atomic::write(path, kept.as_bytes()).map_err(io(path))
}

/// The next batch: windows from the reader in the model's representation,
/// normalised.
fn next_batch(run: &mut Run) -> Result<Batch, TrainError> {
    let representation = run.meta.config.model.representation;
    let mut batch = Batch::new(representation.dim());
    for _ in 0..run.meta.config.train.batch {
        let window = run.reader.next_window()?;
        let mut frames = to_representation(&window.motion, representation);
        run.normaliser.normalise(&mut frames);
        batch.push(&frames, &window.audio, &window.envelope);
    }
    Ok(batch)
}

/// The training loss of `model` on `batch` at diffusion `steps` with
/// `noise` (B × 30 × F): the mean square error of the prediction (ε, x₀ or
/// v, as the schedule says), plus `velocity_weight` times the velocity
/// term of the clean estimate ([`diffusion::velocity_loss`]); one forward
/// pass, graph kept for backward.
pub fn batch_loss(
    model: &Denoiser,
    schedule: &Schedule,
    batch: &Batch,
    steps: &[usize],
    noise: &[f32],
    velocity_weight: f64,
) -> candle_core::Result<Tensor> {
    let device = crate::model::device();
    let [history, audio, workspace] = batch.conditions(DType::F32, &device)?;
    let noisy = schedule.noised(&batch.target, noise, steps);
    let shape = (batch.size, TARGET, batch.dim);
    let per = TARGET * batch.dim;
    let prediction = schedule.prediction;
    let target: Vec<f32> = batch
        .target
        .iter()
        .zip(noise)
        .enumerate()
        .map(|(i, (&x0, &e))| prediction.target(x0, e, schedule.alpha_bar(steps[i / per])))
        .collect();
    let target = Tensor::from_vec(target, shape, &device)?;
    let noisy = Tensor::from_vec(noisy, shape, &device)?;
    let predicted = model.forward(&Inputs {
        noisy: &noisy,
        history: &history,
        audio: &audio,
        workspace: &workspace,
        steps,
    })?;
    let loss = diffusion::loss(&predicted, &target)?;
    if velocity_weight == 0.0 {
        return Ok(loss);
    }
    let coefficients = |pick: fn((f64, f64)) -> f64| -> candle_core::Result<Tensor> {
        let c: Vec<f32> = steps
            .iter()
            .map(|&k| pick(prediction.clean_coefficients(schedule.alpha_bar(k))) as f32)
            .collect();
        Tensor::from_vec(c, (batch.size, 1, 1), &device)
    };
    let clean = (noisy.broadcast_mul(&coefficients(|c| c.0)?)?
        + predicted.broadcast_mul(&coefficients(|c| c.1)?)?)?;
    let x0 = Tensor::from_slice(&batch.target, shape, &device)?;
    let velocity = diffusion::velocity_loss(&clean, &x0, &history)?;
    loss + (velocity * velocity_weight)?
}

/// Draws a batch's diffusion steps (uniform in 1..=K) and noise.
pub fn draw(rng: &mut Rng, schedule: &Schedule, batch: &Batch) -> (Vec<usize>, Vec<f32>) {
    let steps = (0..batch.size)
        .map(|_| 1 + rng.below(schedule.steps() as u64) as usize)
        .collect();
    let noise = rng.normals(batch.size * TARGET * batch.dim);
    (steps, noise)
}

/// The losses a run reports: the mean of its first and of its last (up
/// to) [`LossMeans::KEPT`] updates, in constant memory however long it runs.
#[derive(Clone, Debug, Default)]
pub struct LossMeans {
    first: Vec<f64>,
    last: std::collections::VecDeque<f64>,
}

impl LossMeans {
    /// Updates averaged at each end.
    pub const KEPT: usize = 10;

    pub fn push(&mut self, loss: f64) {
        if self.first.len() < Self::KEPT {
            self.first.push(loss);
        }
        if self.last.len() == Self::KEPT {
            self.last.pop_front();
        }
        self.last.push_back(loss);
    }

    /// Mean of the first updates' losses (`None` before any update).
    pub fn first(&self) -> Option<f64> {
        mean(self.first.iter().copied(), self.first.len())
    }

    /// Mean of the last updates' losses, summed in update order.
    pub fn last(&self) -> Option<f64> {
        mean(self.last.iter().copied(), self.last.len())
    }
}

fn mean(values: impl Iterator<Item = f64>, n: usize) -> Option<f64> {
    (n > 0).then(|| values.sum::<f64>() / n as f64)
}

/// Keeps freed memory in the process instead of handing it back to the
/// kernel after every tensor. glibc serves allocations above 128 kB with a
/// fresh `mmap` and unmaps them on free, so each of the thousands of
/// tensors an update allocates costs page faults and zeroing (about 10 %
/// of a `paper` update in perf); with the thresholds raised, an update is
/// 12 % faster (1.81–1.86 s against 2.02–2.14 s, `benches/train.rs`).
/// PyTorch gets the same from its caching allocator. Other platforms'
/// allocators are left as they are. It changes the whole process, so the
/// binary calls it (`gestadapt train`, `demo`), not [`train`].
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's tuning parameters.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 1 << 30);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 256 << 20);
    }
}

/// Trains until the configured number of updates (or `stop_after`).
pub fn train(options: &TrainOptions, on: &mut dyn FnMut(Event)) -> Result<Outcome, TrainError> {
    debug_assert_eq!(HISTORY + TARGET, STORED);
    let began = Instant::now();
    let mut run = start(options)?;
    let steps = run.meta.config.train.steps;
    let end = options.stop_after.map_or(steps, |s| s.min(steps));
    let schedule = Schedule::new(&run.meta.config.diffusion);
    on(Event::Started {
        step: run.meta.step,
        steps,
        windows: run.reader.windows(),
        parameters: run.params.count(),
    });
    let log_path = options.out.join("loss.jsonl");
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .create(true)
        .open(&log_path)
        .map_err(io(&log_path))?;
    let mut losses = LossMeans::default();
    let first_step = run.meta.step;
    let probe = make_probe(&run, &options.shards)?;
    while run.meta.step < end {
        let tick = Instant::now();
        let batch = next_batch(&mut run)?;
        let (diffusion_steps, noise) = draw(&mut run.meta.rng, &schedule, &batch);
        let loss = batch_loss(
            &run.model,
            &schedule,
            &batch,
            &diffusion_steps,
            &noise,
            run.meta.config.train.velocity_weight,
        )?;
        let value = loss.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        let step = run.meta.step + 1;
        if !value.is_finite() {
            return Err(TrainError::Diverged { step, loss: value });
        }
        let grads = loss.backward()?;
        let lr = learning_rate(&run.meta.config.train, step);
        let update = run.optimiser.update(run.params.vars(), &grads, lr)?;
        run.meta.step = step;
        losses.push(value);
        let checkpointing = step % run.meta.config.train.checkpoint_every == 0 || step == end;
        let mut line = serde_json::json!({
            "step": step,
            "loss": value,
            "lr": lr,
            "grad_norm": update.grad_norm,
            "seconds": tick.elapsed().as_secs_f64(),
        });
        // On the run's own schedule, not at a --stop-after stop, so a
        // stopped and resumed run logs what an uninterrupted one does.
        if step == 1 || step % run.meta.config.train.checkpoint_every == 0 || step == steps {
            let buckets = probe.score(&run.model, &schedule)?;
            line["probe"] = serde_json::json!({
                "split": probe.split,
                "windows": probe.windows(),
                "buckets": buckets,
            });
        }
        writeln!(log, "{line}").map_err(io(&log_path))?;
        on(Event::Update {
            step,
            loss: value,
            lr,
        });
        if checkpointing {
            run.meta.reader = run.reader.position();
            checkpoint::save(
                &options.out,
                &State {
                    meta: &run.meta,
                    params: &run.params,
                    optimiser: &run.optimiser,
                    normaliser: &run.normaliser,
                },
            )?;
            on(Event::Checkpoint { step });
        }
    }
    let seconds = began.elapsed().as_secs_f64();
    let done = run.meta.step - first_step;
    Ok(Outcome {
        step: run.meta.step,
        steps,
        windows: run.reader.windows(),
        parameters: run.params.count(),
        first_loss: losses.first(),
        last_loss: losses.last(),
        seconds,
        seconds_per_update: (done > 0).then(|| seconds / done as f64),
        checkpoint: options.out.join(checkpoint::FILE),
    })
}

#[cfg(test)]
mod tests {
    use super::LossMeans;

    #[test]
    fn loss_means_keep_the_first_and_last_ten_in_constant_memory() {
        let mut losses = LossMeans::default();
        assert_eq!((losses.first(), losses.last()), (None, None));
        for step in 1..=1000 {
            losses.push(f64::from(step));
        }
        // 1..=10 and 991..=1000, as slices of every loss would give.
        assert_eq!(losses.first(), Some(5.5));
        assert_eq!(losses.last(), Some(995.5));
        assert_eq!((losses.first.len(), losses.last.len()), (10, 10));
        let mut short = LossMeans::default();
        short.push(1.0);
        short.push(2.0);
        assert_eq!((short.first(), short.last()), (Some(1.5), Some(1.5)));
    }
}
