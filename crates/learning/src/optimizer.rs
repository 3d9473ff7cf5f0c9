//! AdamW with global gradient-norm clipping and the learning-rate
//! schedule, fused: one pass per parameter over host copies of its value,
//! gradient and moments, parameters in parallel.
//!
//! Ours rather than candle-nn's `AdamW`: that one runs about a dozen
//! separate tensor operations per parameter (~1 s per step at the paper's
//! 34 M parameters), cannot clip, and
//! keeps its moments private, so they could not be checkpointed.

use candle_core::backprop::GradStore;
use candle_core::{Result, Tensor, Var};
use rayon::prelude::*;

use crate::model::config::TrainConfig;

/// Linear warm-up to `lr`, then cosine decay to `lr · min_lr_ratio` at
/// `steps`; `step` counts from 1.
pub fn learning_rate(config: &TrainConfig, step: u64) -> f64 {
    let warm = config.warmup_steps.min(config.steps);
    if step <= warm {
        return config.lr * step as f64 / warm.max(1) as f64;
    }
    let span = (config.steps - warm).max(1) as f64;
    let progress = ((step - warm) as f64 / span).min(1.0);
    let floor = config.lr * config.min_lr_ratio;
    floor + (config.lr - floor) * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
}

/// The optimiser's state: the step count and both moments of every
/// parameter, in the parameters' order.
#[derive(Clone, Debug, PartialEq)]
pub struct AdamW {
    pub step: u64,
    pub m: Vec<Vec<f32>>,
    pub v: Vec<Vec<f32>>,
    beta1: f32,
    beta2: f32,
    eps: f32,
    weight_decay: f64,
    clip_norm: f64,
}

/// What one update did.
#[derive(Clone, Copy, Debug)]
pub struct Update {
    pub lr: f64,
    /// The gradient's global L2 norm before clipping.
    pub grad_norm: f64,
}

impl AdamW {
    pub fn new(vars: &[(String, Var)], config: &TrainConfig) -> AdamW {
        let zeros = || {
            vars.iter()
                .map(|(_, v)| vec![0f32; v.elem_count()])
                .collect()
        };
        AdamW {
            step: 0,
            m: zeros(),
            v: zeros(),
            beta1: config.beta1 as f32,
            beta2: config.beta2 as f32,
            eps: config.eps as f32,
            weight_decay: config.weight_decay,
            clip_norm: config.clip_norm,
        }
    }

