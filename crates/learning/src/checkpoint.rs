//! A training run's checkpoint: one safetensors file, written atomically,
//! holding the weights, both AdamW moments and the normalisation, with the
//! configuration, step, generator state, reader position and the train
//! shards' checksums in its metadata — everything a resumed run needs to
//! continue bit for bit, and everything sampling needs to load the model.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::model::config::Config;
use crate::model::data::Normaliser;
use crate::model::network::Denoiser;
use crate::model::params::{self, Params, ParamsError};
use crate::optimizer::AdamW;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::reader::Position;

/// The checkpoint's file name inside a run directory.
pub const FILE: &str = "checkpoint.safetensors";
/// Version stamped in the metadata.
pub const SCHEMA_VERSION: &str = "gestadapt.checkpoint/1";
/// The metadata key holding [`Meta`] as JSON.
const META_KEY: &str = "gestadapt";

/// What the checkpoint says about its run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    pub schema: String,
    pub gestadapt_version: String,
    /// Updates done.
    pub step: u64,
    pub config: Config,
    /// The corpora trained on (empty: all).
    pub corpora: Vec<String>,
    /// Only this many of their windows, spread evenly (`train --windows`);
    /// absent: all.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub windows: Option<u64>,
    /// sha256 of every train shard, in build.json order.
    pub shards: Vec<String>,
    /// The noise and timestep generator after `step` updates.
    pub rng: Rng,
    pub reader: Position,
}

/// A run's state, borrowed for writing.
pub struct State<'a> {
    pub meta: &'a Meta,
    pub params: &'a Params,
    pub optimiser: &'a AdamW,
    pub normaliser: &'a Normaliser,
}

/// A checkpoint as read.
pub struct Loaded {
    pub path: PathBuf,
    pub meta: Meta,
    pub normaliser: Normaliser,
    /// Weights by parameter name.
    pub weights: HashMap<String, Tensor>,
    tensors: HashMap<String, Tensor>,
}

/// Why a checkpoint cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error(transparent)]
    Params(#[from] ParamsError),
    #[error("{}: {message}", path.display())]
    Invalid { path: PathBuf, message: String },
    #[error("{}: {source}", path.display())]
    Candle {
        path: PathBuf,
        source: candle_core::Error,
    },
}

const WEIGHT: &str = "model/";
const MOMENT_M: &str = "adam_m/";
const MOMENT_V: &str = "adam_v/";

/// Writes `dir/checkpoint.safetensors` (through a temporary file).
pub fn save(dir: &Path, state: &State) -> Result<(), CheckpointError> {
    let path = dir.join(FILE);
    let candle = |source| CheckpointError::Candle {
        path: path.clone(),
        source,
    };
    let mut tensors = Vec::new();
    let vars = state.params.vars();
    for (k, (name, var)) in vars.iter().enumerate() {
        tensors.push((format!("{WEIGHT}{name}"), var.as_tensor().clone()));
        for (prefix, moment) in [
            (MOMENT_M, &state.optimiser.m[k]),
            (MOMENT_V, &state.optimiser.v[k]),
        ] {
            let t = Tensor::from_slice(moment, var.shape(), &Device::Cpu).map_err(candle)?;
            tensors.push((format!("{prefix}{name}"), t));
        }
    }
    for (name, values) in [
        ("normaliser/mean", &state.normaliser.mean),
        ("normaliser/std", &state.normaliser.std),
    ] {
        tensors.push((
            name.to_string(),
            Tensor::from_slice(values, values.len(), &Device::Cpu).map_err(candle)?,
        ));
    }
    let meta = serde_json::to_string(state.meta).expect("metadata serialises");
    params::save(
        &path,
        &tensors,
        HashMap::from([(META_KEY.to_string(), meta)]),
    )?;
    Ok(())
}

/// Only the metadata of `dir/checkpoint.safetensors` (its configuration,
/// step, corpora), without reading the weights.
pub fn load_meta(dir: &Path) -> Result<Meta, CheckpointError> {
    let path = dir.join(FILE);
    let metadata = params::load_metadata(&path)?;
    params::read_meta(
        &metadata,
        META_KEY,
        SCHEMA_VERSION,
        "a gestadapt checkpoint",
    )
    .map_err(|message| CheckpointError::Invalid {
        path: path.clone(),
        message,
    })
}

