//! The FGD feature extractor: a convolutional gesture autoencoder over
//! 34-frame windows of the 123-D features, the shape of Trimodal's
//! `PoseEncoderConv` / `PoseDecoderConv` (Yoon et al. 2020, which BEAT and
//! DiffSHEG reuse), with batch norms.
//!
//! Encoder, (B, 34, 123) normalised frames → (B, F):
//! conv k3 → 32 → BN → leaky ReLU 0.2; conv k3 → 64 → BN → leaky ReLU;
//! conv k4 stride 2 → 64 → BN → leaky ReLU; conv k3 → 32; flatten (12 × 32);
//! linear 256 → BN; linear 128 → BN; linear F. (Trimodal's
//! `LeakyReLU(True)` after those two batch norms has slope 1, the identity,
//! so there is none here.) The feature is the encoder output: FGD compares
//! the distributions of these F-D vectors.
//!
//! Decoder, (B, F) → (B, 34, 123): linear 64 → BN; linear 4 × 34; four
//! channels of 34 frames; two stride-1 transposed convolutions k3 (each
//! the same as a convolution padded by 2, which is what they are here:
//! candle has no transposed-convolution backward) → 32 → BN → leaky ReLU;
//! conv k3 → 32; conv k3 → 123. Widths scale with `channels` (32 above).
//!
//! Batch norm normalises with the batch's statistics while training and
//! with running statistics afterwards, updated as PyTorch does (momentum
//! 0.1, unbiased batch variance); [`Norm`] says which. Activations run
//! channels-last, (B, L, C), so a batch norm over conv features is one
//! over the (B·L, C) rows.

use candle_core::{Result, Tensor};

use crate::model::layers::{leaky_relu, Conv1d, Linear};
use crate::model::params::{Init, Made, Params};
use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::shard::STORED;

/// PyTorch's default `BatchNorm1d` epsilon and momentum.
const EPS: f64 = 1e-5;
pub const MOMENTUM: f32 = 0.1;
const SLOPE: f64 = 0.2;

/// The extractor's shape, in `[model]` of its configuration.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoencoderConfig {
    /// The base width (Trimodal: 32).
    pub channels: usize,
    /// Size of the feature vector FGD compares (Trimodal: 32).
    pub features: usize,
}

/// One batch norm's running statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct Stat {
    pub mean: Vec<f32>,
    pub var: Vec<f32>,
}

impl Stat {
    fn fresh(channels: usize) -> Stat {
        Stat {
            mean: vec![0.0; channels],
            var: vec![1.0; channels],
        }
    }

    /// running ← (1 − m) running + m batch.
    pub fn update(&mut self, batch: &Stat) {
        for (r, b) in self.mean.iter_mut().zip(&batch.mean) {
            *r = (1.0 - MOMENTUM) * *r + MOMENTUM * b;
        }
        for (r, b) in self.var.iter_mut().zip(&batch.var) {
            *r = (1.0 - MOMENTUM) * *r + MOMENTUM * b;
        }
    }
}

