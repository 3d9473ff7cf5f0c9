//! Fused CPU kernels, each with its own backward kernel, for the layers that
//! candle would otherwise compose from many passes over memory: a linear
//! layer's bias, layer norm, softmax (with the attention's scale folded in),
//! GELU, leaky ReLU and the convolution's im2col.
//!
//! Each is a candle custom op. Its `bwd` runs a second custom op, so autograd
//! records one node per layer where the composed version recorded up to
//! eight, each with a fresh tensor. Work is split over rows in chunks of a
//! fixed size, and sums across rows (a layer norm's weight gradient) are
//! added chunk by chunk in order: results do not depend on the thread count.
//!
//! Only CPU tensors of f32 or f64 take these kernels. [`super::layers`]
//! falls back to the composed candle operations on other devices (CUDA),
//! and its tests check the two against each other and against finite
//! differences.

use std::ops::Neg;

use candle_core::{
    bail, CpuStorage, CustomOp1, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor, WithDType,
};
use rayon::prelude::*;

/// The float types the kernels run on.
trait Real: WithDType + Neg<Output = Self> {
    fn exp(self) -> Self;
    fn sqrt(self) -> Self;
    fn erf(self) -> Self;
}

impl Real for f32 {
    fn exp(self) -> f32 {
        f32::exp(self)
    }
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
    fn erf(self) -> f32 {
        candle_core::cpu::erf::erf_f32(self)
    }
}

impl Real for f64 {
    fn exp(self) -> f64 {
        f64::exp(self)
    }
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    fn erf(self) -> f64 {
        candle_core::cpu::erf::erf_f64(self)
    }
}

/// Elements per unit of parallel work; below two units a kernel runs on
/// the calling thread.
const CHUNK: usize = 16 * 1024;

/// The contiguous elements of a CPU storage.
fn elements<'a, T: WithDType>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [T]> {
    let data = T::cpu_storage_as_slice(s)?;
    match l.contiguous_offsets() {
        Some((start, end)) => Ok(&data[start..end]),
        None => bail!("{op}: the fused kernel needs a contiguous input"),
    }
}

/// Runs `$body` with `$t` bound to the storage's float type.
macro_rules! float_dispatch {
    ($s:expr, $op:expr, $t:ident => $body:expr) => {
        match $s {
            CpuStorage::F32(_) => {
                type $t = f32;
                CpuStorage::F32($body)
            }
            CpuStorage::F64(_) => {
                type $t = f64;
                CpuStorage::F64($body)
            }
            _ => bail!("{}: only f32 and f64 tensors are supported", $op),
        }
    };
}

/// Rows per unit of work for rows of `d` elements.
fn rows_per_chunk(d: usize) -> usize {
    (CHUNK / d.max(1)).max(1)
}

/// `f(first_row, rows)` over fixed chunks of whole rows of `d` elements
/// of `out`, in parallel when there are at least two chunks.
fn fill_rows<U: Send>(out: &mut [U], d: usize, f: impl Fn(usize, &mut [U]) + Sync) {
    if out.is_empty() {
        return;
    }
    let rows = rows_per_chunk(d);
    let run = |(i, y): (usize, &mut [U])| f(i * rows, y);
    if out.len() < 2 * CHUNK {
        out.chunks_mut(rows * d.max(1)).enumerate().for_each(run);
    } else {
        out.par_chunks_mut(rows * d.max(1))
            .enumerate()
            .for_each(run);
    }
}

/// Adds the chunks' partial sums into `sums`, chunk after chunk: the same
/// order, so the same bits, whatever thread computed each.
fn add_in_order<T: Real>(sums: &mut [T], partials: Vec<Vec<T>>) {
    for partial in partials {
        for (s, v) in sums.iter_mut().zip(partial) {
            *s += v;
        }
    }
}

/// The length of the rows a kernel works on; a scalar or an empty last
/// dimension has none.
fn last_dim(l: &Layout) -> Result<usize> {
    match l.shape().dims().last() {
        Some(&d) if d > 0 => Ok(d),
        _ => bail!(
            "a fused kernel got {:?}, which has no rows to work on",
            l.shape()
        ),
    }
}

// ---------------------------------------------------------------------- bias

/// y + b, with b added to every row of y's last dimension. candle records a
/// broadcast and an add, and sums the bias gradient down a column with a
/// strided walk; here the backward adds whole rows.
pub fn add_bias(y: &Tensor, b: &Tensor) -> Result<Tensor> {
    y.contiguous()?.apply_op2(b, AddBias)
}

struct AddBias;

