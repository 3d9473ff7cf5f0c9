//! The reverse diffusion for a batch of windows: the paper's 500-step
//! ancestral DDPM sampler and a few-step deterministic DDIM sampler, both
//! with the analytic workspace guidance, and the divergence check.
//!
//! Each step runs the frozen denoiser once on the whole batch; everything
//! else (the clean estimate, the guidance, the update) is host-side f64
//! per window, with each window's own generator, so a window's result does
//! not depend on what else is in the batch beyond the denoiser's own
//! arithmetic.
//!
//! With the detached prediction ε, x̂₀ = (x_k − √(1−ᾱ_k) ε)/√ᾱ_k, and
//! since the model's state is normalised (x = (raw − mean)/std),
//! ∇_{x_k} C_W = std ⊙ ∇_raw C_W / √ᾱ_k. Then ε̃ = ε + λ_k ∇_{x_k} C_W
//! replaces ε in the update:
//! - DDPM: x_{k−1} = (x_k − β_k/√(1−ᾱ_k) ε̃)/√(1−β_k) + σ_k z with the
//!   posterior variance σ_k² = β_k (1−ᾱ_{k−1})/(1−ᾱ_k), no noise at k = 1;
//! - DDIM (η = 0) over N steps evenly spaced from K down to 1:
//!   x̃₀ = (x_k − √(1−ᾱ_k) ε̃)/√ᾱ_k, x_{k'} = √ᾱ_{k'} x̃₀ + √(1−ᾱ_{k'}) ε̃,
//!   and x̃₀ itself after the last step. λ_k is the same formula, so the
//!   fast sampler applies the guidance at fewer steps.

use candle_core::{DType, Device, Tensor};

use super::guidance::{self, WristDecoder};
use crate::checkpoint::{CheckpointError, Loaded};
use crate::model::data::{Batch, Normaliser};
use crate::model::diffusion::Schedule;
use crate::model::network::Denoiser;
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::{AUDIO_SAMPLES, HISTORY, STORED, TARGET};

/// Which reverse process to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Method {
    /// Every one of the K steps, ancestral.
    Ddpm,
    /// `steps` evenly spaced steps, deterministic.
    Ddim { steps: usize },
}

/// How to sample.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Settings {
    pub method: Method,
    /// G: λ_k = G·√(1 − ᾱ_k) at the guided steps; 0 turns guidance off.
    pub guidance: f64,
    /// Guidance runs for k ≤ this step (the paper's 250 of 500).
    pub guided_until: usize,
    /// A window diverges when a clean estimate at a step k ≤ `guided_until`
    /// or the output has a value beyond ± this (denormalised). Every
    /// dimension of both representations is a component of a unit
    /// direction, so data lies in [−1, 1]; the default 10 allows ten times
    /// that.
    pub divergence_bound: f64,
}

/// The paper's guidance strength.
pub const DEFAULT_GUIDANCE: f64 = 96.0;

/// The default bound of [`Settings::divergence_bound`].
pub const DEFAULT_DIVERGENCE_BOUND: f64 = 10.0;

impl Settings {
    /// The paper's sampler: full DDPM, G = 96 for k ≤ K/2.
    pub fn paper(steps: usize) -> Settings {
        Settings {
            method: Method::Ddpm,
            guidance: DEFAULT_GUIDANCE,
            guided_until: steps / 2,
            divergence_bound: DEFAULT_DIVERGENCE_BOUND,
        }
    }

    /// The diffusion steps visited, first to last.
    pub fn schedule(&self, steps: usize) -> Vec<usize> {
        match self.method {
            Method::Ddpm => (1..=steps).rev().collect(),
            Method::Ddim { steps: n } => {
                // Evenly spaced from K down to 1 (both visited): the last
                // clean estimate is taken where the state is nearly clean,
                // as DDPM's is, rather than at K/N, where the state still
                // holds √(1 − ᾱ) noise for the network to pass through.
                let n = n.clamp(1, steps);
                let mut ks: Vec<usize> = (0..n)
                    .map(|i| {
                        let span = (steps - 1) as f64;
                        let back = if n == 1 {
                            0.0
                        } else {
                            span * i as f64 / (n - 1) as f64
                        };
                        steps - back.round() as usize
                    })
                    .collect();
                ks.dedup();
                ks
            }
        }
    }
}

/// One window to generate.
#[derive(Clone, Debug)]
pub struct Request {
    /// 4 × dim raw (denormalised) frames in the model's representation.
    pub history: Vec<f32>,
    /// 36,266 samples at 16 kHz, int16.
    pub audio: Vec<i16>,
    /// (lx, ux, ly, uy, lz, uz), arm lengths.
    pub workspace: [f64; 6],
    /// The window's own generator (initial noise and DDPM noise).
    pub rng: Rng,
}

