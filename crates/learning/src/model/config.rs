//! A training run's whole configuration — the network, the diffusion
//! schedule and the optimisation — with the `paper` and `tiny` presets
//! (`configs/*.toml`, embedded), TOML reading and validation.

use std::path::Path;

use serde::{Deserialize, Serialize};

/// Which motion representation the model generates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Representation {
    /// The 123-D features: a 33-D body/palm head and a 90-D finger head.
    Factorised,
    /// The 111-D world-frame directions of the 37 unified bones, one head
    /// (the paper's holistic ablation, docs/data-contract.md), derived on load.
    Holistic,
}

impl Representation {
    /// Dimensions per frame.
    pub fn dim(self) -> usize {
        match self {
            Representation::Factorised => gestadapt_dataset::features::FEATURE_DIM,
            Representation::Holistic => 3 * (gestadapt_dataset::skeleton::JOINT_COUNT - 1),
        }
    }

    /// Widths of the output heads, in output order.
    pub fn heads(self) -> &'static [usize] {
        match self {
            Representation::Factorised => &[33, 90],
            Representation::Holistic => &[111],
        }
    }
}

/// The denoiser (`network.rs`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    pub representation: Representation,
    /// false: the `no_workspace` ablation (no workspace tokens, no
    /// cross-attention).
    pub workspace: bool,
    /// Token width D.
    pub d_model: usize,
    /// Transformer blocks.
    pub blocks: usize,
    /// Attention heads (D must divide by it).
    pub heads: usize,
    /// Hidden width of each block's MLP.
    pub ffn: usize,
    /// Widths of the speech encoder's first three convolutions.
    pub audio_channels: [usize; 3],
    /// Speech features per motion frame (the paper's 32).
    pub audio_dim: usize,
    /// Width of the sinusoidal diffusion-step embedding (even).
    pub time_dim: usize,
}

/// The DDPM noise schedule: `steps` linear betas from start to end, and
/// what the network is trained to predict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionConfig {
    pub steps: usize,
    pub beta_start: f64,
    pub beta_end: f64,
    /// The network's output (absent in files written before it existed:
    /// `epsilon`, the paper's).
    #[serde(default)]
    pub prediction: Prediction,
}

/// What the denoiser's output is.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Prediction {
    /// The noise ε (the paper, §IV-B).
    #[default]
    Epsilon,
    /// The clean target frames x₀ (MDM's choice for motion).
    Sample,
    /// v = √ᾱ ε − √(1 − ᾱ) x₀ (Salimans & Ho, 2022): x̂₀ = √ᾱ x_k − √(1 − ᾱ) v̂
    /// starts from the noisy frames themselves where the noise is small, and
    /// from the network's answer where it is large.
    Velocity,
}

/// Optimisation and data reading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Windows per update.
    pub batch: usize,
    /// Updates in the run; also the length of the learning-rate schedule.
    pub steps: u64,
    /// Peak learning rate, reached after the linear warm-up.
    pub lr: f64,
    pub warmup_steps: u64,
    /// The cosine decay after the warm-up ends at `lr · min_lr_ratio`.
    pub min_lr_ratio: f64,
    /// AdamW's decoupled weight decay (on every parameter).
    pub weight_decay: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// The gradient's global L2 norm is clipped to this (0: no clipping).
    pub clip_norm: f64,
    /// Seeds the initialisation, the data order and the noise.
    pub seed: u64,
    /// Windows in the shuffle buffer.
    pub shuffle_buffer: usize,
    /// Updates between checkpoints (the last update always writes one).
    pub checkpoint_every: u64,
    /// Windows read for the normalisation statistics.
    pub stats_windows: usize,
    /// Standard deviations below this are raised to it before normalising,
    /// so near-constant dimensions are not blown up.
    pub min_std: f64,
    /// Weight of the velocity term: the mean square error of the clean
    /// estimate's frame-to-frame differences (from the last history frame
    /// on), added to the prediction loss (absent in older files: 0, the
    /// paper's loss alone).
    #[serde(default)]
    pub velocity_weight: f64,
}