impl CustomOp2 for AddBias {
    fn name(&self) -> &'static str {
        "fused-add-bias"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l1)?;
        if l2.shape().elem_count() != d {
            bail!("add bias: a bias of {:?} for rows of {d}", l2.shape());
        }
        let out = float_dispatch!(s1, self.name(), T => {
            let y: &[T] = elements(s1, l1, self.name())?;
            let b: &[T] = elements(s2, l2, self.name())?;
            let mut out = vec![T::from_f64(0.0); y.len()];
            fill_rows(&mut out, d, |first, out| {
                let y = &y[first * d..first * d + out.len()];
                for (y, out) in y.chunks(d).zip(out.chunks_mut(d)) {
                    for i in 0..d {
                        out[i] = y[i] + b[i];
                    }
                }
            });
            out
        });
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        _y: &Tensor,
        b: &Tensor,
        _out: &Tensor,
        g: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let db = g.contiguous()?.apply_op1_no_bwd(&ColumnSums)?;
        Ok((Some(g.clone()), Some(db.reshape(b.shape())?)))
    }
}

/// Σ over rows of a (…, d) tensor: (d).
struct ColumnSums;

impl CustomOp1 for ColumnSums {
    fn name(&self) -> &'static str {
        "fused-column-sums"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l)?;
        let sums = float_dispatch!(s, self.name(), T => {
            let g: &[T] = elements(s, l, self.name())?;
            let chunk = rows_per_chunk(d) * d;
            let partial = |rows: &[T]| {
                let mut sums = vec![T::from_f64(0.0); d];
                for row in rows.chunks(d) {
                    for (s, &v) in sums.iter_mut().zip(row) {
                        *s += v;
                    }
                }
                sums
            };
            let partials: Vec<Vec<T>> = if g.len() < 2 * CHUNK {
                g.chunks(chunk).map(partial).collect()
            } else {
                g.par_chunks(chunk).map(partial).collect()
            };
            let mut sums = vec![T::from_f64(0.0); d];
            add_in_order(&mut sums, partials);
            sums
        });
        Ok((sums, Shape::from(d)))
    }
}

// ---------------------------------------------------------------- layer norm

/// Layer norm over the last dimension: (x − mean) / √(var + eps) · w + b.
pub fn layer_norm(x: &Tensor, w: &Tensor, b: &Tensor, eps: f64) -> Result<Tensor> {
    x.contiguous()?.apply_op3(w, b, LayerNorm { eps })
}

struct LayerNorm {
    eps: f64,
}

/// Mean and 1/√(var + eps) of one row.
fn moments<T: Real>(row: &[T], eps: f64) -> (T, T) {
    let n = T::from_f64(row.len() as f64);
    let mean = row.iter().fold(T::zero(), |s, &v| s + v) / n;
    let var = row
        .iter()
        .fold(T::zero(), |s, &v| s + (v - mean) * (v - mean))
        / n;
    (mean, T::one() / (var + T::from_f64(eps)).sqrt())
}

impl LayerNorm {
    fn forward<T: Real>(&self, x: &[T], w: &[T], b: &[T]) -> Vec<T> {
        let d = w.len();
        let mut y = vec![T::zero(); x.len()];
        fill_rows(&mut y, d, |first, y| {
            let x = &x[first * d..first * d + y.len()];
            for (x, y) in x.chunks(d).zip(y.chunks_mut(d)) {
                let (mean, rstd) = moments(x, self.eps);
                for i in 0..d {
                    y[i] = (x[i] - mean) * rstd * w[i] + b[i];
                }
            }
        });
        y
    }

    /// (dx, dw, db) packed as rows + 2 rows of `d`.
    fn backward<T: Real>(&self, x: &[T], w: &[T], g: &[T]) -> Vec<T> {
        let d = w.len();
        let rows = x.len() / d;
        let mut out = vec![T::zero(); x.len() + 2 * d];
        let (dx, sums) = out.split_at_mut(x.len());
        let chunk = rows_per_chunk(d) * d;
        // Per chunk: its rows of dx, and its partial Σ g·x̂ and Σ g.
        let partial = |(x, (g, dx)): (&[T], (&[T], &mut [T]))| -> Vec<T> {
            let mut sums = vec![T::zero(); 2 * d];
            let mut xhat = vec![T::zero(); d];
            for ((x, g), dx) in x.chunks(d).zip(g.chunks(d)).zip(dx.chunks_mut(d)) {
                let (mean, rstd) = moments(x, self.eps);
                let (mut mean_dy, mut mean_dy_xhat) = (T::zero(), T::zero());
                for i in 0..d {
                    xhat[i] = (x[i] - mean) * rstd;
                    let dy = g[i] * w[i];
                    mean_dy += dy;
                    mean_dy_xhat += dy * xhat[i];
                    sums[i] += g[i] * xhat[i];
                    sums[d + i] += g[i];
                }
                let n = T::from_f64(d as f64);
                mean_dy /= n;
                mean_dy_xhat /= n;
                for i in 0..d {
                    dx[i] = rstd * (g[i] * w[i] - mean_dy - xhat[i] * mean_dy_xhat);
                }
            }
            sums
        };
        let partials: Vec<Vec<T>> = if x.len() < 2 * CHUNK {
            x.chunks(chunk)
                .zip(g.chunks(chunk).zip(dx.chunks_mut(chunk)))
                .map(partial)
                .collect()
        } else {
            x.par_chunks(chunk)
                .zip(g.par_chunks(chunk).zip(dx.par_chunks_mut(chunk)))
                .map(partial)
                .collect()
        };
        debug_assert_eq!(partials.len(), rows.div_ceil(chunk / d));
        add_in_order(sums, partials);
        out
    }
}

