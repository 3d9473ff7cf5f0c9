//! The workspace-conditioned denoiser (paper §IV-B): one token per window
//! frame, a Transformer whose blocks do temporal self-attention, residual
//! cross-attention to six workspace tokens and an MLP, and separate output
//! heads for body/palm and fingers. It predicts the noise ε in the 30
//! target frames.
//!
//! Token t of the 34 (4 history + 30 target frames) is a linear map of
//! [motion slot, history slot, history flag, speech feature]: the motion
//! slot holds the noisy target frame (zero for history frames), the
//! history slot the observed frame (zero for target frames); then a
//! learned position embedding and the diffusion-step embedding are added.
//! Blocks are pre-norm: x += SelfAttn(LN(x)); x += CrossAttn(LN(x), C);
//! x += MLP(LN(x)). The `no_workspace` ablation drops C and the
//! cross-attention; the `holistic` one has a single 111-D head.

use candle_core::{DType, Device, Result, Tensor};

use super::config::ModelConfig;
use super::layers::{Attention, AudioEncoder, LayerNorm, Linear, Mlp, WorkspaceTokens};
use super::params::{Init, Made, Params};
use gestadapt_dataset::shard::{HISTORY, STORED, TARGET};

/// One Transformer block.
struct Block {
    norm_self: LayerNorm,
    self_attention: Attention,
    cross: Option<(LayerNorm, Attention)>,
    norm_mlp: LayerNorm,
    mlp: Mlp,
}

impl Block {
    fn new(p: &mut Params, name: &str, c: &ModelConfig) -> Made<Block> {
        let cross = if c.workspace {
            Some((
                LayerNorm::new(p, &format!("{name}.norm_cross"), c.d_model)?,
                Attention::new(p, &format!("{name}.cross"), c.d_model, c.heads)?,
            ))
        } else {
            None
        };
        Ok(Block {
            norm_self: LayerNorm::new(p, &format!("{name}.norm_self"), c.d_model)?,
            self_attention: Attention::new(p, &format!("{name}.self"), c.d_model, c.heads)?,
            cross,
            norm_mlp: LayerNorm::new(p, &format!("{name}.norm_mlp"), c.d_model)?,
            mlp: Mlp::new(p, &format!("{name}.mlp"), c.d_model, c.ffn)?,
        })
    }

    fn forward(&self, x: &Tensor, workspace: Option<&Tensor>) -> Result<Tensor> {
        let h = self.norm_self.forward(x)?;
        let mut x = (x + self.self_attention.forward(&h, &h)?)?;
        if let (Some((norm, attention)), Some(c)) = (&self.cross, workspace) {
            x = (&x + attention.forward(&norm.forward(&x)?, c)?)?;
        }
        &x + self.mlp.forward(&self.norm_mlp.forward(&x)?)?
    }
}

/// What the denoiser sees for a batch of B windows, all normalised.
pub struct Inputs<'a> {
    /// (B, 30, F): the noisy target frames x_k.
    pub noisy: &'a Tensor,
    /// (B, 4, F): the observed history frames.
    pub history: &'a Tensor,
    /// (B, 36266): the window's audio in [−1, 1].
    pub audio: &'a Tensor,
    /// (B, 6): the workspace box (lx, ux, ly, uy, lz, uz), arm lengths.
    pub workspace: &'a Tensor,
    /// The diffusion step k ∈ 1..=K of each window.
    pub steps: &'a [usize],
}

/// The denoiser ε_θ(x_k, k, history, audio, workspace).
pub struct Denoiser {
    config: ModelConfig,
    input: Linear,
    position: Tensor,
    time_up: Linear,
    time_down: Linear,
    audio: AudioEncoder,
    workspace: Option<WorkspaceTokens>,
    blocks: Vec<Block>,
    final_norm: LayerNorm,
    heads: Vec<Linear>,
}