/// A training run's configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub model: ModelConfig,
    pub diffusion: DiffusionConfig,
    pub train: TrainConfig,
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("no preset `{0}` (there are: paper, tiny)")]
    NoPreset(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("configuration: {0}")]
    Invalid(String),
}

/// Most windows a shuffle buffer or a normalisation sample may hold
/// (`train.shuffle_buffer`, `train.stats_windows`): each window is about
/// 90 kB with its audio, so this is some 6 GB; the presets use 4096 and
/// 20000.
pub const MAX_BUFFERED_WINDOWS: usize = 1 << 16;

/// Most diffusion steps a schedule may have (`diffusion.steps`; the paper
/// uses 500): the schedule and the samplers hold a few values per step.
pub const MAX_DIFFUSION_STEPS: usize = 100_000;

/// The presets by name, as shipped in `configs/`.
pub const PRESETS: [(&str, &str); 2] = [
    ("paper", include_str!("../../../../configs/paper.toml")),
    ("tiny", include_str!("../../../../configs/tiny.toml")),
];

impl Config {
    pub fn preset(name: &str) -> Result<Config, ConfigError> {
        let (_, text) = PRESETS
            .iter()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| ConfigError::NoPreset(name.to_string()))?;
        Config::parse(text, &format!("preset {name}"))
    }

    pub fn read(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::File {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        Config::parse(&text, &path.display().to_string())
    }

    /// Parses and validates TOML; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::File {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        config.validate()?;
        Ok(config)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serialises")
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        let m = &self.model;
        let d = &self.diffusion;
        let checks: [(bool, &str); 7] = [
            (
                m.d_model > 0 && m.heads > 0 && m.d_model.is_multiple_of(m.heads),
                "model.d_model must be a positive multiple of model.heads",
            ),
            (m.blocks > 0, "model.blocks must be at least 1"),
            (
                m.ffn > 0 && m.audio_dim > 0,
                "model.ffn and model.audio_dim must be positive",
            ),
            (
                m.audio_channels.iter().all(|&c| c > 0),
                "model.audio_channels must be positive",
            ),
            (
                m.time_dim >= 2 && m.time_dim.is_multiple_of(2),
                "model.time_dim must be even and at least 2",
            ),
            (
                (2..=MAX_DIFFUSION_STEPS).contains(&d.steps),
                "diffusion.steps must be in 2..=100000",
            ),
            (
                0.0 < d.beta_start && d.beta_start <= d.beta_end && d.beta_end < 1.0,
                "diffusion betas must satisfy 0 < beta_start <= beta_end < 1",
            ),
        ];
        first_failure(&checks)?;
        self.train.validate()
    }
}

impl TrainConfig {
    /// The checks every training run needs (the model's and the FGD
    /// extractor's alike).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let t = self;
        let checks: [(bool, &str); 8] = [
            (
                t.batch > 0 && t.steps > 0,
                "train.batch and train.steps must be positive",
            ),
            (t.lr > 0.0 && t.lr.is_finite(), "train.lr must be positive"),
            (
                (0.0..=1.0).contains(&t.min_lr_ratio),
                "train.min_lr_ratio must be in [0, 1]",
            ),
            (
                (0.0..1.0).contains(&t.beta1) && (0.0..1.0).contains(&t.beta2) && t.eps > 0.0,
                "train.beta1/beta2 must be in [0, 1) and train.eps positive",
            ),
            (
                t.weight_decay >= 0.0 && t.clip_norm >= 0.0,
                "train.weight_decay and train.clip_norm must not be negative",
            ),
            (
                t.shuffle_buffer > 0 && t.checkpoint_every > 0 && t.stats_windows > 0,
                "train.shuffle_buffer, checkpoint_every and stats_windows must be positive",
            ),
            (t.min_std > 0.0, "train.min_std must be positive"),
            (
                t.velocity_weight >= 0.0 && t.velocity_weight.is_finite(),
                "train.velocity_weight must not be negative",
            ),
        ];
        first_failure(&checks)
    }

    /// The sizes that set a run's memory within their caps: `batch` within
    /// the process's `max_batch` limit (`--limit`), `shuffle_buffer` and
    /// `stats_windows` within [`MAX_BUFFERED_WINDOWS`]. Checked before a
    /// run (new or resumed) allocates, not when a trained model is only
    /// loaded to sample with.
    pub fn check_sizes(&self) -> Result<(), ConfigError> {
        gestadapt_formats::limits::limits()
            .check_batch("train.batch", self.batch)
            .map_err(|e| ConfigError::Invalid(e.to_string()))?;
        for (name, windows) in [
            ("train.shuffle_buffer", self.shuffle_buffer),
            ("train.stats_windows", self.stats_windows),
        ] {
            if windows > MAX_BUFFERED_WINDOWS {
                return Err(ConfigError::Invalid(format!(
                    "{name} is {windows} windows, above the most a run may hold, \
                     {MAX_BUFFERED_WINDOWS}"
                )));
            }
        }
        Ok(())
    }
}