    /// One update of every parameter that has a gradient, at learning rate
    /// `lr`: the gradient scaled so its global norm is at most
    /// `clip_norm`, then θ ← θ(1 − lr·λ) − lr · m̂ / (√v̂ + ε).
    pub fn update(&mut self, vars: &[(String, Var)], grads: &GradStore, lr: f64) -> Result<Update> {
        let gradients: Vec<Option<Vec<f32>>> = vars
            .iter()
            .map(|(_, var)| {
                grads
                    .get(var.as_tensor())
                    .map(|g| {
                        g.flatten_all()?
                            .to_dtype(candle_core::DType::F32)?
                            .to_vec1::<f32>()
                    })
                    .transpose()
            })
            .collect::<Result<_>>()?;
        // Summed per parameter in f64, then in parameter order: the same
        // bits whatever the thread count.
        let squares: Vec<f64> = gradients
            .par_iter()
            .map(|g| {
                g.as_ref()
                    .map_or(0.0, |g| g.iter().map(|&x| (x as f64) * (x as f64)).sum())
            })
            .collect();
        let grad_norm = squares.iter().sum::<f64>().sqrt();
        let scale = if self.clip_norm > 0.0 && grad_norm > self.clip_norm {
            (self.clip_norm / grad_norm) as f32
        } else {
            1.0
        };
        self.step += 1;
        let t = self.step as i32;
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let correction1 = 1.0 - (b1 as f64).powi(t);
        let correction2 = 1.0 - (b2 as f64).powi(t);
        // lr · m̂ / (√v̂ + ε) = (lr / c1) · m / (√v / √c2 + ε).
        let step_size = (lr / correction1) as f32;
        let root_c2 = correction2.sqrt() as f32;
        let decay = (1.0 - lr * self.weight_decay) as f32;
        let updated: Vec<Option<Tensor>> = vars
            .par_iter()
            .zip(gradients.par_iter())
            .zip(self.m.par_iter_mut().zip(self.v.par_iter_mut()))
            .map(|(((_, var), g), (m, v))| {
                let Some(g) = g else { return Ok(None) };
                let dtype = var.dtype();
                let mut theta = var
                    .flatten_all()?
                    .to_dtype(candle_core::DType::F32)?
                    .to_vec1::<f32>()?;
                for i in 0..theta.len() {
                    let gi = g[i] * scale;
                    m[i] = b1 * m[i] + (1.0 - b1) * gi;
                    v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
                    theta[i] = theta[i] * decay - step_size * m[i] / (v[i].sqrt() / root_c2 + eps);
                }
                Tensor::from_vec(theta, var.shape(), var.device())?
                    .to_dtype(dtype)
                    .map(Some)
            })
            .collect::<Result<_>>()?;
        for ((_, var), value) in vars.iter().zip(updated) {
            if let Some(value) = value {
                var.set(&value)?;
            }
        }
        Ok(Update { lr, grad_norm })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Config;
    use candle_core::Device;

    /// One parameter, two updates, against the AdamW equations written out
    /// in f64 (the recurrence `torch.optim.AdamW` documents).
    #[test]
    fn two_updates_follow_the_adamw_equations_with_clipping() {
        let mut config = Config::preset("tiny").unwrap().train;
        config.clip_norm = 1.0;
        config.weight_decay = 0.1;
        let x = Var::from_vec(vec![1.0f32, -2.0, 0.5], 3, &Device::Cpu).unwrap();
        let vars = vec![("x".to_string(), x.clone())];
        let mut opt = AdamW::new(&vars, &config);
        let (b1, b2, eps, wd) = (config.beta1, config.beta2, config.eps, config.weight_decay);
        let mut theta = [1.0f64, -2.0, 0.5];
        let (mut m, mut v) = (vec![0f64; 3], vec![0f64; 3]);
        for (t, lr) in [(1, 0.01), (2, 0.02)] {
            // loss = Σ c_i x_i², gradient 2 c_i x_i (norm above 1: clipped).
            let c = Tensor::new(&[3.0f32, 1.0, -4.0], &Device::Cpu).unwrap();
            let loss = (x.as_tensor().sqr().unwrap() * &c)
                .unwrap()
                .sum_all()
                .unwrap();
            let grads = loss.backward().unwrap();
            let update = opt.update(&vars, &grads, lr).unwrap();
            let g: Vec<f64> = theta
                .iter()
                .zip([3.0, 1.0, -4.0])
                .map(|(x, c)| 2.0 * c * x)
                .collect();
            let norm = g.iter().map(|g| g * g).sum::<f64>().sqrt();
            assert!((update.grad_norm - norm).abs() < 1e-4 * norm);
            let scale = (1.0 / norm).min(1.0);
            for i in 0..3 {
                let gi = g[i] * scale;
                m[i] = b1 * m[i] + (1.0 - b1) * gi;
                v[i] = b2 * v[i] + (1.0 - b2) * gi * gi;
                let mh = m[i] / (1.0 - b1.powi(t));
                let vh = v[i] / (1.0 - b2.powi(t));
                theta[i] = theta[i] * (1.0 - lr * wd) - lr * mh / (vh.sqrt() + eps);
            }
            let got = x.as_tensor().to_vec1::<f32>().unwrap();
            for i in 0..3 {
                // f32 state: ~1e-7 relative per operation.
                assert!(
                    (got[i] as f64 - theta[i]).abs() < 1e-5,
                    "step {t} x[{i}]: {} vs {}",
                    got[i],
                    theta[i]
                );
            }
        }
        assert_eq!(opt.step, 2);
    }

    #[test]
    fn the_schedule_warms_up_then_decays_to_its_floor() {
        let mut config = Config::preset("tiny").unwrap().train;
        config.lr = 1.0;
        config.warmup_steps = 10;
        config.steps = 110;
        config.min_lr_ratio = 0.1;
        assert!((learning_rate(&config, 5) - 0.5).abs() < 1e-12);
        assert!((learning_rate(&config, 10) - 1.0).abs() < 1e-12);
        assert!((learning_rate(&config, 60) - 0.55).abs() < 1e-12);
        assert!((learning_rate(&config, 110) - 0.1).abs() < 1e-12);
        assert!((learning_rate(&config, 500) - 0.1).abs() < 1e-12);
    }
}
