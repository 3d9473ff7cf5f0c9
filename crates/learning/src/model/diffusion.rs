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

use super::config::{DiffusionConfig, Prediction};

/// β_k and ᾱ_k = Π_{j≤k} (1 − β_j) for k = 1..=K (stored 0-based), and
/// what the network predicts.
#[derive(Clone, Debug)]
pub struct Schedule {
    betas: Vec<f64>,
    alpha_bars: Vec<f64>,
    pub prediction: Prediction,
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
        Schedule {
            betas,
            alpha_bars,
            prediction: config.prediction,
        }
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

/// The dimension-normalised prediction loss: mean of (output − target)².
pub fn loss(predicted: &Tensor, target: &Tensor) -> Result<Tensor> {
    (predicted - target)?.sqr()?.mean_all()
}

/// The velocity term: the mean square error of the frame-to-frame
/// differences of `clean` (B, 30, F) against `x0`'s, both continuing from
/// `history`'s last frame (B, 4, F), so the seam counts too.
pub fn velocity_loss(clean: &Tensor, x0: &Tensor, history: &Tensor) -> Result<Tensor> {
    let (_, h, _) = history.dims3()?;
    let last = history.narrow(1, h - 1, 1)?;
    let differences = |frames: &Tensor| -> Result<Tensor> {
        let whole = Tensor::cat(&[&last, frames], 1)?;
        let n = whole.dim(1)?;
        whole.narrow(1, 1, n - 1)? - whole.narrow(1, 0, n - 1)?
    };
    loss(&differences(clean)?, &differences(x0)?)
}

impl Prediction {
    /// What the network should output for clean `x0` noised with `noise`
    /// where ᾱ = `a`.
    pub fn target(self, x0: f32, noise: f32, a: f64) -> f32 {
        match self {
            Prediction::Epsilon => noise,
            Prediction::Sample => x0,
            Prediction::Velocity => (a.sqrt() * noise as f64 - (1.0 - a).sqrt() * x0 as f64) as f32,
        }
    }

    /// The clean estimate x̂₀ from the output at state `x` where ᾱ = `a`.
    pub fn clean(self, output: f64, x: f64, a: f64) -> f64 {
        let (state, out) = self.clean_coefficients(a);
        state * x + out * output
    }

    /// x̂₀ = c_state·x_k + c_output·output: (c_state, c_output) at ᾱ = `a`.
    pub fn clean_coefficients(self, a: f64) -> (f64, f64) {
        match self {
            Prediction::Epsilon => (1.0 / a.sqrt(), -(1.0 - a).sqrt() / a.sqrt()),
            Prediction::Sample => (0.0, 1.0),
            Prediction::Velocity => (a.sqrt(), -(1.0 - a).sqrt()),
        }
    }

    /// The noise estimate ε̂ from the output at state `x` where ᾱ = `a`.
    pub fn noise(self, output: f64, x: f64, a: f64) -> f64 {
        match self {
            Prediction::Epsilon => output,
            Prediction::Sample => (x - a.sqrt() * output) / (1.0 - a).sqrt(),
            Prediction::Velocity => (1.0 - a).sqrt() * x + a.sqrt() * output,
        }
    }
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
            prediction: Prediction::Epsilon,
        });
        assert_eq!(s.steps(), 500);
        assert_eq!((s.beta(1), s.beta(500)), (1e-4, 0.02));
        // The linear schedule's known values (β from 1e-4 to 0.02 over 500 steps).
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

    #[test]
    fn every_prediction_gives_back_the_clean_frames_and_the_noise_of_its_target() {
        // With the exact output, each parametrisation recovers x0 and ε at
        // any noise level (f64 round-off only).
        let (x0, e) = (0.7f32, -1.3f32);
        for prediction in [
            Prediction::Epsilon,
            Prediction::Sample,
            Prediction::Velocity,
        ] {
            for a in [0.9999f64, 0.5, 0.006353] {
                let x = a.sqrt() * x0 as f64 + (1.0 - a).sqrt() * e as f64;
                let out = prediction.target(x0, e, a) as f64;
                let clean = prediction.clean(out, x, a);
                let noise = prediction.noise(out, x, a);
                // f32 targets: ~1e-7 relative, amplified by 1/√ᾱ ≤ 12.6
                // (ε at the last step) or 1/√(1−ᾱ) ≤ 100 (x0 at the first).
                assert!(
                    (clean - x0 as f64).abs() < 2e-5,
                    "{prediction:?} {a}: {clean}"
                );
                assert!(
                    (noise - e as f64).abs() < 2e-5,
                    "{prediction:?} {a}: {noise}"
                );
            }
        }
        // v at ᾱ = 0.5: (ε − x0)/√2.
        let v = Prediction::Velocity.target(x0, e, 0.5) as f64;
        assert!((v - (e - x0) as f64 / 2f64.sqrt()).abs() < 1e-6);
    }

    #[test]
    fn the_velocity_term_compares_differences_from_the_last_history_frame() {
        use candle_core::Device;
        let t =
            |v: &[f64], frames: usize| Tensor::from_slice(v, (1, frames, 1), &Device::Cpu).unwrap();
        let history = t(&[9.0, 9.0, 9.0, 1.0], 4);
        let x0 = t(&[2.0, 3.0, 4.0], 3);
        // Differences of x0: 1, 1, 1. A constant offset of the whole clip
        // changes only the seam's difference (1 → 1 + 0.5).
        let shifted = t(&[2.5, 3.5, 4.5], 3);
        let loss = |c: &Tensor| {
            velocity_loss(c, &x0, &history)
                .unwrap()
                .to_scalar::<f64>()
                .unwrap()
        };
        assert!((loss(&shifted) - 0.25 / 3.0).abs() < 1e-12);
        assert_eq!(loss(&x0), 0.0);
        // Jitter costs: differences 1, 3, −1 against 1, 1, 1.
        let jittery = t(&[2.0, 5.0, 4.0], 3);
        assert!((loss(&jittery) - 8.0 / 3.0).abs() < 1e-12);
    }
}