impl CustomOp3 for LayerNorm {
    fn name(&self) -> &'static str {
        "fused-layer-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l1)?;
        if l2.shape().elem_count() != d || l3.shape().elem_count() != d {
            bail!("layer norm: weight and bias must have the {d} elements of the last dimension");
        }
        let y = float_dispatch!(s1, self.name(), T => self.forward::<T>(
            elements(s1, l1, self.name())?,
            elements(s2, l2, self.name())?,
            elements(s3, l3, self.name())?,
        ));
        Ok((y, l1.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _y: &Tensor,
        g: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let d = w.elem_count();
        let rows = x.elem_count() / d;
        let packed = x.apply_op3_no_bwd(w, &g.contiguous()?, &LayerNormGrad { eps: self.eps })?;
        let dx = packed.narrow(0, 0, rows)?.reshape(x.shape())?;
        let dw = packed.narrow(0, rows, 1)?.reshape(w.shape())?;
        let db = packed.narrow(0, rows + 1, 1)?.reshape(w.shape())?;
        Ok((Some(dx), Some(dw), Some(db)))
    }
}

/// The layer norm's backward kernel: (x, w, dy) → [dx rows; dw; db].
struct LayerNormGrad {
    eps: f64,
}

impl CustomOp3 for LayerNormGrad {
    fn name(&self) -> &'static str {
        "fused-layer-norm-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l1)?;
        let rows = l1.shape().elem_count() / d;
        let op = LayerNorm { eps: self.eps };
        let out = float_dispatch!(s1, self.name(), T => op.backward::<T>(
            elements(s1, l1, self.name())?,
            elements(s2, l2, self.name())?,
            elements(s3, l3, self.name())?,
        ));
        Ok((out, Shape::from((rows + 2, d))))
    }
}

// ------------------------------------------------------------------- softmax

/// softmax(scale · x) over the last dimension.
pub fn softmax(x: &Tensor, scale: f64) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Softmax { scale })
}

struct Softmax {
    scale: f64,
}

impl CustomOp1 for Softmax {
    fn name(&self) -> &'static str {
        "fused-softmax"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l)?;
        let y = float_dispatch!(s, self.name(), T => {
            let x: &[T] = elements(s, l, self.name())?;
            let scale = T::from_f64(self.scale);
            let mut y = vec![T::from_f64(0.0); x.len()];
            fill_rows(&mut y, d, |first, y| {
                let x = &x[first * d..first * d + y.len()];
                for (x, y) in x.chunks(d).zip(y.chunks_mut(d)) {
                    let max = x.iter().fold(x[0], |m, &v| if v > m { v } else { m });
                    let mut sum = T::from_f64(0.0);
                    for (y, &x) in y.iter_mut().zip(x) {
                        *y = ((x - max) * scale).exp();
                        sum += *y;
                    }
                    for y in y.iter_mut() {
                        *y /= sum;
                    }
                }
            });
            y
        });
        Ok((y, l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, y: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        let grad = y.apply_op2_no_bwd(&g.contiguous()?, &SoftmaxGrad { scale: self.scale })?;
        Ok(Some(grad))
    }
}

/// softmax's backward kernel: (y, dy) → scale · y · (dy − Σ dy·y).
struct SoftmaxGrad {
    scale: f64,
}

