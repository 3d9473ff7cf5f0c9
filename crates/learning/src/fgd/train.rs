//! Training the FGD feature extractor from a build's train shards
//! (`gestadapt train-fgd`), its checkpoint, and the frozen [`Extractor`]
//! that `eval` loads.
//!
//! Windows come from the same shuffled reader as the model's training and
//! are normalised per dimension by statistics measured once at the start.
//! The optimiser is Adam (our fused AdamW without decay or clipping) with
//! Trimodal's settings (`configs/fgd.toml`). Every `checkpoint_every`
//! updates and at the end, `fgd.safetensors` is written atomically with
//! the weights, the batch norms' running statistics, the normalisation and
//! the loss on up to [`HELD_OUT_WINDOWS`] test windows (reported only:
//! nothing is chosen by it, so the test split stays unseen by training);
//! a killed run leaves its
//! last checkpoint, which is usable as it is (there is no resume: the
//! extractor is small and trained once per dataset).
//!
//! FGD values are comparable only between evaluations that use the same
//! extractor checkpoint; its sha256 goes into every evaluation report.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::network::{loss, Autoencoder, AutoencoderConfig, Norm, Stat, FRAMES};
use crate::model::config::{ConfigError, TrainConfig};
use crate::model::data::{Moments, Normaliser};
use crate::model::params::{self, Params, ParamsError};
use crate::optimizer::{learning_rate, AdamW};
use crate::train::LossMeans;
use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::manifest::BuildJson;
use gestadapt_dataset::shard::reader::{Reader, ReaderError, Split};

/// The checkpoint's file name in the run directory.
pub const FILE: &str = "fgd.safetensors";
pub const SCHEMA_VERSION: &str = "gestadapt.fgd/1";
const META_KEY: &str = "gestadapt";
/// Test windows the held-out loss is measured on (the first, in file
/// order).
pub const HELD_OUT_WINDOWS: usize = 512;
/// Windows per forward pass when extracting features.
const CHUNK: usize = 256;

/// The extractor's configuration: `configs/fgd.toml` by default.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FgdConfig {
    pub model: AutoencoderConfig,
    pub train: TrainConfig,
}

pub const DEFAULT_CONFIG: &str = include_str!("../../../../configs/fgd.toml");

impl FgdConfig {
    pub fn default_config() -> FgdConfig {
        FgdConfig::parse(DEFAULT_CONFIG, "configs/fgd.toml")
            .expect("the shipped FGD config is valid")
    }

    pub fn read(path: &Path) -> Result<FgdConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::File {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        FgdConfig::parse(&text, &path.display().to_string())
    }