fn first_failure(checks: &[(bool, &str)]) -> Result<(), ConfigError> {
    match checks.iter().find(|(ok, _)| !ok) {
        Some((_, message)) => Err(ConfigError::Invalid(message.to_string())),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_parse_and_round_trip_through_toml() {
        for (name, _) in PRESETS {
            let config = Config::preset(name).unwrap();
            assert_eq!(Config::parse(&config.to_toml(), "again").unwrap(), config);
        }
        let paper = Config::preset("paper").unwrap();
        assert_eq!((paper.model.d_model, paper.model.blocks), (512, 8));
        assert_eq!(paper.train.steps, 780_000);
        assert_eq!(paper.diffusion.steps, 500);
        assert!(matches!(
            Config::preset("huge"),
            Err(ConfigError::NoPreset(_))
        ));
    }

    #[test]
    fn bad_configurations_are_named() {
        let mut config = Config::preset("tiny").unwrap();
        config.model.heads = 5;
        assert!(config
            .validate()
            .unwrap_err()
            .to_string()
            .contains("multiple of model.heads"));
        let text = Config::preset("tiny")
            .unwrap()
            .to_toml()
            .replace("blocks = 2", "blocks = 2\nlayers = 3");
        let err = Config::parse(&text, "my.toml").unwrap_err().to_string();
        assert!(
            err.starts_with("my.toml:") && err.contains("layers"),
            "{err}"
        );
        let mut huge = Config::preset("tiny").unwrap();
        huge.diffusion.steps = 1 << 40;
        assert_eq!(
            huge.validate().unwrap_err().to_string(),
            "configuration: diffusion.steps must be in 2..=100000"
        );
        assert_eq!(Representation::Holistic.dim(), 111);
        assert_eq!(
            Representation::Factorised.heads().iter().sum::<usize>(),
            123
        );
    }

    #[test]
    fn sizes_that_set_a_runs_memory_are_capped() {
        let paper = Config::preset("paper").unwrap();
        paper.train.check_sizes().unwrap();
        let mut t = paper.train.clone();
        t.batch = 100_000_000;
        assert_eq!(
            t.check_sizes().unwrap_err().to_string(),
            "configuration: train.batch is 100000000 windows, above the limit max_batch = 4096 \
             (raise it with --limit max_batch=VALUE)"
        );
        let mut t = paper.train.clone();
        t.shuffle_buffer = 1 << 30;
        assert_eq!(
            t.check_sizes().unwrap_err().to_string(),
            "configuration: train.shuffle_buffer is 1073741824 windows, above the most a run \
             may hold, 65536"
        );
        let mut t = paper.train;
        t.stats_windows = MAX_BUFFERED_WINDOWS + 1;
        assert!(t
            .check_sizes()
            .unwrap_err()
            .to_string()
            .contains("train.stats_windows is 65537"));
    }
}
