//! The network's building blocks, each written from candle tensor
//! operations whose gradients are correct on the CPU: linear layers, layer
//! norm, softmax attention, the MLP, a 1-D convolution, the raw-audio
//! encoder and the workspace tokens.
//!
//! candle 0.11 has fused versions of several of these whose backward pass
//! is missing or wrong on the CPU: fused
//! layer norm and `softmax_last_dim` cut the graph, `conv1d`'s kernel
//! gradient is wrong, and `Linear` on a transposed 3-D input returns
//! garbage. So on the CPU the bias add, layer norm, softmax, GELU, leaky ReLU
//! and the convolution's im2col are our own kernels with their backward passes
//! ([`super::fused`]); on other devices they are composed from candle
//! operations ([`composed`]). Every matrix product runs on a contiguous
//! 2-D or 4-D operand. Each block's gradients are checked against finite
//! differences in the tests below, and the fused kernels against the
//! composed operations.

use candle_core::{Result, Tensor};

use super::fused::{self, Taps};
use super::params::{Init, Made, Params};

/// `y = x W + b` over the last dimension; `W` is stored (in, out).
pub struct Linear {
    w: Tensor,
    b: Tensor,
}

impl Linear {
    /// PyTorch's default initialisation: both W and b from U(±1/√in).
    pub fn new(p: &mut Params, name: &str, d_in: usize, d_out: usize) -> Made<Linear> {
        let a = 1.0 / (d_in as f64).sqrt();
        Ok(Linear {
            w: p.get(&format!("{name}.w"), &[d_in, d_out], Init::Uniform(a))?,
            b: p.get(&format!("{name}.b"), &[d_out], Init::Uniform(a))?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let dims = x.dims().to_vec();
        let (lead, d_in) = dims.split_at(dims.len() - 1);
        let rows: usize = lead.iter().product();
        // reshape copies a non-contiguous input, so the product never sees
        // the transposed strides candle's matmul mishandles.
        let y = x.reshape((rows, d_in[0]))?.matmul(&self.w)?;
        let y = add_bias(&y, &self.b)?;
        let mut out = lead.to_vec();
        out.push(self.w.dim(1)?);
        y.reshape(out)
    }
}

/// Layer normalisation over the last dimension, composed from elementwise
/// operations (candle's fused one has no backward pass).
pub struct LayerNorm {
    w: Tensor,
    b: Tensor,
}

/// PyTorch's default epsilon.
const LAYER_NORM_EPS: f64 = 1e-5;

impl LayerNorm {
    pub fn new(p: &mut Params, name: &str, d: usize) -> Made<LayerNorm> {
        Ok(LayerNorm {
            w: p.get(&format!("{name}.w"), &[d], Init::Constant(1.0))?,
            b: p.get(&format!("{name}.b"), &[d], Init::Constant(0.0))?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        if x.device().is_cpu() {
            fused::layer_norm(x, &self.w, &self.b, LAYER_NORM_EPS)
        } else {
            composed::layer_norm(x, &self.w, &self.b, LAYER_NORM_EPS)
        }
    }
}

/// y + b, with b added to each row of y's last dimension.
fn add_bias(y: &Tensor, b: &Tensor) -> Result<Tensor> {
    if y.device().is_cpu() {
        fused::add_bias(y, b)
    } else {
        y.broadcast_add(b)
    }
}

/// softmax(scale · x) over the last dimension.
pub fn softmax(x: &Tensor, scale: f64) -> Result<Tensor> {
    if x.device().is_cpu() {
        fused::softmax(x, scale)
    } else {
        composed::softmax(&(x * scale)?)
    }
}

/// GELU, erf form (PyTorch's `nn.GELU()`).
pub fn gelu(x: &Tensor) -> Result<Tensor> {
    if x.device().is_cpu() {
        fused::gelu(x)
    } else {
        x.gelu_erf()
    }
}

/// max(x, 0) + slope · min(x, 0).
pub fn leaky_relu(x: &Tensor, slope: f64) -> Result<Tensor> {
    if x.device().is_cpu() {
        fused::leaky_relu(x, slope)
    } else {
        composed::leaky_relu(x, slope)
    }
}

/// The same operations composed from candle's own, for devices without the
/// fused kernels; the tests check the kernels against them.
pub(crate) mod composed {
    use candle_core::{Result, Tensor, D};

    pub fn layer_norm(x: &Tensor, w: &Tensor, b: &Tensor, eps: f64) -> Result<Tensor> {
        let centred = x.broadcast_sub(&x.mean_keepdim(D::Minus1)?)?;
        let variance = centred.sqr()?.mean_keepdim(D::Minus1)?;
        let normed = centred.broadcast_div(&(variance + eps)?.sqrt()?)?;
        normed.broadcast_mul(w)?.broadcast_add(b)
    }

    /// The subtracted maximum is detached: softmax does not depend on the
    /// shift, so neither does its gradient.
    pub fn softmax(x: &Tensor) -> Result<Tensor> {
        let shifted = x.broadcast_sub(&x.max_keepdim(D::Minus1)?.detach())?;
        let e = shifted.exp()?;
        e.broadcast_div(&e.sum_keepdim(D::Minus1)?)
    }

    /// From ReLUs (candle-core has no leaky ReLU).
    pub fn leaky_relu(x: &Tensor, slope: f64) -> Result<Tensor> {
        x.relu()? - (x.neg()?.relu()? * slope)?
    }

    /// im2col of (B, L, C) with `index_select`: (B·L_out, C·K).
    pub fn im2col(x: &Tensor, taps: super::Taps) -> Result<Tensor> {
        let (b, l, c) = x.dims3()?;
        let x = x.transpose(1, 2)?.contiguous()?; // (B, C, L)
        let x = if taps.padding > 0 {
            x.pad_with_zeros(2, taps.padding, taps.padding)?
        } else {
            x
        };
        let out = taps.out_len(l);
        let k = taps.kernel;
        let index: Vec<u32> = (0..out)
            .flat_map(|t| (0..k).map(move |j| (t * taps.stride + j) as u32))
            .collect();
        let index = Tensor::from_vec(index, out * k, x.device())?;
        x.index_select(&index, 2)? // (B, C, out·K)
            .reshape((b, c, out, k))?
            .permute((0, 2, 1, 3))?
            .contiguous()?
            .reshape((b * out, c * k))
    }
}

/// Multi-head attention: queries from `x`, keys and values from `context`
/// (the same tensor for self-attention), each through its own projection.
pub struct Attention {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
    heads: usize,
}

impl Attention {
    pub fn new(p: &mut Params, name: &str, d: usize, heads: usize) -> Made<Attention> {
        assert!(
            d.is_multiple_of(heads),
            "{d} channels do not split into {heads} heads"
        );
        Ok(Attention {
            q: Linear::new(p, &format!("{name}.q"), d, d)?,
            k: Linear::new(p, &format!("{name}.k"), d, d)?,
            v: Linear::new(p, &format!("{name}.v"), d, d)?,
            o: Linear::new(p, &format!("{name}.o"), d, d)?,
            heads,
        })
    }

    /// `x` (B, T, D) attends to `context` (B, S, D); returns (B, T, D).
    pub fn forward(&self, x: &Tensor, context: &Tensor) -> Result<Tensor> {
        let (b, t, d) = x.dims3()?;
        let s = context.dim(1)?;
        let dh = d / self.heads;
        // (B, L, D) → (B, H, L, dh), contiguous for the batched products.
        let split = |y: Tensor, l: usize| -> Result<Tensor> {
            y.reshape((b, l, self.heads, dh))?
                .transpose(1, 2)?
                .contiguous()
        };
        let q = split(self.q.forward(x)?, t)?;
        let k = split(self.k.forward(context)?, s)?;
        let v = split(self.v.forward(context)?, s)?;
        let scores = q.matmul(&k.transpose(2, 3)?.contiguous()?)?;
        let mixed = softmax(&scores, 1.0 / (dh as f64).sqrt())?.matmul(&v)?; // (B, H, T, dh)
        let merged = mixed.transpose(1, 2)?.contiguous()?.reshape((b, t, d))?;
        self.o.forward(&merged)
    }
}

/// Two linear layers with GELU (erf form, PyTorch's `nn.GELU()`) between.
pub struct Mlp {
    up: Linear,
    down: Linear,
}

impl Mlp {
    pub fn new(p: &mut Params, name: &str, d: usize, hidden: usize) -> Made<Mlp> {
        Ok(Mlp {
            up: Linear::new(p, &format!("{name}.up"), d, hidden)?,
            down: Linear::new(p, &format!("{name}.down"), hidden, d)?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        self.down.forward(&gelu(&self.up.forward(x)?)?)
    }
}

/// A 1-D convolution over channels-last (B, L, C_in) as im2col and one
/// matrix product: gather the K taps of every output position (zero in
/// the padding), multiply by the (C_in·K, C_out) kernel. candle's own
/// `conv1d` has a wrong kernel gradient on the CPU.
pub struct Conv1d {
    w: Tensor,
    b: Tensor,
    taps: Taps,
}

impl Conv1d {
    pub fn new(
        p: &mut Params,
        name: &str,
        (c_in, c_out): (usize, usize),
        kernel: usize,
        stride: usize,
        padding: usize,
    ) -> Made<Conv1d> {
        let a = 1.0 / ((c_in * kernel) as f64).sqrt();
        Ok(Conv1d {
            // Rows ordered (channel, tap), matching the gathered columns.
            w: p.get(
                &format!("{name}.w"),
                &[c_in * kernel, c_out],
                Init::Uniform(a),
            )?,
            b: p.get(&format!("{name}.b"), &[c_out], Init::Uniform(a))?,
            taps: Taps {
                kernel,
                stride,
                padding,
            },
        })
    }

    /// Output length for an input of `len`.
    pub fn out_len(&self, len: usize) -> usize {
        self.taps.out_len(len)
    }

    /// (B, L, C_in) → (B, L_out, C_out), channels last on both sides.
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (b, l, _) = x.dims3()?;
        let columns = if x.device().is_cpu() {
            fused::im2col(x, self.taps)?
        } else {
            composed::im2col(x, self.taps)?
        };
        let y = columns.matmul(&self.w)?;
        let y = add_bias(&y, &self.b)?;
        y.reshape((b, self.out_len(l), self.w.dim(1)?))
    }
}

/// The speech encoder trained with the model: four strided 1-D convolutions
/// over the window's raw 16 kHz audio (the shape of Trimodal's
/// `WavEncoder`: kernel 15, strides 5, 6, 6, 6, the first padded by 1,600),
/// leaky ReLU (slope 0.3) between them, ending in one feature per motion
/// frame: 36,266 samples → 7,891 → 1,313 → 217 → 34 frames. Trimodal's batch
/// norms are left out: the model has no other batch statistics, and leaving
/// them out keeps training and sampling the same function.
pub struct AudioEncoder {
    convs: Vec<Conv1d>,
}

/// Kernel, stride and padding of the four layers.
const AUDIO_LAYERS: [(usize, usize, usize); 4] =
    [(15, 5, 1600), (15, 6, 0), (15, 6, 0), (15, 6, 0)];
const AUDIO_SLOPE: f64 = 0.3;

impl AudioEncoder {
    /// `channels`: the widths of the first three layers; the last one's is
    /// `dim`.
    pub fn new(p: &mut Params, name: &str, channels: [usize; 3], dim: usize) -> Made<AudioEncoder> {
        let widths = [1, channels[0], channels[1], channels[2], dim];
        let convs = AUDIO_LAYERS
            .iter()
            .enumerate()
            .map(|(i, &(k, s, pad))| {
                Conv1d::new(
                    p,
                    &format!("{name}.conv{i}"),
                    (widths[i], widths[i + 1]),
                    k,
                    s,
                    pad,
                )
            })
            .collect::<Made<_>>()?;
        Ok(AudioEncoder { convs })
    }

    /// Frames produced from `samples` of audio.
    pub fn frames(&self, samples: usize) -> usize {
        self.convs.iter().fold(samples, |l, c| c.out_len(l))
    }

    /// (B, samples) in [−1, 1] → (B, frames, dim).
    pub fn forward(&self, audio: &Tensor) -> Result<Tensor> {
        let mut x = audio.unsqueeze(2)?; // (B, L, 1)
        for (i, conv) in self.convs.iter().enumerate() {
            let y = conv.forward(&x)?; // (B, L', C)
            if i + 1 == self.convs.len() {
                return Ok(y);
            }
            x = leaky_relu(&y, AUDIO_SLOPE)?;
        }
        unreachable!("the encoder has layers")
    }
}

/// The six workspace tokens: each bound (lx, ux, ly, uy, lz, uz) through one
/// shared MLP (1 → D → D, SiLU), plus a learned embedding saying which
/// boundary it is.
pub struct WorkspaceTokens {
    up: Linear,
    down: Linear,
    identity: Tensor,
}

impl WorkspaceTokens {
    pub fn new(p: &mut Params, name: &str, d: usize) -> Made<WorkspaceTokens> {
        Ok(WorkspaceTokens {
            up: Linear::new(p, &format!("{name}.up"), 1, d)?,
            down: Linear::new(p, &format!("{name}.down"), d, d)?,
            identity: p.get(&format!("{name}.identity"), &[6, d], Init::Normal(0.02))?,
        })
    }

    /// (B, 6) bounds → (B, 6, D) tokens.
    pub fn forward(&self, bounds: &Tensor) -> Result<Tensor> {
        let h = self.up.forward(&bounds.unsqueeze(2)?)?.silu()?;
        self.down.forward(&h)?.broadcast_add(&self.identity)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use candle_core::{DType, Device, Var, D};
    use gestadapt_dataset::rng::Rng;

    pub(crate) fn f64_params(seed: u64) -> Params {
        Params::fresh(Rng::new(seed), DType::F64, &Device::Cpu)
    }

    pub(crate) fn random(rng: &mut Rng, shape: &[usize], scale: f64) -> Tensor {
        let n = shape.iter().product();
        let v: Vec<f64> = rng.normals(n).iter().map(|&x| x as f64 * scale).collect();
        Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
    }

    /// Checks the gradient of `loss` (a scalar, f64) with respect to every
    /// tensor in `vars` against central differences (step 1e-6) on up to
    /// `probes` coordinates of each, to a relative 1e-6 of the gradient's
    /// largest entry: f64 round-off over these graphs is ~1e-10, the
    /// differences' truncation error ~1e-12 · third derivative.
    pub(crate) fn check_gradients(
        vars: &[(&str, Var)],
        probes: usize,
        loss: &dyn Fn() -> Result<Tensor>,
    ) {
        let grads = loss().unwrap().backward().unwrap();
        let mut rng = Rng::new(99);
        for (name, var) in vars {
            let grad = grads
                .get(var.as_tensor())
                .unwrap_or_else(|| panic!("no gradient reaches `{name}`"));
            let analytic = grad.flatten_all().unwrap().to_vec1::<f64>().unwrap();
            let scale = analytic.iter().fold(0f64, |m, g| m.max(g.abs()));
            assert!(scale > 0.0, "`{name}`: zero gradient");
            let values = var.flatten_all().unwrap().to_vec1::<f64>().unwrap();
            let shape = var.dims().to_vec();
            let h = 1e-6;
            for _ in 0..probes.min(values.len()) {
                let i = rng.below(values.len() as u64) as usize;
                let at = |delta: f64| -> f64 {
                    let mut v = values.clone();
                    v[i] += delta;
                    var.set(&Tensor::from_vec(v, shape.as_slice(), &Device::Cpu).unwrap())
                        .unwrap();
                    loss().unwrap().to_scalar::<f64>().unwrap()
                };
                let numeric = (at(h) - at(-h)) / (2.0 * h);
                var.set(&Tensor::from_vec(values.clone(), shape.as_slice(), &Device::Cpu).unwrap())
                    .unwrap();
                let error = (numeric - analytic[i]).abs() / scale;
                assert!(
                    error < 1e-6,
                    "`{name}`[{i}]: analytic {} numeric {numeric} (relative error {error:.2e})",
                    analytic[i]
                );
            }
        }
    }

    /// A parameter of `p` by name, as the Var the gradient check perturbs.
    pub(crate) fn var(p: &Params, name: &str) -> Var {
        p.vars()
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no parameter {name}"))
            .1
            .clone()
    }

    /// Σ out · r for a fixed random r: a scalar whose gradient is r pushed
    /// back through the block, touching every output element.
    pub(crate) fn projection(out: &Tensor, r: &Tensor) -> Result<Tensor> {
        (out * r)?.sum_all()
    }

    /// max |a − b| / max |b|.
    fn relative_diff(a: &Tensor, b: &Tensor) -> f64 {
        let scalar = |t: Tensor| t.to_dtype(DType::F64).unwrap().to_scalar::<f64>().unwrap();
        let diff = scalar((a - b).unwrap().abs().unwrap().max_all().unwrap());
        diff / scalar(b.abs().unwrap().max_all().unwrap()).max(1e-30)
    }

    /// Runs `op` (inputs → output) and the gradient of Σ out · r with
    /// respect to every input: (output, gradients).
    fn with_gradients(
        inputs: &[Var],
        r: &Tensor,
        op: &dyn Fn(&[Tensor]) -> Result<Tensor>,
    ) -> (Tensor, Vec<Tensor>) {
        let tensors: Vec<Tensor> = inputs.iter().map(|v| v.as_tensor().clone()).collect();
        let out = op(&tensors).unwrap();
        let grads = projection(&out, r).unwrap().backward().unwrap();
        let grads = tensors
            .iter()
            .map(|t| grads.get(t).unwrap().clone())
            .collect();
        (out, grads)
    }

    /// Each fused kernel against the composed candle operations, value and
    /// gradient: in f64 on small tensors (to 1e-12; the two add in
    /// different orders), and in f32 on tensors big enough to be split over
    /// threads (to 1e-5 of the largest entry, f32 round-off over rows of up
    /// to 512).
    #[test]
    fn fused_kernels_match_the_composed_operations() {
        let taps = Taps {
            kernel: 5,
            stride: 2,
            padding: 3,
        };
        let cases = [
            (DType::F64, vec![2, 3, 8], vec![3, 17, 2], 1e-12),
            (DType::F32, vec![16, 40, 512], vec![16, 2_000, 8], 1e-5),
        ];
        for (dtype, shape, signal, tolerance) in cases {
            let mut rng = Rng::new(21);
            let mut draw = |shape: &[usize], scale: f64| {
                random(&mut rng, shape, scale).to_dtype(dtype).unwrap()
            };
            let d = shape[2];
            let x = Var::from_tensor(&draw(&shape, 2.0)).unwrap();
            let w = Var::from_tensor(&draw(&[d], 1.0)).unwrap();
            let b = Var::from_tensor(&draw(&[d], 1.0)).unwrap();
            let r = draw(&shape, 1.0);
            type Op = Box<dyn Fn(&[Tensor]) -> Result<Tensor>>;
            let pairs: [(&str, Vec<Var>, Op, Op); 5] = [
                (
                    "bias",
                    vec![x.clone(), b.clone()],
                    Box::new(|t| fused::add_bias(&t[0], &t[1])),
                    Box::new(|t| t[0].broadcast_add(&t[1])),
                ),
                (
                    "layer norm",
                    vec![x.clone(), w.clone(), b.clone()],
                    Box::new(|t| fused::layer_norm(&t[0], &t[1], &t[2], 1e-5)),
                    Box::new(|t| composed::layer_norm(&t[0], &t[1], &t[2], 1e-5)),
                ),
                (
                    "softmax",
                    vec![x.clone()],
                    Box::new(|t| fused::softmax(&t[0], 0.3)),
                    Box::new(|t| composed::softmax(&(&t[0] * 0.3)?)),
                ),
                (
                    "gelu",
                    vec![x.clone()],
                    Box::new(|t| fused::gelu(&t[0])),
                    Box::new(|t| t[0].gelu_erf()),
                ),
                (
                    "leaky relu",
                    vec![x.clone()],
                    Box::new(|t| fused::leaky_relu(&t[0], 0.3)),
                    Box::new(|t| composed::leaky_relu(&t[0], 0.3)),
                ),
            ];
            for (name, inputs, fused_op, composed_op) in &pairs {
                let (y, dy) = with_gradients(inputs, &r, fused_op.as_ref());
                let (y0, dy0) = with_gradients(inputs, &r, composed_op.as_ref());
                let e = relative_diff(&y, &y0);
                assert!(e < tolerance, "{name} {dtype:?}: value off by {e:.1e}");
                for (i, (g, g0)) in dy.iter().zip(&dy0).enumerate() {
                    let e = relative_diff(g, g0);
                    // candle's own GELU gradient rounds 1/√(2π) to 0.398942.
                    let tolerance = if *name == "gelu" {
                        tolerance.max(2e-6)
                    } else {
                        tolerance
                    };
                    assert!(
                        e < tolerance,
                        "{name} {dtype:?}: gradient {i} off by {e:.1e}"
                    );
                }
            }
            let x = Var::from_tensor(&draw(&signal, 1.0)).unwrap();
            let out = taps.out_len(signal[1]);
            let r = draw(&[signal[0] * out, signal[2] * taps.kernel], 1.0);
            let (y, dy) = with_gradients(std::slice::from_ref(&x), &r, &|t| {
                fused::im2col(&t[0], taps)
            });
            let (y0, dy0) = with_gradients(&[x], &r, &|t| composed::im2col(&t[0], taps));
            assert_eq!(
                relative_diff(&y, &y0),
                0.0,
                "im2col {dtype:?} copies values"
            );
            let e = relative_diff(&dy[0], &dy0[0]);
            assert!(e < tolerance, "col2im {dtype:?}: off by {e:.1e}");
        }
    }

    /// The kernels split rows over fixed chunks, so one thread and two give
    /// the same bits, sums across rows included.
    #[test]
    fn fused_kernels_give_the_same_bits_on_one_thread_and_two() {
        let mut rng = Rng::new(22);
        let x = Var::from_tensor(
            &random(&mut rng, &[16, 40, 512], 1.0)
                .to_dtype(DType::F32)
                .unwrap(),
        )
        .unwrap();
        let w =
            Var::from_tensor(&random(&mut rng, &[512], 1.0).to_dtype(DType::F32).unwrap()).unwrap();
        let b =
            Var::from_tensor(&random(&mut rng, &[512], 1.0).to_dtype(DType::F32).unwrap()).unwrap();
        let r = random(&mut rng, &[16, 40, 512], 1.0)
            .to_dtype(DType::F32)
            .unwrap();
        let run = |threads: usize| -> Vec<Vec<f32>> {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let (y, grads) = with_gradients(&[x.clone(), w.clone(), b.clone()], &r, &|t| {
                    gelu(&fused::softmax(
                        &fused::layer_norm(&t[0], &t[1], &t[2], 1e-5)?,
                        0.5,
                    )?)
                });
                std::iter::once(y)
                    .chain(grads)
                    .map(|t| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                    .collect()
            })
        };
        let one = run(1);
        assert!(one == run(2), "the bits depend on the thread count");
    }

    #[test]
    fn layer_norm_gradients_match_finite_differences() {
        let mut p = f64_params(1);
        let ln = LayerNorm::new(&mut p, "ln", 8).unwrap();
        let mut rng = Rng::new(2);
        // Move the scale and shift off 1 and 0 so their gradients are generic.
        var(&p, "ln.w").set(&random(&mut rng, &[8], 1.0)).unwrap();
        var(&p, "ln.b").set(&random(&mut rng, &[8], 1.0)).unwrap();
        let x = Var::from_tensor(&random(&mut rng, &[2, 3, 8], 2.0)).unwrap();
        let r = random(&mut rng, &[2, 3, 8], 1.0);
        // The output is normalised: mean 0 and variance 1 before the affine.
        let plain = LayerNorm::new(&mut f64_params(1), "ln", 8).unwrap();
        let y = plain.forward(x.as_tensor()).unwrap();
        let mean = y
            .mean_keepdim(D::Minus1)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert!(mean.to_scalar::<f64>().unwrap() < 1e-12);
        let vars = [
            ("x", x.clone()),
            ("w", var(&p, "ln.w")),
            ("b", var(&p, "ln.b")),
        ];
        check_gradients(&vars, 12, &|| projection(&ln.forward(x.as_tensor())?, &r));
    }

    #[test]
    fn softmax_matches_its_definition_and_attention_gradients_match_finite_differences() {
        let mut rng = Rng::new(3);
        let x = random(&mut rng, &[2, 5], 3.0);
        let s = softmax(&x, 1.0).unwrap().to_vec2::<f64>().unwrap();
        for (row, probs) in x.to_vec2::<f64>().unwrap().iter().zip(&s) {
            let z: f64 = row.iter().map(|v| v.exp()).sum();
            for (v, p) in row.iter().zip(probs) {
                assert!((v.exp() / z - p).abs() < 1e-15);
            }
        }

        let mut p = f64_params(4);
        let attention = Attention::new(&mut p, "att", 8, 2).unwrap();
        let x = Var::from_tensor(&random(&mut rng, &[2, 5, 8], 1.0)).unwrap();
        let c = Var::from_tensor(&random(&mut rng, &[2, 6, 8], 1.0)).unwrap();
        let r = random(&mut rng, &[2, 5, 8], 1.0);
        let vars = [
            ("x", x.clone()),
            ("context", c.clone()),
            ("q.w", var(&p, "att.q.w")),
            ("k.w", var(&p, "att.k.w")),
            ("v.b", var(&p, "att.v.b")),
            ("o.w", var(&p, "att.o.w")),
        ];
        check_gradients(&vars, 10, &|| {
            projection(&attention.forward(x.as_tensor(), c.as_tensor())?, &r)
        });
    }

    /// Attention with one key is that key's value through the projections,
    /// whatever the query: a value checked without candle's matmul.
    #[test]
    fn attention_to_a_single_token_returns_its_projected_value() {
        let mut p = f64_params(5);
        let attention = Attention::new(&mut p, "att", 4, 2).unwrap();
        let mut rng = Rng::new(6);
        let x = random(&mut rng, &[1, 3, 4], 1.0);
        let c = random(&mut rng, &[1, 1, 4], 1.0);
        let out = attention.forward(&x, &c).unwrap();
        let expected = attention
            .o
            .forward(&attention.v.forward(&c).unwrap())
            .unwrap();
        let diff = out
            .broadcast_sub(&expected)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert!(diff.to_scalar::<f64>().unwrap() < 1e-12);
    }

    /// The im2col convolution against a direct loop over taps.
    #[test]
    fn conv1d_matches_a_direct_loop_and_its_gradients_match_finite_differences() {
        let mut p = f64_params(7);
        let conv = Conv1d::new(&mut p, "c", (3, 4), 5, 2, 3).unwrap();
        let mut rng = Rng::new(8);
        let x = random(&mut rng, &[2, 17, 3], 1.0);
        let y = conv.forward(&x).unwrap(); // (2, 10, 4)
        assert_eq!(y.dims(), &[2, conv.out_len(17), 4]);
        let xv = x.to_vec3::<f64>().unwrap();
        let w = conv.w.to_vec2::<f64>().unwrap();
        let b = conv.b.to_vec1::<f64>().unwrap();
        let yv = y.to_vec3::<f64>().unwrap();
        #[allow(clippy::needless_range_loop)] // the loop is the definition
        for n in 0..2 {
            for t in 0..conv.out_len(17) {
                for o in 0..4 {
                    let mut sum = b[o];
                    for c in 0..3 {
                        for k in 0..5 {
                            let at = (t * 2 + k) as isize - 3;
                            if (0..17).contains(&at) {
                                sum += xv[n][at as usize][c] * w[c * 5 + k][o];
                            }
                        }
                    }
                    assert!((sum - yv[n][t][o]).abs() < 1e-12, "({n},{t},{o})");
                }
            }
        }
        let xv = Var::from_tensor(&x).unwrap();
        let r = random(&mut rng, &[2, conv.out_len(17), 4], 1.0);
        let vars = [
            ("x", xv.clone()),
            ("w", var(&p, "c.w")),
            ("b", var(&p, "c.b")),
        ];
        check_gradients(&vars, 12, &|| {
            projection(&conv.forward(xv.as_tensor())?, &r)
        });
    }

    #[test]
    fn the_audio_encoder_makes_34_frames_and_its_gradients_match_finite_differences() {
        let mut p = f64_params(9);
        let encoder = AudioEncoder::new(&mut p, "audio", [2, 3, 3], 4).unwrap();
        assert_eq!(encoder.frames(gestadapt_dataset::shard::AUDIO_SAMPLES), 34);
        let mut rng = Rng::new(10);
        let audio = Var::from_tensor(&random(&mut rng, &[2, 36_266], 0.3)).unwrap();
        let out = encoder.forward(audio.as_tensor()).unwrap();
        assert_eq!(out.dims(), &[2, 34, 4]);
        let r = random(&mut rng, &[2, 34, 4], 1.0);
        let vars = [
            ("audio", audio.clone()),
            ("conv0.w", var(&p, "audio.conv0.w")),
            ("conv1.w", var(&p, "audio.conv1.w")),
            ("conv3.w", var(&p, "audio.conv3.w")),
            ("conv3.b", var(&p, "audio.conv3.b")),
        ];
        check_gradients(&vars, 8, &|| {
            projection(&encoder.forward(audio.as_tensor())?, &r)
        });
    }

    #[test]
    fn workspace_token_gradients_match_finite_differences() {
        let mut p = f64_params(11);
        let tokens = WorkspaceTokens::new(&mut p, "ws", 8).unwrap();
        let mut rng = Rng::new(12);
        let bounds = Var::from_tensor(&random(&mut rng, &[3, 6], 1.0)).unwrap();
        let out = tokens.forward(bounds.as_tensor()).unwrap();
        assert_eq!(out.dims(), &[3, 6, 8]);
        let r = random(&mut rng, &[3, 6, 8], 1.0);
        let vars = [
            ("bounds", bounds.clone()),
            ("up.w", var(&p, "ws.up.w")),
            ("down.w", var(&p, "ws.down.w")),
            ("identity", var(&p, "ws.identity")),
        ];
        check_gradients(&vars, 10, &|| {
            projection(&tokens.forward(bounds.as_tensor())?, &r)
        });
    }

    #[test]
    fn mlp_and_leaky_relu_gradients_match_finite_differences() {
        let mut p = f64_params(13);
        let mlp = Mlp::new(&mut p, "mlp", 6, 10).unwrap();
        let mut rng = Rng::new(14);
        let x = Var::from_tensor(&random(&mut rng, &[4, 6], 1.0)).unwrap();
        let r = random(&mut rng, &[4, 6], 1.0);
        let vars = [
            ("x", x.clone()),
            ("up.w", var(&p, "mlp.up.w")),
            ("down.b", var(&p, "mlp.down.b")),
        ];
        check_gradients(&vars, 10, &|| {
            projection(&leaky_relu(&mlp.forward(x.as_tensor())?, 0.3)?, &r)
        });
    }
}