/// Which statistics the batch norms use.
pub enum Norm<'a> {
    /// Training: the batch's own; each norm appends the batch mean and
    /// unbiased variance it saw, in the network's order.
    Batch(&'a mut Vec<Stat>),
    /// Evaluation: the running statistics, in the network's order.
    Running(&'a [Stat]),
}

/// Batch normalisation over the rows of (N, C), with a learned scale and
/// shift; `index` is its place in the network's order of batch norms.
pub struct BatchNorm {
    gamma: Tensor,
    beta: Tensor,
    index: usize,
}

impl BatchNorm {
    pub fn new(p: &mut Params, name: &str, channels: usize, index: usize) -> Made<BatchNorm> {
        Ok(BatchNorm {
            gamma: p.get(&format!("{name}.gamma"), &[channels], Init::Constant(1.0))?,
            beta: p.get(&format!("{name}.beta"), &[channels], Init::Constant(0.0))?,
            index,
        })
    }

    pub fn forward(&self, x: &Tensor, norm: &mut Norm) -> Result<Tensor> {
        let (rows, channels) = x.dims2()?;
        let (mean, var) = match norm {
            Norm::Batch(seen) => {
                let mean = x.mean_keepdim(0)?;
                let centred = x.broadcast_sub(&mean)?;
                let var = centred.sqr()?.mean_keepdim(0)?;
                let unbiased = rows as f64 / (rows.max(2) - 1) as f64;
                seen.push(Stat {
                    mean: mean
                        .flatten_all()?
                        .to_dtype(candle_core::DType::F32)?
                        .to_vec1()?,
                    var: (var.detach() * unbiased)?
                        .flatten_all()?
                        .to_dtype(candle_core::DType::F32)?
                        .to_vec1()?,
                });
                (mean, var)
            }
            Norm::Running(stats) => {
                let stat = &stats[self.index];
                let constant = |v: &[f32]| {
                    Tensor::from_slice(v, (1, channels), x.device())?.to_dtype(x.dtype())
                };
                (constant(&stat.mean)?, constant(&stat.var)?)
            }
        };
        x.broadcast_sub(&mean)?
            .broadcast_div(&(var + EPS)?.sqrt()?)?
            .broadcast_mul(&self.gamma)?
            .broadcast_add(&self.beta)
    }
}

/// A convolution with an optional batch norm and leaky ReLU after it, over
/// channels-last (B, L, C) activations.
struct ConvBlock {
    conv: Conv1d,
    norm: Option<BatchNorm>,
}

impl ConvBlock {
    fn forward(&self, x: &Tensor, norm: &mut Norm) -> Result<Tensor> {
        let y = self.conv.forward(x)?;
        let Some(bn) = &self.norm else { return Ok(y) };
        let (b, l, c) = y.dims3()?;
        let y = bn.forward(&y.reshape((b * l, c))?, norm)?;
        leaky_relu(&y, SLOPE)?.reshape((b, l, c))
    }
}

/// A linear layer with an optional batch norm after it.
struct DenseBlock {
    linear: Linear,
    norm: Option<BatchNorm>,
}

impl DenseBlock {
    fn forward(&self, x: &Tensor, norm: &mut Norm) -> Result<Tensor> {
        let y = self.linear.forward(x)?;
        match &self.norm {
            Some(bn) => bn.forward(&y, norm),
            None => Ok(y),
        }
    }
}

/// The autoencoder; the encoder alone gives the FGD features.
pub struct Autoencoder {
    encoder_convs: Vec<ConvBlock>,
    encoder_dense: Vec<DenseBlock>,
    decoder_dense: Vec<DenseBlock>,
    decoder_convs: Vec<ConvBlock>,
    /// Channels of each batch norm, in order.
    norms: Vec<usize>,
}

/// Frames a window holds: the extractor sees whole stored windows.
pub const FRAMES: usize = STORED;
/// Channels the decoder's linear part unfolds into.
const SEED_CHANNELS: usize = 4;

impl Autoencoder {
    pub fn new(p: &mut Params, config: &AutoencoderConfig) -> Made<Autoencoder> {
        let c = config.channels;
        let mut norms = Vec::new();
        let mut norm = |p: &mut Params, name: &str, channels: usize| -> Made<Option<BatchNorm>> {
            let bn = BatchNorm::new(p, name, channels, norms.len())?;
            norms.push(channels);
            Ok(Some(bn))
        };
        // (in, out, kernel, stride, padding, normed)
        let encoder_shapes = [
            (FEATURE_DIM, c, 3, 1, 0, true),
            (c, 2 * c, 3, 1, 0, true),
            (2 * c, 2 * c, 4, 2, 0, true),
            (2 * c, c, 3, 1, 0, false),
        ];
        let mut encoder_convs = Vec::new();
        let mut length = FRAMES;
        for (i, (c_in, c_out, k, s, pad, normed)) in encoder_shapes.into_iter().enumerate() {
            let name = format!("encoder.conv{i}");
            let conv = Conv1d::new(p, &name, (c_in, c_out), k, s, pad)?;
            length = conv.out_len(length);
            let bn = if normed {
                norm(p, &format!("{name}.bn"), c_out)?
            } else {
                None
            };
            encoder_convs.push(ConvBlock { conv, norm: bn });
        }
        let flat = length * c;
        let mut encoder_dense = Vec::new();
        for (i, (d_in, d_out, normed)) in [
            (flat, 8 * c, true),
            (8 * c, 4 * c, true),
            (4 * c, config.features, false),
        ]
        .into_iter()
        .enumerate()
        {
            let name = format!("encoder.linear{i}");
            let linear = Linear::new(p, &name, d_in, d_out)?;
            let bn = if normed {
                norm(p, &format!("{name}.bn"), d_out)?
            } else {
                None
            };
            encoder_dense.push(DenseBlock { linear, norm: bn });
        }
        let mut decoder_dense = Vec::new();
        for (i, (d_in, d_out, normed)) in [
            (config.features, 2 * c, true),
            (2 * c, SEED_CHANNELS * FRAMES, false),
        ]
        .into_iter()
        .enumerate()
        {
            let name = format!("decoder.linear{i}");
            let linear = Linear::new(p, &name, d_in, d_out)?;
            let bn = if normed {
                norm(p, &format!("{name}.bn"), d_out)?
            } else {
                None
            };
            decoder_dense.push(DenseBlock { linear, norm: bn });
        }
        // 34 → 36 → 38 (padded by 2) → 36 → 34.
        let decoder_shapes = [
            (SEED_CHANNELS, c, 2, true),
            (c, c, 2, true),
            (c, c, 0, false),
            (c, FEATURE_DIM, 0, false),
        ];
        let mut decoder_convs = Vec::new();
        for (i, (c_in, c_out, pad, normed)) in decoder_shapes.into_iter().enumerate() {
            let name = format!("decoder.conv{i}");
            let conv = Conv1d::new(p, &name, (c_in, c_out), 3, 1, pad)?;
            let bn = if normed {
                norm(p, &format!("{name}.bn"), c_out)?
            } else {
                None
            };
            decoder_convs.push(ConvBlock { conv, norm: bn });
        }
        Ok(Autoencoder {
            encoder_convs,
            encoder_dense,
            decoder_dense,
            decoder_convs,
            norms,
        })
    }

    /// Fresh running statistics for every batch norm.
    pub fn fresh_stats(&self) -> Vec<Stat> {
        self.norms.iter().map(|&c| Stat::fresh(c)).collect()
    }

    /// Channels of every batch norm, in the network's order.
    pub fn norm_channels(&self) -> &[usize] {
        &self.norms
    }

    /// (B, 34, 123) normalised frames → (B, F) features.
    pub fn encode(&self, x: &Tensor, norm: &mut Norm) -> Result<Tensor> {
        let mut h = x.clone();
        for block in &self.encoder_convs {
            h = block.forward(&h, norm)?;
        }
        let b = h.dim(0)?;
        h = h.flatten_from(1)?;
        debug_assert_eq!(h.dim(0)?, b);
        for block in &self.encoder_dense {
            h = block.forward(&h, norm)?;
        }
        Ok(h)
    }

    /// (B, F) features → (B, 34, 123) frames.
    pub fn decode(&self, features: &Tensor, norm: &mut Norm) -> Result<Tensor> {
        let mut h = features.clone();
        for block in &self.decoder_dense {
            h = block.forward(&h, norm)?;
        }
        let b = h.dim(0)?;
        // (B, 4·34) as four channels of 34 frames, then channels last.
        h = h
            .reshape((b, SEED_CHANNELS, FRAMES))?
            .transpose(1, 2)?
            .contiguous()?;
        for block in &self.decoder_convs {
            h = block.forward(&h, norm)?;
        }
        Ok(h)
    }
}

/// The training loss of a reconstruction: mean |x̂ − x| plus mean |Δx̂ − Δx|
/// over consecutive frames (Trimodal's L1 with its velocity term).
pub fn loss(reconstruction: &Tensor, target: &Tensor) -> Result<Tensor> {
    let l = FRAMES;
    let diff = (reconstruction - target)?;
    let position = diff.abs()?.mean_all()?;
    let velocity = (diff.narrow(1, 1, l - 1)? - diff.narrow(1, 0, l - 1)?)?
        .abs()?
        .mean_all()?;
    position + velocity
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::layers::tests::{check_gradients, f64_params, projection, random, var};
    use candle_core::Var;
    use gestadapt_dataset::rng::Rng;

    #[test]
    fn batch_norm_normalises_updates_like_pytorch_and_its_gradients_match() {
        let mut p = f64_params(1);
        let bn = BatchNorm::new(&mut p, "bn", 5, 0).unwrap();
        let mut rng = Rng::new(2);
        let x = Var::from_tensor(&(random(&mut rng, &[9, 5], 2.0) + 3.0).unwrap()).unwrap();
        let mut seen = Vec::new();
        let y = bn
            .forward(x.as_tensor(), &mut Norm::Batch(&mut seen))
            .unwrap();
        // With γ = 1 and β = 0 every column comes out with mean 0 and
        // biased variance 1 − ε/(σ² + ε).
        let y = y.to_vec2::<f64>().unwrap();
        let xs = x.as_tensor().to_vec2::<f64>().unwrap();
        for c in 0..5 {
            let mean: f64 = y.iter().map(|r| r[c]).sum::<f64>() / 9.0;
            assert!(mean.abs() < 1e-12);
            let m: f64 = xs.iter().map(|r| r[c]).sum::<f64>() / 9.0;
            let biased: f64 = xs.iter().map(|r| (r[c] - m).powi(2)).sum::<f64>() / 9.0;
            let var: f64 = y.iter().map(|r| r[c] * r[c]).sum::<f64>() / 9.0;
            assert!((var - biased / (biased + EPS)).abs() < 1e-12);
            // The recorded statistics: the mean and the unbiased variance.
            assert!((seen[0].mean[c] as f64 - m).abs() < 1e-5);
            assert!((seen[0].var[c] as f64 - biased * 9.0 / 8.0).abs() < 1e-4);
        }
        // Running statistics move a tenth of the way (PyTorch's momentum).
        let mut running = Stat::fresh(5);
        running.update(&seen[0]);
        for c in 0..5 {
            assert!((running.mean[c] - 0.1 * seen[0].mean[c]).abs() < 1e-7);
            assert!((running.var[c] - (0.9 + 0.1 * seen[0].var[c])).abs() < 1e-6);
        }
        // Evaluation uses them: the same input now comes out differently,
        // exactly (x − μ_r)/√(σ²_r + ε).
        let stats = [running.clone()];
        let z = bn
            .forward(x.as_tensor(), &mut Norm::Running(&stats))
            .unwrap();
        let z = z.to_vec2::<f64>().unwrap();
        let expect = (xs[3][2] - running.mean[2] as f64) / (running.var[2] as f64 + EPS).sqrt();
        assert!((z[3][2] - expect).abs() < 1e-6);

        var(&p, "bn.gamma")
            .set(&random(&mut rng, &[5], 1.0))
            .unwrap();
        var(&p, "bn.beta")
            .set(&random(&mut rng, &[5], 1.0))
            .unwrap();
        let r = random(&mut rng, &[9, 5], 1.0);
        let vars = [
            ("x", x.clone()),
            ("gamma", var(&p, "bn.gamma")),
            ("beta", var(&p, "bn.beta")),
        ];
        check_gradients(&vars, 15, &|| {
            let mut seen = Vec::new();
            projection(&bn.forward(x.as_tensor(), &mut Norm::Batch(&mut seen))?, &r)
        });
    }

    #[test]
    fn the_autoencoder_has_trimodals_shapes_and_gradients_reach_every_layer() {
        let config = AutoencoderConfig {
            channels: 4,
            features: 3,
        };
        let mut p = f64_params(3);
        let ae = Autoencoder::new(&mut p, &config).unwrap();
        // Eight batch norms: three encoder convs, two encoder linears, one
        // decoder linear, two decoder convs.
        assert_eq!(ae.norm_channels(), &[4, 8, 8, 32, 16, 8, 4, 4]);
        let mut rng = Rng::new(4);
        let x = random(&mut rng, &[3, FRAMES, FEATURE_DIM], 1.0);
        let mut seen = Vec::new();
        let features = ae.encode(&x, &mut Norm::Batch(&mut seen)).unwrap();
        assert_eq!(features.dims(), &[3, 3]);
        let out = ae.decode(&features, &mut Norm::Batch(&mut seen)).unwrap();
        assert_eq!(out.dims(), &[3, FRAMES, FEATURE_DIM]);
        assert_eq!(seen.len(), ae.norm_channels().len());
        // The loss against finite differences, through the first and last
        // layers of each half.
        let vars = [
            ("encoder.conv0.w", var(&p, "encoder.conv0.w")),
            ("encoder.conv2.w", var(&p, "encoder.conv2.w")),
            ("encoder.linear2.w", var(&p, "encoder.linear2.w")),
            ("decoder.linear0.w", var(&p, "decoder.linear0.w")),
            ("decoder.conv1.bn.gamma", var(&p, "decoder.conv1.bn.gamma")),
            ("decoder.conv3.b", var(&p, "decoder.conv3.b")),
        ];
        check_gradients(&vars, 4, &|| {
            let mut seen = Vec::new();
            let mut norm = Norm::Batch(&mut seen);
            let features = ae.encode(&x, &mut norm)?;
            let out = ae.decode(&features, &mut norm)?;
            loss(&out, &(&x * 0.5)?)
        });
    }

    #[test]
    fn the_loss_is_position_plus_velocity_l1() {
        let device = candle_core::Device::Cpu;
        let zeros = Tensor::zeros((1, FRAMES, 2), candle_core::DType::F64, &device).unwrap();
        // A ramp t: |x̂ − x| averages (0 + … + 33)/34 = 16.5, |Δ| is 1.
        let ramp: Vec<f64> = (0..FRAMES).flat_map(|t| [t as f64, t as f64]).collect();
        let ramp = Tensor::from_vec(ramp, (1, FRAMES, 2), &device).unwrap();
        let l = loss(&ramp, &zeros).unwrap().to_scalar::<f64>().unwrap();
        assert!((l - 17.5).abs() < 1e-12, "{l}");
    }
}
