//! The DDPM of the paper (§IV-B): K = 500 steps with betas linear from 1e-4
//! to 0.02, the forward noising x_k = √ᾱ_k x_0 + √(1 − ᾱ_k) ε, and the
//! training objective.
//!
//! The loss is the dimension-normalised ε-prediction MSE: the mean of
//! (ε̂ − ε)² over the batch, the 30 target frames and every dimension of
//! the (normalised) representation, so its scale does not depend on the
//! batch, the window or the representation's width, and predicting zero
//! scores 1. The 4 history frames are conditioning, not predicted, and
//! carry no loss.

use candle_core::{Result, Tensor};

use super::config::DiffusionConfig;

/// β_k and ᾱ_k = Π_{j≤k} (1 − β_j) for k = 1..=K (stored 0-based).
#[derive(Clone, Debug)]
pub struct Schedule {
    betas: Vec<f64>,
    alpha_bars: Vec<f64>,
}

impl Schedule {
    pub fn new(config: &DiffusionConfig) -> Schedule {
        let k = config.steps;
        let betas: Vec<f64> = (0..k)
            .map(|i| {
                config.beta_start
                    + (config.beta_end - config.beta_start) * i as f64 / (k - 1) as f64
            })
            .collect();
        let mut product = 1.0;
        let alpha_bars = betas
            .iter()
            .map(|b| {
                product *= 1.0 - b;
                product
            })
            .collect();
        Schedule { betas, alpha_bars }
    }

    /// K.
    pub fn steps(&self) -> usize {
        self.betas.len()
    }

    /// β_k, k ∈ 1..=K.
    pub fn beta(&self, k: usize) -> f64 {
        self.betas[k - 1]
    }

    /// ᾱ_k, k ∈ 1..=K.
    pub fn alpha_bar(&self, k: usize) -> f64 {
        self.alpha_bars[k - 1]
    }

    /// x_k = √ᾱ_k x_0 + √(1 − ᾱ_k) ε, window by window: `x0` and `noise`
    /// hold `steps.len()` windows of equal size, one after the other.
    pub fn noised(&self, x0: &[f32], noise: &[f32], steps: &[usize]) -> Vec<f32> {
        assert_eq!(x0.len(), noise.len());
        let per = x0.len() / steps.len();
        x0.chunks(per)
            .zip(noise.chunks(per))
            .zip(steps)
            .flat_map(|((x, e), &k)| {
                let a = self.alpha_bar(k);
                let (s, n) = (a.sqrt() as f32, (1.0 - a).sqrt() as f32);
                x.iter().zip(e).map(move |(x, e)| s * x + n * e)
            })
            .collect()
    }
}

/// The dimension-normalised ε-prediction loss: mean of (ε̂ − ε)².
pub fn loss(predicted: &Tensor, noise: &Tensor) -> Result<Tensor> {
    (predicted - noise)?.sqr()?.mean_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_schedule_has_the_documented_alpha_bars() {
        let s = Schedule::new(&DiffusionConfig {
            steps: 500,
            beta_start: 1e-4,
            beta_end: 0.02,
        });
        assert_eq!(s.steps(), 500);
        assert_eq!((s.beta(1), s.beta(500)), (1e-4, 0.02));
        // The values research/model-metrics.md §4.4 gives.
        assert!((s.alpha_bar(1) - 0.9999).abs() < 1e-12);
        assert!((s.alpha_bar(250) - 0.280685).abs() < 1e-6);
        assert!((s.alpha_bar(500) - 0.006353).abs() < 1e-6);
        let x = s.noised(&[1.0, 2.0, 1.0, 2.0], &[0.5, -0.5, 0.5, -0.5], &[1, 500]);
        let (a1, a500) = (s.alpha_bar(1), s.alpha_bar(500));
        let expect = |x: f64, e: f64, a: f64| (a.sqrt() * x + (1.0 - a).sqrt() * e) as f32;
        assert_eq!(
            x,
            [
                expect(1.0, 0.5, a1),
                expect(2.0, -0.5, a1),
                expect(1.0, 0.5, a500),
                expect(2.0, -0.5, a500)
            ]
        );
    }
}