/// Reads `dir/checkpoint.safetensors`.
pub fn load(dir: &Path) -> Result<Loaded, CheckpointError> {
    let path = dir.join(FILE);
    let invalid = |message: String| CheckpointError::Invalid {
        path: path.clone(),
        message,
    };
    let (mut tensors, metadata) = params::load(&path)?;
    let meta: Meta = params::read_meta(
        &metadata,
        META_KEY,
        SCHEMA_VERSION,
        "a gestadapt checkpoint",
    )
    .map_err(invalid)?;
    meta.config.validate().map_err(|e| invalid(e.to_string()))?;
    let mut vector = |name: &str| params::take_vector(&mut tensors, name).map_err(invalid);
    let normaliser = Normaliser {
        mean: vector("normaliser/mean")?,
        std: vector("normaliser/std")?,
    };
    if normaliser.mean.len() != meta.config.model.representation.dim()
        || normaliser.std.len() != normaliser.mean.len()
    {
        return Err(invalid(
            "the normalisation does not fit the representation".into(),
        ));
    }
    let weights = tensors
        .iter()
        .filter_map(|(k, t)| k.strip_prefix(WEIGHT).map(|n| (n.to_string(), t.clone())))
        .collect();
    Ok(Loaded {
        path,
        meta,
        normaliser,
        weights,
        tensors,
    })
}

impl Loaded {
    /// The model with the checkpoint's weights, as trainable parameters.
    pub fn model(
        &self,
        dtype: DType,
        device: &Device,
    ) -> Result<(Params, Denoiser), CheckpointError> {
        let p = Params::loaded(&self.path, self.weights.clone(), dtype, device);
        self.made(p)
    }

    /// The model with the checkpoint's weights, frozen: for sampling.
    pub fn frozen_model(&self, dtype: DType, device: &Device) -> Result<Denoiser, CheckpointError> {
        let p = Params::frozen(&self.path, self.weights.clone(), dtype, device);
        Ok(self.made(p)?.1)
    }

    fn made(&self, mut p: Params) -> Result<(Params, Denoiser), CheckpointError> {
        let model = Denoiser::new(&mut p, &self.meta.config.model)?;
        let made = p.names().count();
        if made != self.weights.len() {
            return Err(CheckpointError::Invalid {
                path: self.path.clone(),
                message: format!(
                    "{} weights stored, the model has {made}",
                    self.weights.len(),
                ),
            });
        }
        Ok((p, model))
    }

    /// The optimiser state for `params` (made by [`Loaded::model`]).
    pub fn optimiser(&self, params: &Params) -> Result<AdamW, CheckpointError> {
        let mut adam = AdamW::new(params.vars(), &self.meta.config.train);
        adam.step = self.meta.step;
        for (k, (name, var)) in params.vars().iter().enumerate() {
            for (prefix, moment) in [(MOMENT_M, &mut adam.m[k]), (MOMENT_V, &mut adam.v[k])] {
                let key = format!("{prefix}{name}");
                let t = self
                    .tensors
                    .get(&key)
                    .ok_or_else(|| CheckpointError::Invalid {
                        path: self.path.clone(),
                        message: format!(
                            "no `{key}` (a checkpoint without optimiser state cannot resume)"
                        ),
                    })?;
                let values =
                    t.flatten_all()
                        .and_then(|t| t.to_vec1::<f32>())
                        .map_err(|source| CheckpointError::Candle {
                            path: self.path.clone(),
                            source,
                        })?;
                if values.len() != var.elem_count() {
                    return Err(CheckpointError::Invalid {
                        path: self.path.clone(),
                        message: format!(
                            "`{key}` has {} values for {} weights",
                            values.len(),
                            var.elem_count()
                        ),
                    });
                }
                *moment = values;
            }
        }
        Ok(adam)
    }
}