    pub fn parse(text: &str, origin: &str) -> Result<FgdConfig, ConfigError> {
        let config: FgdConfig = toml::from_str(text).map_err(|e| ConfigError::File {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.model.channels == 0 || self.model.features == 0 {
            return Err(ConfigError::Invalid(
                "model.channels and model.features must be positive".into(),
            ));
        }
        self.train.validate()
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serialises")
    }
}

/// What the checkpoint says about its run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub schema: String,
    pub gestadapt_version: String,
    pub step: u64,
    pub config: FgdConfig,
    /// sha256 of every train shard, in build.json order.
    pub shards: Vec<String>,
    /// Mean training loss of the last (up to) 10 updates.
    pub train_loss: Option<f64>,
    /// Loss on held-out test windows with the running statistics.
    pub held_out_loss: Option<f64>,
    pub held_out_windows: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum FgdError {
    #[error(transparent)]
    Reader(#[from] ReaderError),
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Options that do not fit the inputs or the run (the CLI treats it as a
    /// usage error).
    #[error("{0}")]
    Request(String),
    #[error("the loss became {loss} at update {step}; lower train.lr (no checkpoint was written for it)")]
    Diverged { step: u64, loss: f64 },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> FgdError + '_ {
    move |source| FgdError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Progress reports.
#[derive(Clone, Debug)]
pub enum Event {
    Started {
        steps: u64,
        windows: u64,
        parameters: usize,
    },
    Update {
        step: u64,
        loss: f64,
    },
    Checkpoint {
        step: u64,
        held_out_loss: Option<f64>,
    },
}

/// How a run ended.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    pub steps: u64,
    pub windows: u64,
    pub parameters: usize,
    pub first_loss: Option<f64>,
    pub last_loss: Option<f64>,
    pub held_out_loss: Option<f64>,
    pub held_out_windows: usize,
    pub seconds: f64,
    pub checkpoint: PathBuf,
}

/// Normalised windows as a (B, 34, 123) tensor.
fn batch_tensor(
    windows: &[&[f32]],
    normaliser: &Normaliser,
    device: &Device,
) -> candle_core::Result<Tensor> {
    let mut values = Vec::with_capacity(windows.len() * FRAMES * FEATURE_DIM);
    for w in windows {
        let mut frames = w.to_vec();
        normaliser.normalise(&mut frames);
        values.extend(frames);
    }
    Tensor::from_vec(values, (windows.len(), FRAMES, FEATURE_DIM), device)
}

/// The mean loss over `windows` with the running statistics.
fn held_out_loss(
    model: &Autoencoder,
    stats: &[Stat],
    normaliser: &Normaliser,
    windows: &[Vec<f32>],
) -> candle_core::Result<Option<f64>> {
    if windows.is_empty() {
        return Ok(None);
    }
    let device = crate::model::device();
    let mut total = 0.0;
    for chunk in windows.chunks(CHUNK) {
        let refs: Vec<&[f32]> = chunk.iter().map(|w| w.as_slice()).collect();
        let x = batch_tensor(&refs, normaliser, &device)?;
        let mut norm = Norm::Running(stats);
        let features = model.encode(&x, &mut norm)?;
        let out = model.decode(&features, &mut norm)?;
        let l = loss(&out, &x)?.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        total += l * chunk.len() as f64;
    }
    Ok(Some(total / windows.len() as f64))
}

/// What `train-fgd` is asked to do.
pub struct TrainOptions {
    pub shards: PathBuf,
    pub out: PathBuf,
    pub config: FgdConfig,
}

/// Trains the extractor and writes its checkpoint into `options.out`.
pub fn train(options: &TrainOptions, on: &mut dyn FnMut(Event)) -> Result<Outcome, FgdError> {
    let began = Instant::now();
    let config = &options.config;
    config
        .validate()
        .and_then(|()| config.train.check_sizes())
        .map_err(|e| FgdError::Request(e.to_string()))?;
    let t = &config.train;
    if options.out.join(FILE).exists() {
        return Err(FgdError::Request(format!(
            "{} holds an FGD extractor already; choose another --out (extractors are never overwritten: FGD values are comparable only under one)",
            options.out.display()
        )));
    }
    let build = BuildJson::read(&options.shards).map_err(|e| {
        FgdError::Reader(ReaderError::NotABuild {
            dir: options.shards.clone(),
            message: e.to_string(),
        })
    })?;
    let shards: Vec<String> = build
        .shards
        .iter()
        .filter(|s| s.path.starts_with("train/"))
        .map(|s| s.sha256.clone())
        .collect();
    let mut reader = Reader::open(&options.shards, &[], t.shuffle_buffer, t.seed)?;
    let mut moments = Moments::new(FEATURE_DIM);
    for motion in reader.stats_sample(t.stats_windows)? {
        moments.add(&motion);
    }
    let normaliser = moments.normaliser(t.min_std);
    let test = Split::open(&options.shards, "test")?;
    let ids: Vec<_> = test
        .entries
        .iter()
        .take(HELD_OUT_WINDOWS)
        .map(|e| e.id)
        .collect();
    let held_out_windows: Vec<Vec<f32>> = test.read(&ids)?.into_iter().map(|w| w.motion).collect();

    let device = crate::model::device();
    let mut params = Params::fresh(Rng::new(t.seed).fork(2), DType::F32, &device);
    let model = Autoencoder::new(&mut params, &config.model)?;
    let mut stats = model.fresh_stats();
    let mut optimiser = AdamW::new(params.vars(), t);
    std::fs::create_dir_all(&options.out).map_err(io(&options.out))?;
    let config_path = options.out.join("config.toml");
    gestadapt_formats::atomic::write(&config_path, config.to_toml().as_bytes())
        .map_err(io(&config_path))?;
    let log_path = options.out.join("loss.jsonl");
    gestadapt_formats::atomic::write(&log_path, b"").map_err(io(&log_path))?;
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .open(&log_path)
        .map_err(io(&log_path))?;
    on(Event::Started {
        steps: t.steps,
        windows: reader.windows(),
        parameters: params.count(),
    });
    let mut losses = LossMeans::default();
    let mut last_held_out = None;
    for step in 1..=t.steps {
        let windows: Vec<Vec<f32>> = (0..t.batch)
            .map(|_| reader.next_window().map(|w| w.motion))
            .collect::<Result<_, _>>()?;
        let refs: Vec<&[f32]> = windows.iter().map(|w| w.as_slice()).collect();
        let x = batch_tensor(&refs, &normaliser, &device)?;
        let mut seen = Vec::new();
        let mut norm = Norm::Batch(&mut seen);
        let features = model.encode(&x, &mut norm)?;
        let out = model.decode(&features, &mut norm)?;
        let l = loss(&out, &x)?;
        let value = l.to_dtype(DType::F64)?.to_scalar::<f64>()?;
        if !value.is_finite() {
            return Err(FgdError::Diverged { step, loss: value });
        }
        let grads = l.backward()?;
        let lr = learning_rate(t, step);
        optimiser.update(params.vars(), &grads, lr)?;
        for (running, batch) in stats.iter_mut().zip(&seen) {
            running.update(batch);
        }
        losses.push(value);
        let line = serde_json::json!({"step": step, "loss": value, "lr": lr});
        writeln!(log, "{line}").map_err(io(&log_path))?;
        on(Event::Update { step, loss: value });
        if step % t.checkpoint_every == 0 || step == t.steps {
            last_held_out = held_out_loss(&model, &stats, &normaliser, &held_out_windows)?;
            let meta = Meta {
                schema: SCHEMA_VERSION.to_string(),
                gestadapt_version: env!("CARGO_PKG_VERSION").to_string(),
                step,
                config: config.clone(),
                shards: shards.clone(),
                train_loss: losses.last(),
                held_out_loss: last_held_out,
                held_out_windows: held_out_windows.len(),
            };
            save(&options.out, &meta, &params, &stats, &normaliser)?;
            on(Event::Checkpoint {
                step,
                held_out_loss: last_held_out,
            });
        }
    }
    Ok(Outcome {
        steps: t.steps,
        windows: reader.windows(),
        parameters: params.count(),
        first_loss: losses.first(),
        last_loss: losses.last(),
        held_out_loss: last_held_out,
        held_out_windows: held_out_windows.len(),
        seconds: began.elapsed().as_secs_f64(),
        checkpoint: options.out.join(FILE),
    })
}

const WEIGHT: &str = "model/";

fn save(
    dir: &Path,
    meta: &Meta,
    params: &Params,
    stats: &[Stat],
    normaliser: &Normaliser,
) -> Result<(), FgdError> {
    let mut tensors: Vec<(String, Tensor)> = params
        .vars()
        .iter()
        .map(|(name, var)| (format!("{WEIGHT}{name}"), var.as_tensor().clone()))
        .collect();
    let vector = |v: &[f32]| Tensor::from_slice(v, v.len(), &Device::Cpu);
    for (i, stat) in stats.iter().enumerate() {
        tensors.push((format!("running/{i}.mean"), vector(&stat.mean)?));
        tensors.push((format!("running/{i}.var"), vector(&stat.var)?));
    }
    tensors.push(("normaliser/mean".into(), vector(&normaliser.mean)?));
    tensors.push(("normaliser/std".into(), vector(&normaliser.std)?));
    let text = serde_json::to_string(meta).expect("metadata serialises");
    params::save(
        &dir.join(FILE),
        &tensors,
        HashMap::from([(META_KEY.to_string(), text)]),
    )?;
    Ok(())
}

/// A trained extractor, frozen: windows in, FGD features out.
pub struct Extractor {
    pub meta: Meta,
    /// sha256 of the checkpoint file, for reports.
    pub sha256: String,
    model: Autoencoder,
    stats: Vec<Stat>,
    normaliser: Normaliser,
    device: Device,
}

impl Extractor {
    /// Reads `dir/fgd.safetensors`.
    pub fn load(dir: &Path) -> Result<Extractor, FgdError> {
        let path = dir.join(FILE);
        let invalid = |message: String| FgdError::Invalid {
            path: path.clone(),
            message,
        };
        let sha256 = gestadapt_dataset::checksum::file_sha256(&path).map_err(io(&path))?;
        let (mut tensors, metadata) = params::load(&path)?;
        let meta: Meta = params::read_meta(&metadata, META_KEY, SCHEMA_VERSION, "an FGD extractor")
            .map_err(invalid)?;
        meta.config.validate().map_err(|e| invalid(e.to_string()))?;
        let weights: HashMap<String, Tensor> = tensors
            .iter()
            .filter_map(|(k, t)| k.strip_prefix(WEIGHT).map(|n| (n.to_string(), t.clone())))
            .collect();
        let mut vector = |name: &str| params::take_vector(&mut tensors, name).map_err(invalid);
        let normaliser = Normaliser {
            mean: vector("normaliser/mean")?,
            std: vector("normaliser/std")?,
        };
        if normaliser.mean.len() != FEATURE_DIM || normaliser.std.len() != FEATURE_DIM {
            return Err(invalid("the normalisation is not 123-D".into()));
        }
        let device = crate::model::device();
        let mut p = Params::frozen(&path, weights.clone(), DType::F32, &device);
        let model = Autoencoder::new(&mut p, &meta.config.model)?;
        if p.names().count() != weights.len() {
            return Err(invalid(format!(
                "{} weights stored, the extractor has {}",
                weights.len(),
                p.names().count()
            )));
        }
        let mut stats = Vec::new();
        for (i, &channels) in model.norm_channels().iter().enumerate() {
            let stat = Stat {
                mean: vector(&format!("running/{i}.mean"))?,
                var: vector(&format!("running/{i}.var"))?,
            };
            if stat.mean.len() != channels || stat.var.len() != channels {
                return Err(invalid(format!("running statistics {i} do not fit")));
            }
            stats.push(stat);
        }
        Ok(Extractor {
            meta,
            sha256,
            model,
            stats,
            normaliser,
            device,
        })
    }

    /// The feature vector of every window (34 × 123 raw frames each).
    pub fn features(&self, windows: &[&[f32]]) -> candle_core::Result<Vec<Vec<f64>>> {
        let mut out = Vec::with_capacity(windows.len());
        for chunk in windows.chunks(CHUNK) {
            let x = batch_tensor(chunk, &self.normaliser, &self.device)?;
            let f = self.model.encode(&x, &mut Norm::Running(&self.stats))?;
            for row in f.to_dtype(DType::F64)?.to_vec2::<f64>()? {
                out.push(row);
            }
        }
        Ok(out)
    }
}