impl Denoiser {
    /// Makes (or, from loaded `p`, restores) every parameter.
    pub fn new(p: &mut Params, config: &ModelConfig) -> Made<Denoiser> {
        let f = config.representation.dim();
        let d = config.d_model;
        let input_dim = 2 * f + 1 + config.audio_dim;
        let blocks = (0..config.blocks)
            .map(|i| Block::new(p, &format!("block{i}"), config))
            .collect::<Made<_>>()?;
        let heads = config
            .representation
            .heads()
            .iter()
            .enumerate()
            .map(|(i, &width)| Linear::new(p, &format!("head{i}"), d, width))
            .collect::<Made<_>>()?;
        Ok(Denoiser {
            config: config.clone(),
            input: Linear::new(p, "input", input_dim, d)?,
            position: p.get("position", &[STORED, d], Init::Normal(0.02))?,
            time_up: Linear::new(p, "time.up", config.time_dim, d)?,
            time_down: Linear::new(p, "time.down", d, d)?,
            audio: AudioEncoder::new(p, "audio", config.audio_channels, config.audio_dim)?,
            workspace: if config.workspace {
                Some(WorkspaceTokens::new(p, "workspace", d)?)
            } else {
                None
            },
            blocks,
            final_norm: LayerNorm::new(p, "final_norm", d)?,
            heads,
        })
    }

    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// ε̂ for the 30 target frames: (B, 30, F).
    pub fn forward(&self, inputs: &Inputs) -> Result<Tensor> {
        let conditioning = self.condition(inputs.history, inputs.audio, inputs.workspace)?;
        self.denoise(&conditioning, inputs.noisy, inputs.steps)
    }

    /// What a window contributes besides its noisy frames: the history
    /// slot and flag, the speech features and the workspace tokens. A
    /// sampler computes it once per window and reuses it at every step.
    pub fn condition(
        &self,
        history: &Tensor,
        audio: &Tensor,
        workspace: &Tensor,
    ) -> Result<Conditioning> {
        let (b, _, f) = history.dims3()?;
        let (dtype, device) = (history.dtype(), history.device());
        let zeros = Tensor::zeros((b, TARGET, f), dtype, device)?;
        let history_slot = Tensor::cat(&[history, &zeros], 1)?;
        let flag: Vec<f32> = (0..STORED).map(|t| (t < HISTORY) as u8 as f32).collect();
        let flag = Tensor::from_vec(flag, (1, STORED, 1), device)?
            .to_dtype(dtype)?
            .broadcast_as((b, STORED, 1))?;
        let speech = self.audio.forward(audio)?; // (B, 34, A)
        let rest = Tensor::cat(&[&history_slot, &flag.contiguous()?, &speech], 2)?;
        let workspace = match &self.workspace {
            Some(tokens) => Some(tokens.forward(workspace)?),
            None => None,
        };
        Ok(Conditioning { rest, workspace })
    }

    /// ε̂ for noisy target frames (B, 30, F) at `steps`, given the
    /// windows' [`Conditioning`].
    pub fn denoise(
        &self,
        conditioning: &Conditioning,
        noisy: &Tensor,
        steps: &[usize],
    ) -> Result<Tensor> {
        let (b, _, f) = noisy.dims3()?;
        let (dtype, device) = (noisy.dtype(), noisy.device());
        let motion_slot =
            Tensor::cat(&[&Tensor::zeros((b, HISTORY, f), dtype, device)?, noisy], 1)?;
        let tokens = Tensor::cat(&[&motion_slot, &conditioning.rest], 2)?;

        let time = step_embedding(steps, self.config.time_dim, dtype, device)?;
        let time = self
            .time_down
            .forward(&self.time_up.forward(&time)?.silu()?)?; // (B, D)
        let mut x = self
            .input
            .forward(&tokens)?
            .broadcast_add(&self.position)?
            .broadcast_add(&time.unsqueeze(1)?)?;
        for block in &self.blocks {
            x = block.forward(&x, conditioning.workspace.as_ref())?;
        }
        let x = self.final_norm.forward(&x.narrow(1, HISTORY, TARGET)?)?;
        let outputs = self
            .heads
            .iter()
            .map(|head| head.forward(&x))
            .collect::<Result<Vec<_>>>()?;
        Tensor::cat(&outputs, 2)
    }
}

/// A batch of windows' conditioning, from [`Denoiser::condition`].
pub struct Conditioning {
    /// (B, 34, F + 1 + A): history slot, history flag, speech features.
    rest: Tensor,
    /// (B, 6, D): the workspace tokens (none for `no_workspace`).
    workspace: Option<Tensor>,
}