/// Why a window's sampling was stopped.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Divergence {
    /// The diffusion step at which it was seen (0: the output).
    pub step: usize,
    /// What was seen.
    pub reason: String,
}

/// A generated window.
#[derive(Clone, Debug, PartialEq)]
pub struct Generated {
    /// 30 × dim raw frames in the model's representation.
    pub frames: Vec<f32>,
    /// max v of the guidance cost at the last guided step (arm lengths), or
    /// `None` without guidance.
    pub last_guided_violation: Option<f64>,
}

/// The reverse process without the network: the schedule, the
/// normalisation and the wrist decoder. [`Process::run`] takes the
/// denoiser as a function, so tests can plug in one whose answer is known.
#[derive(Clone, Debug)]
pub struct Process {
    pub schedule: Schedule,
    pub normaliser: Normaliser,
    pub decoder: WristDecoder,
}

/// One window's start for [`Process::run`].
pub struct Start {
    /// Its generator: the initial noise, then the DDPM noise.
    pub rng: Rng,
    pub workspace: [f64; 6],
}

impl Process {
    /// Frame width of the representation.
    pub fn dim(&self) -> usize {
        self.decoder.dim()
    }

    /// Runs the reverse process for the windows of `starts` at once.
    /// `predict(state, k)` returns ε̂ for the normalised state of every
    /// window (B × 30 × dim, f32); `on_step` is called after each call.
    pub fn run(
        &self,
        starts: Vec<Start>,
        settings: &Settings,
        mut predict: impl FnMut(Vec<f32>, usize) -> candle_core::Result<Vec<f32>>,
        mut on_step: impl FnMut(),
    ) -> candle_core::Result<Vec<Result<Generated, Divergence>>> {
        let per = TARGET * self.dim();
        let (mut rngs, workspaces): (Vec<Rng>, Vec<[f64; 6]>) =
            starts.into_iter().map(|s| (s.rng, s.workspace)).unzip();
        let mut x: Vec<f64> = rngs
            .iter_mut()
            .flat_map(|rng| rng.normals(per))
            .map(f64::from)
            .collect();
        let mut outcome: Vec<Result<Generated, Divergence>> = (0..rngs.len())
            .map(|_| {
                Ok(Generated {
                    frames: Vec::new(),
                    last_guided_violation: None,
                })
            })
            .collect();
        let ks = settings.schedule(self.schedule.steps());
        for (i, &k) in ks.iter().enumerate() {
            let eps = predict(x.iter().map(|&v| v as f32).collect(), k)?;
            on_step();
            let next = ks.get(i + 1).copied();
            for (w, result) in outcome.iter_mut().enumerate() {
                let Ok(generated) = result else { continue };
                let range = w * per..(w + 1) * per;
                let eps: Vec<f64> = eps[range.clone()].iter().map(|&v| v as f64).collect();
                let step = Step {
                    process: self,
                    settings,
                    k,
                    next,
                    workspace: &workspaces[w],
                };
                match step.take(&mut x[range], &eps, &mut rngs[w]) {
                    Ok(Some(violation)) => generated.last_guided_violation = Some(violation),
                    Ok(None) => {}
                    Err(divergence) => *result = Err(divergence),
                }
            }
        }
        for (w, result) in outcome.iter_mut().enumerate() {
            let Ok(generated) = result else { continue };
            let mut frames: Vec<f32> = x[w * per..(w + 1) * per]
                .iter()
                .map(|&v| v as f32)
                .collect();
            self.normaliser.denormalise(&mut frames);
            match out_of_range(&frames, settings.divergence_bound) {
                Some(reason) => *result = Err(Divergence { step: 0, reason }),
                None => generated.frames = frames,
            }
        }
        Ok(outcome)
    }
}

/// A frozen model with what sampling needs.
pub struct Sampler {
    model: Denoiser,
    process: Process,
    device: Device,
}

impl Sampler {
    /// The checkpoint's model, frozen, on `device`.
    pub fn new(checkpoint: &Loaded, device: &Device) -> Result<Sampler, CheckpointError> {
        let config = &checkpoint.meta.config;
        Ok(Sampler {
            model: checkpoint.frozen_model(DType::F32, device)?,
            process: Process {
                schedule: Schedule::new(&config.diffusion),
                normaliser: checkpoint.normaliser.clone(),
                decoder: WristDecoder::new(config.model.representation),
            },
            device: device.clone(),
        })
    }