impl CustomOp2 for SoftmaxGrad {
    fn name(&self) -> &'static str {
        "fused-softmax-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let d = last_dim(l1)?;
        let out = float_dispatch!(s1, self.name(), T => {
            let y: &[T] = elements(s1, l1, self.name())?;
            let g: &[T] = elements(s2, l2, self.name())?;
            let scale = T::from_f64(self.scale);
            let mut dx = vec![T::from_f64(0.0); y.len()];
            fill_rows(&mut dx, d, |first, dx| {
                let y = &y[first * d..first * d + dx.len()];
                let g = &g[first * d..first * d + dx.len()];
                for ((y, g), dx) in y.chunks(d).zip(g.chunks(d)).zip(dx.chunks_mut(d)) {
                    let dot = y.iter().zip(g).fold(T::from_f64(0.0), |s, (&y, &g)| s + y * g);
                    for i in 0..d {
                        dx[i] = scale * y[i] * (g[i] - dot);
                    }
                }
            });
            dx
        });
        Ok((out, l1.shape().clone()))
    }
}

// ------------------------------------------------- elementwise activations

/// An activation applied element by element, with its derivative.
trait Activation: Send + Sync + Copy + 'static {
    const NAME: &'static str;
    const GRAD_NAME: &'static str;
    fn value<T: Real>(&self, x: T) -> T;
    fn slope<T: Real>(&self, x: T) -> T;
}

/// GELU, erf form (PyTorch's `nn.GELU()`): x · Φ(x).
#[derive(Clone, Copy)]
struct Gelu;

impl Activation for Gelu {
    const NAME: &'static str = "fused-gelu";
    const GRAD_NAME: &'static str = "fused-gelu-grad";
    fn value<T: Real>(&self, x: T) -> T {
        let half = T::from_f64(0.5);
        half * x * (T::one() + (x * T::from_f64(std::f64::consts::FRAC_1_SQRT_2)).erf())
    }
    /// Φ(x) + x · φ(x).
    fn slope<T: Real>(&self, x: T) -> T {
        let half = T::from_f64(0.5);
        let cdf = half * (T::one() + (x * T::from_f64(std::f64::consts::FRAC_1_SQRT_2)).erf());
        let pdf =
            T::from_f64(0.5 * std::f64::consts::FRAC_2_SQRT_PI * std::f64::consts::FRAC_1_SQRT_2)
                * (-(half * x * x)).exp();
        cdf + x * pdf
    }
}

/// max(x, 0) + slope · min(x, 0).
#[derive(Clone, Copy)]
struct LeakyRelu(f64);

impl Activation for LeakyRelu {
    const NAME: &'static str = "fused-leaky-relu";
    const GRAD_NAME: &'static str = "fused-leaky-relu-grad";
    fn value<T: Real>(&self, x: T) -> T {
        if x > T::zero() {
            x
        } else {
            x * T::from_f64(self.0)
        }
    }
    fn slope<T: Real>(&self, x: T) -> T {
        if x > T::zero() {
            T::one()
        } else {
            T::from_f64(self.0)
        }
    }
}

/// GELU (erf form) element by element.
pub fn gelu(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Elementwise(Gelu))
}

/// Leaky ReLU element by element.
pub fn leaky_relu(x: &Tensor, slope: f64) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Elementwise(LeakyRelu(slope)))
}

struct Elementwise<A>(A);

/// `f(x, [dy])` element by element, in parallel chunks when large.
fn map_elements<T: Real>(x: &[T], g: Option<&[T]>, f: impl Fn(T, T) -> T + Sync) -> Vec<T> {
    let mut y = vec![T::zero(); x.len()];
    fill_rows(&mut y, CHUNK, |first, y| {
        let start = first * CHUNK;
        let x = &x[start..start + y.len()];
        match g {
            Some(g) => {
                let g = &g[start..start + y.len()];
                for ((y, &x), &g) in y.iter_mut().zip(x).zip(g) {
                    *y = f(x, g);
                }
            }
            None => {
                for (y, &x) in y.iter_mut().zip(x) {
                    *y = f(x, T::zero());
                }
            }
        }
    });
    y
}

impl<A: Activation> CustomOp1 for Elementwise<A> {
    fn name(&self) -> &'static str {
        A::NAME
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let y = float_dispatch!(s, A::NAME, T => {
            map_elements::<T>(elements(s, l, A::NAME)?, None, |x, _| self.0.value(x))
        });
        Ok((y, l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, _y: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(x.apply_op2_no_bwd(
            &g.contiguous()?,
            &ElementwiseGrad(self.0),
        )?))
    }
}

/// An activation's backward kernel: (x, dy) → dy · f′(x).
struct ElementwiseGrad<A>(A);

impl<A: Activation> CustomOp2 for ElementwiseGrad<A> {
    fn name(&self) -> &'static str {
        A::GRAD_NAME
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let dx = float_dispatch!(s1, A::GRAD_NAME, T => {
            let g: &[T] = elements(s2, l2, A::GRAD_NAME)?;
            map_elements::<T>(elements(s1, l1, A::GRAD_NAME)?, Some(g), |x, g| g * self.0.slope(x))
        });
        Ok((dx, l1.shape().clone()))
    }
}