/// The transformer-style sinusoidal embedding of each step k: half sines,
/// half cosines of k·10000^(−i/half).
fn step_embedding(steps: &[usize], dim: usize, dtype: DType, device: &Device) -> Result<Tensor> {
    let half = dim / 2;
    let mut values = Vec::with_capacity(steps.len() * dim);
    for &k in steps {
        let angles =
            (0..half).map(|i| k as f64 * (-(10_000f64.ln()) * i as f64 / half as f64).exp());
        let (sin, cos): (Vec<f64>, Vec<f64>) = angles.map(|a| (a.sin(), a.cos())).unzip();
        values.extend(sin.into_iter().chain(cos).map(|v| v as f32));
    }
    Tensor::from_vec(values, (steps.len(), dim), device)?.to_dtype(dtype)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::config::{Config, Representation};
    use crate::model::layers::tests::random;
    use gestadapt_dataset::rng::Rng;
    use gestadapt_dataset::shard::AUDIO_SAMPLES;

    fn denoise(model: &Denoiser, workspace: &[f64; 6], seed: u64) -> Vec<f32> {
        let f = model.config().representation.dim();
        let mut rng = Rng::new(seed);
        let noisy = random(&mut rng, &[2, TARGET, f], 1.0)
            .to_dtype(DType::F32)
            .unwrap();
        let history = random(&mut rng, &[2, HISTORY, f], 1.0)
            .to_dtype(DType::F32)
            .unwrap();
        let audio = random(&mut rng, &[2, AUDIO_SAMPLES], 0.1)
            .to_dtype(DType::F32)
            .unwrap();
        let boxes: Vec<f64> = workspace.iter().chain(workspace).copied().collect();
        let workspace = Tensor::from_vec(boxes, (2, 6), &Device::Cpu)
            .unwrap()
            .to_dtype(DType::F32)
            .unwrap();
        let out = model
            .forward(&Inputs {
                noisy: &noisy,
                history: &history,
                audio: &audio,
                workspace: &workspace,
                steps: &[3, 400],
            })
            .unwrap();
        assert_eq!(out.dims(), &[2, TARGET, f]);
        out.flatten_all().unwrap().to_vec1().unwrap()
    }

    fn tiny(workspace: bool, representation: Representation) -> Denoiser {
        let mut config = Config::preset("tiny").unwrap().model;
        config.workspace = workspace;
        config.representation = representation;
        let mut p = Params::fresh(Rng::new(1), DType::F32, &Device::Cpu);
        Denoiser::new(&mut p, &config).unwrap()
    }

    const NARROW: [f64; 6] = [-0.3, 0.3, -0.5, 0.0, 0.1, 0.4];
    const WIDE: [f64; 6] = [-1.2, 1.2, -1.0, 0.6, -0.2, 1.1];

    #[test]
    fn the_full_model_reads_the_box_and_no_workspace_ignores_it() {
        let full = tiny(true, Representation::Factorised);
        let (a, b) = (denoise(&full, &NARROW, 5), denoise(&full, &WIDE, 5));
        let change = a
            .iter()
            .zip(&b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max);
        assert!(change > 1e-3, "the box changed the output by only {change}");

        let ablated = tiny(false, Representation::Factorised);
        assert_eq!(denoise(&ablated, &NARROW, 5), denoise(&ablated, &WIDE, 5));
    }

    #[test]
    fn the_holistic_model_has_one_111_wide_head_and_steps_embed_as_sinusoids() {
        let holistic = tiny(true, Representation::Holistic);
        assert_eq!(holistic.heads.len(), 1);
        let out = denoise(&holistic, &NARROW, 6);
        assert!(out.iter().all(|v| v.is_finite()));
        let e1 = step_embedding(&[3], 32, DType::F64, &Device::Cpu)
            .unwrap()
            .to_vec2::<f64>()
            .unwrap();
        assert!((e1[0][0] - 3f64.sin()).abs() < 1e-7 && (e1[0][16] - 3f64.cos()).abs() < 1e-7);
    }
}