    /// A sampler from a model and its process (`new` takes both from a
    /// checkpoint).
    pub fn from_parts(model: Denoiser, process: Process, device: &Device) -> Sampler {
        Sampler {
            model,
            process,
            device: device.clone(),
        }
    }

    /// A sampler of `config` with seeded, untrained weights, for
    /// benchmarks and tests of the machinery around it (its speed and its
    /// mechanics do not depend on the weights). The normaliser is centred
    /// on a plausible upper-body pose (so the rest pose encodes) with a
    /// spread of 0.5, the size of unit-direction components.
    pub fn untrained(
        config: &crate::model::config::Config,
        seed: u64,
        device: &Device,
    ) -> Result<Sampler, crate::model::params::ParamsError> {
        use gestadapt_dataset::skeleton::{JOINT_COUNT, PARENTS};
        use nalgebra::Vector3;
        let mut params =
            crate::model::params::Params::fresh_frozen(Rng::new(seed), DType::F32, device);
        let model = Denoiser::new(&mut params, &config.model)?;
        let representation = config.model.representation;
        // Every bone down and a little forward, bent joint by joint: no
        // two bones of a hand are parallel, so its palm frame exists.
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let parent = PARENTS[j].expect("every joint but spine3 has a parent");
            let a = j as f64;
            joints[j] = joints[parent] + Vector3::new(0.1 * a.sin(), -0.05, 0.1 + 0.02 * a.cos());
        }
        let frame = gestadapt_dataset::features::encode(&joints)
            .expect("the pose above encodes")
            .map(|v| v as f32);
        let mean = crate::model::data::to_representation(&frame, representation);
        let process = Process {
            schedule: Schedule::new(&config.diffusion),
            normaliser: Normaliser {
                std: vec![0.5; mean.len()],
                mean,
            },
            decoder: WristDecoder::new(representation),
        };
        Ok(Sampler::from_parts(model, process, device))
    }

    /// Frame width of the model's representation.
    pub fn dim(&self) -> usize {
        self.process.dim()
    }

    /// K.
    pub fn steps(&self) -> usize {
        self.process.schedule.steps()
    }

    pub fn normaliser(&self) -> &Normaliser {
        &self.process.normaliser
    }

    /// Generates each request's 30 target frames. `on_step` is called after
    /// every denoiser call.
    pub fn sample(
        &self,
        requests: Vec<Request>,
        settings: &Settings,
        on_step: impl FnMut(),
    ) -> candle_core::Result<Vec<Result<Generated, Divergence>>> {
        let dim = self.dim();
        let mut batch = Batch::new(dim);
        let mut starts = Vec::with_capacity(requests.len());
        for request in requests {
            assert_eq!(request.history.len(), HISTORY * dim);
            assert_eq!(request.audio.len(), AUDIO_SAMPLES);
            let mut frames = request.history;
            self.normaliser().normalise(&mut frames);
            frames.resize(STORED * dim, 0.0);
            batch.push(
                &frames,
                &request.audio,
                &request.workspace.map(|v| v as f32),
            );
            starts.push(Start {
                rng: request.rng,
                workspace: request.workspace,
            });
        }
        let b = batch.size;
        let [history, audio, workspace] = batch.conditions(DType::F32, &self.device)?;
        let conditioning = self.model.condition(&history, &audio, &workspace)?;
        let schedule = &self.process.schedule;
        let predict = |state: Vec<f32>, k: usize| {
            let noisy = Tensor::from_slice(&state, (b, TARGET, dim), &self.device)?;
            let output: Vec<f32> = self
                .model
                .denoise(&conditioning, &noisy, &vec![k; b])?
                .flatten_all()?
                .to_vec1()?;
            // The process works with ε̂; an x₀-predicting model's answer is
            // turned into the ε̂ it implies at this state.
            let a = schedule.alpha_bar(k);
            Ok(output
                .iter()
                .zip(&state)
                .map(|(&o, &x)| schedule.prediction.noise(o as f64, x as f64, a) as f32)
                .collect())
        };
        self.process.run(starts, settings, predict, on_step)
    }
}

/// One reverse step of one window.
struct Step<'a> {
    process: &'a Process,
    settings: &'a Settings,
    k: usize,
    /// The next step visited (DDIM), `None` after the last.
    next: Option<usize>,
    workspace: &'a [f64; 6],
}