// -------------------------------------------------------------------- im2col

/// The geometry of a 1-D convolution's im2col.
#[derive(Clone, Copy)]
pub struct Taps {
    pub kernel: usize,
    pub stride: usize,
    pub padding: usize,
}

impl Taps {
    pub fn out_len(&self, len: usize) -> usize {
        (len + 2 * self.padding - self.kernel) / self.stride + 1
    }

    /// The input position tap `k` of output `t` reads, if inside.
    fn source(&self, t: usize, k: usize, len: usize) -> Option<usize> {
        (t * self.stride + k)
            .checked_sub(self.padding)
            .filter(|&i| i < len)
    }
}

/// (B, L, C) channels last → (B·L_out, C·K) columns, ordered (channel,
/// tap) like the kernel's rows; zero where a tap falls in the padding.
pub fn im2col(x: &Tensor, taps: Taps) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Im2col(taps))
}

struct Im2col(Taps);

impl CustomOp1 for Im2col {
    fn name(&self) -> &'static str {
        "fused-im2col"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let (b, len, c) = l.shape().dims3()?;
        let taps = self.0;
        let k = taps.kernel;
        if c == 0 || k == 0 || taps.stride == 0 {
            bail!(
                "im2col: {c} channels, kernel {k} and stride {}: each must be positive",
                taps.stride
            );
        }
        if len + 2 * taps.padding < k {
            bail!(
                "im2col: {len} samples with padding {} are shorter than the kernel {k}",
                taps.padding
            );
        }
        let out = taps.out_len(len);
        let width = c * k;
        let columns = float_dispatch!(s, self.name(), T => {
            let x: &[T] = elements(s, l, self.name())?;
            let mut columns = vec![T::from_f64(0.0); b * out * width];
            // One unit of work per output row (b, t).
            fill_rows(&mut columns, width, |first, rows| {
                for (r, row) in rows.chunks_mut(width).enumerate() {
                    let (n, t) = ((first + r) / out, (first + r) % out);
                    let signal = &x[n * len * c..(n + 1) * len * c];
                    for tap in 0..k {
                        if let Some(i) = taps.source(t, tap, len) {
                            for ch in 0..c {
                                row[ch * k + tap] = signal[i * c + ch];
                            }
                        }
                    }
                }
            });
            columns
        });
        Ok((columns, Shape::from((b * out, width))))
    }

    fn bwd(&self, x: &Tensor, _columns: &Tensor, g: &Tensor) -> Result<Option<Tensor>> {
        let (batch, len, channels) = x.dims3()?;
        let dx = g.contiguous()?.apply_op1_no_bwd(&Col2im {
            taps: self.0,
            batch,
            len,
            channels,
        })?;
        Ok(Some(dx))
    }
}

/// im2col's backward kernel: columns' gradient → (B, L, C), each input
/// element the sum over the taps that read it.
struct Col2im {
    taps: Taps,
    batch: usize,
    len: usize,
    channels: usize,
}

impl CustomOp1 for Col2im {
    fn name(&self) -> &'static str {
        "fused-col2im"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let Col2im {
            taps,
            batch,
            len,
            channels: c,
        } = *self;
        let k = taps.kernel;
        let out = taps.out_len(len);
        let width = c * k;
        if l.shape().elem_count() != batch * out * width {
            bail!(
                "col2im: {} gradient elements for {batch}×{out}×{width}",
                l.shape().elem_count()
            );
        }
        let dx = float_dispatch!(s, self.name(), T => {
            let g: &[T] = elements(s, l, self.name())?;
            let mut dx = vec![T::from_f64(0.0); batch * len * c];
            // One signal per unit: each input element is summed in one place,
            // taps in order.
            let one = |(n, signal): (usize, &mut [T])| {
                let g = &g[n * out * width..(n + 1) * out * width];
                for (t, row) in g.chunks(width).enumerate() {
                    for tap in 0..k {
                        if let Some(i) = taps.source(t, tap, len) {
                            for ch in 0..c {
                                signal[i * c + ch] += row[ch * k + tap];
                            }
                        }
                    }
                }
            };
            if dx.len() < 2 * CHUNK {
                dx.chunks_mut(len * c).enumerate().for_each(one);
            } else {
                dx.par_chunks_mut(len * c).enumerate().for_each(one);
            }
            dx
        });
        Ok((dx, Shape::from((batch, len, c))))
    }
}