impl Step<'_> {
    /// Updates `x` (normalised, 30 × dim) in place from the prediction
    /// `eps`; returns the guidance's max v when it ran.
    fn take(&self, x: &mut [f64], eps: &[f64], rng: &mut Rng) -> Result<Option<f64>, Divergence> {
        let schedule = &self.process.schedule;
        let k = self.k;
        let a = schedule.alpha_bar(k);
        let (sa, s1a) = (a.sqrt(), (1.0 - a).sqrt());
        if let Some(bad) = x.iter().chain(eps).find(|v| !v.is_finite()) {
            return Err(Divergence {
                step: k,
                reason: format!("the state or the prediction became {bad}"),
            });
        }
        let mut guided = eps.to_vec();
        let mut violation = None;
        if k <= self.settings.guided_until {
            let (clean, cost) = guidance::at_state(
                &self.process.decoder,
                &self.process.normaliser,
                x,
                eps,
                a,
                self.workspace,
            );
            if let Some(reason) = out_of_range(&clean, self.settings.divergence_bound) {
                return Err(Divergence {
                    step: k,
                    reason: format!("the clean estimate {reason}"),
                });
            }
            let lambda = guidance::weight(self.settings.guidance, a, k, self.settings.guided_until);
            if lambda > 0.0 {
                for (e, g) in guided.iter_mut().zip(&cost.gradient) {
                    *e += lambda * g;
                }
                violation = Some(cost.max_violation);
            }
        }
        match self.settings.method {
            Method::Ddpm => {
                let beta = schedule.beta(k);
                let scale = beta / s1a;
                for (x, e) in x.iter_mut().zip(&guided) {
                    *x = (*x - scale * e) / (1.0 - beta).sqrt();
                }
                if k > 1 {
                    let previous = schedule.alpha_bar(k - 1);
                    let sigma = (beta * (1.0 - previous) / (1.0 - a)).sqrt();
                    let noise = rng.normals(x.len());
                    for (x, z) in x.iter_mut().zip(noise) {
                        *x += sigma * z as f64;
                    }
                }
            }
            Method::Ddim { .. } => {
                let (sp, s1p) = match self.next {
                    Some(next) => {
                        let p = schedule.alpha_bar(next);
                        (p.sqrt(), (1.0 - p).sqrt())
                    }
                    None => (1.0, 0.0),
                };
                for (x, e) in x.iter_mut().zip(&guided) {
                    let clean = (*x - s1a * e) / sa;
                    *x = sp * clean + s1p * e;
                }
            }
        }
        Ok(violation)
    }
}

/// Why `frames` are not motion: a non-finite value or one beyond ±`bound`.
fn out_of_range<T: Copy + Into<f64>>(frames: &[T], bound: f64) -> Option<String> {
    let mut largest = 0.0f64;
    for &v in frames {
        let v: f64 = v.into();
        if !v.is_finite() {
            return Some(format!("has a non-finite value ({v})"));
        }
        largest = largest.max(v.abs());
    }
    (largest > bound).then(|| format!("reaches {largest:.3}, beyond ±{bound}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::config::{Config, Representation};
    use crate::sample::wrists_m;

    /// A pose in raw features: spread joints, encoded.
    fn pose(t: f64) -> [f32; 123] {
        use gestadapt_dataset::skeleton::{JOINT_COUNT, PARENTS};
        use nalgebra::Vector3;
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let a = j as f64 + 0.1 * t;
            joints[j] = joints[p] + Vector3::new(0.1 * a.sin(), -0.05 - 0.01 * a.cos(), 0.08);
        }
        gestadapt_dataset::features::encode(&joints)
            .unwrap()
            .map(|v| v as f32)
    }

    /// The exact denoiser of a point mass at `x0` (normalised):
    /// ε̂ = (x_k − √ᾱ_k x0)/√(1 − ᾱ_k), so every clean estimate is x0.
    struct PointMass {
        process: Process,
        x0: Vec<f64>,
        raw: Vec<f32>,
    }

    impl PointMass {
        fn new() -> PointMass {
            let raw: Vec<f32> = (0..TARGET).flat_map(|t| pose(t as f64)).collect();
            let normaliser = Normaliser {
                mean: (0..123).map(|d| 0.05 * ((d % 5) as f32 - 2.0)).collect(),
                std: (0..123).map(|d| 0.3 + 0.02 * (d % 9) as f32).collect(),
            };
            let mut x0 = raw.clone();
            normaliser.normalise(&mut x0);
            let config = Config::preset("tiny").unwrap();
            PointMass {
                process: Process {
                    schedule: Schedule::new(&config.diffusion),
                    normaliser,
                    decoder: WristDecoder::new(Representation::Factorised),
                },
                x0: x0.iter().map(|&v| v as f64).collect(),
                raw,
            }
        }

        fn run(&self, settings: &Settings, workspace: [f64; 6]) -> Result<Generated, Divergence> {
            let predict = |state: Vec<f32>, k: usize| {
                let a = self.process.schedule.alpha_bar(k);
                Ok(state
                    .iter()
                    .zip(&self.x0)
                    .map(|(&x, x0)| ((x as f64 - a.sqrt() * x0) / (1.0 - a).sqrt()) as f32)
                    .collect())
            };
            let start = Start {
                rng: Rng::new(7),
                workspace,
            };
            let mut calls = 0;
            let mut out = self
                .process
                .run(vec![start], settings, predict, || calls += 1)
                .unwrap();
            assert_eq!(calls, settings.schedule(500).len());
            out.pop().unwrap()
        }
    }

    fn violation(frames: &[f32], workspace: &[f64; 6]) -> f64 {
        let frames: Vec<[f32; 123]> = frames.chunks(123).map(|f| f.try_into().unwrap()).collect();
        gestadapt_dataset::metrics::violation_cm(&wrists_m(&frames), workspace)
    }

    fn methods() -> [Method; 2] {
        [Method::Ddpm, Method::Ddim { steps: 10 }]
    }

    /// Both samplers must land on the point mass: the updates are exact for
    /// it, so only f32 rounding of the state and the prediction remains.
    #[test]
    fn samplers_return_the_point_mass_of_an_exact_denoiser() {
        let mass = PointMass::new();
        for method in methods() {
            let settings = Settings {
                method,
                guidance: 0.0,
                ..Settings::paper(500)
            };
            let out = mass
                .run(&settings, [-1.0, 1.0, -1.0, 1.0, -1.0, 1.0])
                .unwrap();
            let error = out
                .frames
                .iter()
                .zip(&mass.raw)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            assert!(error < 1e-4, "{method:?}: {error}");
        }
    }

    #[test]
    fn guidance_pulls_the_wrists_into_the_box() {
        let mass = PointMass::new();
        // A box that the point mass's wrists leave: its own wrists' box
        // shrunk by 10 cm on the x axis.
        let frames: Vec<[f32; 123]> = mass
            .raw
            .chunks(123)
            .map(|f| f.try_into().unwrap())
            .collect();
        let w = wrists_m(&frames);
        let (lo, hi) = w
            .chunks(3)
            .fold((f64::MAX, f64::MIN), |(l, h), p| (l.min(p[0]), h.max(p[0])));
        let arm = gestadapt_dataset::skeleton::ARM_LENGTH_M;
        let workspace = [(lo + 0.1) / arm, (hi - 0.1) / arm, -2.0, 2.0, -2.0, 2.0];
        let free = violation(&mass.raw, &workspace);
        assert!(free > 5.0, "{free}");
        for method in methods() {
            let guided = |g: f64| {
                let settings = Settings {
                    method,
                    guidance: g,
                    ..Settings::paper(500)
                };
                mass.run(&settings, workspace)
            };
            let g0 = violation(&guided(0.0).unwrap().frames, &workspace);
            let out = guided(96.0).unwrap();
            let g96 = violation(&out.frames, &workspace);
            assert!(out.last_guided_violation.unwrap() > 0.0);
            assert!((g0 - free).abs() < 1e-2, "{method:?}: {g0} vs {free}");
            assert!(g96 < g0, "{method:?}: G = 96 gives {g96} cm, G = 0 {g0} cm");
            // A huge G throws the output far out of the data's range.
            let diverged = guided(1e7).unwrap_err();
            assert!(diverged.reason.contains("beyond"), "{diverged:?}");
        }
    }

    #[test]
    fn ddim_visits_evenly_spaced_steps_from_k_down_to_1() {
        let settings = Settings {
            method: Method::Ddim { steps: 10 },
            ..Settings::paper(500)
        };
        let ks = settings.schedule(500);
        assert_eq!(ks, vec![500, 445, 389, 334, 278, 223, 167, 112, 56, 1]);
        let all = Settings::paper(500).schedule(500);
        assert_eq!((all.len(), all[0], all[499]), (500, 500, 1));
        // More steps than K collapse to every step once.
        let many = Settings {
            method: Method::Ddim { steps: 900 },
            ..Settings::paper(500)
        };
        assert_eq!(many.schedule(500).len(), 500);
    }

    #[test]
    fn out_of_range_names_the_problem() {
        assert_eq!(out_of_range(&[0.5f32, -1.0], 4.0), None);
        assert!(out_of_range(&[0.5f32, -4.5], 4.0)
            .unwrap()
            .contains("4.500"));
        assert!(out_of_range(&[f32::NAN], 4.0)
            .unwrap()
            .contains("non-finite"));
    }
}
