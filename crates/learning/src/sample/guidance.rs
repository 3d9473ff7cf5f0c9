//! The analytic workspace guidance of paper §IV-C: the wrists of a clean
//! motion estimate through the canonical-length decoder, the cost
//! C_W = mean v² + (max v)², and its exact gradient.
//!
//! The decoder is written out by hand rather than through candle's
//! autograd: a wrist is spine3 (the origin) plus four bones, each its
//! canonical length times the unit of the frame's direction for it
//! (`features::bone_directions` normalises the same way), so the gradient
//! is a sum of four projections (I − uuᵀ)/‖d‖. Positions and the cost are
//! in arm lengths (0.69 m), the unit of the box; the gradient is with
//! respect to the raw (denormalised) frames, and the sampler turns it into
//! one with respect to its normalised state.

use crate::model::config::Representation;
use crate::model::data::Normaliser;
use gestadapt_dataset::features::BODY_BONES;
use gestadapt_dataset::skeleton::{
    ARM_LENGTH_M, CANONICAL_LENGTH_M, LEFT_ELBOW, LEFT_SHOULDER, LEFT_WRIST, NECK, RIGHT_ELBOW,
    RIGHT_SHOULDER, RIGHT_WRIST,
};

/// The bones from spine3 to each wrist, by the joint they end at.
const CHAINS: [[usize; 4]; 2] = [
    [NECK, LEFT_SHOULDER, LEFT_ELBOW, LEFT_WRIST],
    [NECK, RIGHT_SHOULDER, RIGHT_ELBOW, RIGHT_WRIST],
];

/// Wrist positions from a frame of the model's representation.
#[derive(Clone, Debug)]
pub struct WristDecoder {
    dim: usize,
    /// Per wrist, per bone: (offset of its direction in a frame, length in
    /// arm lengths).
    chains: [[(usize, f64); 4]; 2],
}

/// Unit of a direction and its norm; a zero direction stays zero, as in the
/// decoder.
fn unit(d: [f64; 3]) -> Option<([f64; 3], f64)> {
    let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    (norm > 1e-6 && norm.is_finite()).then(|| (d.map(|v| v / norm), norm))
}

impl WristDecoder {
    pub fn new(representation: Representation) -> WristDecoder {
        let offset = |joint: usize| match representation {
            Representation::Factorised => {
                3 * BODY_BONES
                    .iter()
                    .position(|&b| b == joint)
                    .expect("arm bones are body bones")
            }
            // The 37 bones in joint order: the bone ending at joint j first
            // at 3(j − 1).
            Representation::Holistic => 3 * (joint - 1),
        };
        WristDecoder {
            dim: representation.dim(),
            chains: CHAINS.map(|chain| {
                chain.map(|joint| (offset(joint), CANONICAL_LENGTH_M[joint] / ARM_LENGTH_M))
            }),
        }
    }

    /// Frame width.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Left and right wrist (xyz each) of one frame, arm lengths.
    pub fn wrists(&self, frame: &[f64]) -> [f64; 6] {
        let mut out = [0.0; 6];
        for (side, chain) in self.chains.iter().enumerate() {
            for &(offset, length) in chain {
                if let Some((u, _)) = unit([frame[offset], frame[offset + 1], frame[offset + 2]]) {
                    for a in 0..3 {
                        out[3 * side + a] += length * u[a];
                    }
                }
            }
        }
        out
    }

    /// Adds the frame gradient of a cost whose gradient with respect to the
    /// wrists is `upstream` (arm lengths) to `gradient`.
    pub fn backward(&self, frame: &[f64], upstream: &[f64; 6], gradient: &mut [f64]) {
        for (side, chain) in self.chains.iter().enumerate() {
            let g = &upstream[3 * side..3 * side + 3];
            for &(offset, length) in chain {
                let d = [frame[offset], frame[offset + 1], frame[offset + 2]];
                let Some((u, norm)) = unit(d) else { continue };
                let along = u[0] * g[0] + u[1] * g[1] + u[2] * g[2];
                for a in 0..3 {
                    gradient[offset + a] += length * (g[a] - u[a] * along) / norm;
                }
            }
        }
    }
}

/// The guidance cost of a window's target frames and its gradient (after
/// [`at_state`], with respect to the normalised state).
#[derive(Clone, Debug, PartialEq)]
pub struct Cost {
    /// C_W, arm lengths².
    pub value: f64,
    /// The largest per-axis violation max v, arm lengths.
    pub max_violation: f64,
    /// ∂C_W/∂frames, the frames' shape.
    pub gradient: Vec<f64>,
}

/// C_W = (1/6T) Σ v²_{t,s,a} + (max v)² over the T frames of `frames`
/// (T × dim, raw), with v = max(l − w, w − u, 0) per frame, wrist and axis;
/// `workspace` = (lx, ux, ly, uy, lz, uz) in arm lengths. The max term's
/// gradient goes to its first maximiser (a subgradient where several tie).
pub fn cost(decoder: &WristDecoder, frames: &[f64], workspace: &[f64; 6]) -> Cost {
    let dim = decoder.dim();
    let t = frames.len() / dim;
    let wrists: Vec<[f64; 6]> = frames
        .chunks_exact(dim)
        .map(|f| decoder.wrists(f))
        .collect();
    // Signed violation: −v below the lower bound, +v above the upper.
    let signed: Vec<[f64; 6]> = wrists
        .iter()
        .map(|w| {
            std::array::from_fn(|i| {
                let a = i % 3;
                let (l, u) = (workspace[2 * a], workspace[2 * a + 1]);
                if w[i] < l {
                    w[i] - l
                } else if w[i] > u {
                    w[i] - u
                } else {
                    0.0
                }
            })
        })
        .collect();
    let n = (6 * t) as f64;
    let mut value = 0.0;
    let mut largest = (0.0, None);
    for (frame, s) in signed.iter().enumerate() {
        for (i, v) in s.iter().enumerate() {
            value += v * v / n;
            if v.abs() > largest.0 {
                largest = (v.abs(), Some((frame, i)));
            }
        }
    }
    value += largest.0 * largest.0;
    let mut gradient = vec![0.0; frames.len()];
    for (frame, s) in signed.iter().enumerate() {
        let mut upstream = s.map(|v| 2.0 * v / n);
        if let Some((f, i)) = largest.1 {
            if f == frame {
                upstream[i] += 2.0 * s[i];
            }
        }
        if upstream.iter().any(|&g| g != 0.0) {
            let range = frame * dim..(frame + 1) * dim;
            decoder.backward(&frames[range.clone()], &upstream, &mut gradient[range]);
        }
    }
    Cost {
        value,
        max_violation: largest.0,
        gradient,
    }
}

/// The guidance at a state: C_W of the clean estimate
/// x̂₀ = (x_k − √(1−ᾱ_k) ε)/√ᾱ_k of the normalised state `x` (30 × dim)
/// with the detached prediction `eps`, and ∇_{x_k} C_W
/// = std ⊙ ∇_raw C_W / √ᾱ_k (the raw frames being x̂₀ ⊙ std + mean).
pub fn at_state(
    decoder: &WristDecoder,
    normaliser: &Normaliser,
    x: &[f64],
    eps: &[f64],
    alpha_bar: f64,
    workspace: &[f64; 6],
) -> (Vec<f64>, Cost) {
    let dim = decoder.dim();
    let (sa, s1a) = (alpha_bar.sqrt(), (1.0 - alpha_bar).sqrt());
    let raw: Vec<f64> = x
        .iter()
        .zip(eps)
        .enumerate()
        .map(|(i, (x, e))| {
            let d = i % dim;
            (x - s1a * e) / sa * normaliser.std[d] as f64 + normaliser.mean[d] as f64
        })
        .collect();
    let mut cost = cost(decoder, &raw, workspace);
    for (i, g) in cost.gradient.iter_mut().enumerate() {
        *g *= normaliser.std[i % dim] as f64 / sa;
    }
    (raw, cost)
}

/// λ_k = G·√(1 − ᾱ_k) for k ≤ `last_step` (the paper's 250 of 500), else 0.
pub fn weight(guidance: f64, alpha_bar: f64, k: usize, last_step: usize) -> f64 {
    if k <= last_step {
        guidance * (1.0 - alpha_bar).sqrt()
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::data::to_representation;
    use gestadapt_dataset::features::{decode, encode};
    use gestadapt_dataset::rng::Rng;
    use gestadapt_dataset::skeleton::JOINT_COUNT;
    use nalgebra::Vector3;

    /// Random but plausible frames: decoded from encoded random poses, then
    /// perturbed off the unit sphere as a model's output would be.
    fn frames(rng: &mut Rng, count: usize, representation: Representation) -> Vec<f64> {
        let mut out = Vec::new();
        for _ in 0..count {
            let mut joints = [Vector3::zeros(); JOINT_COUNT];
            for j in 1..JOINT_COUNT {
                let parent = gestadapt_dataset::skeleton::PARENTS[j].unwrap();
                let step = Vector3::from_fn(|_, _| rng.uniform() - 0.5) * 0.3;
                joints[j] = joints[parent] + step;
            }
            let features = encode(&joints).unwrap();
            let f32s: Vec<f32> = features.iter().map(|&v| v as f32).collect();
            let frame = to_representation(&f32s, representation);
            out.extend(
                frame
                    .iter()
                    .map(|&v| v as f64 * (0.8 + 0.4 * rng.uniform())),
            );
        }
        out
    }

    #[test]
    fn wrists_match_the_canonical_decoder() {
        let mut rng = Rng::new(3);
        let frame = frames(&mut rng, 1, Representation::Factorised);
        let features: [f64; 123] = frame.clone().try_into().unwrap();
        let joints = decode(&features);
        for representation in [Representation::Factorised, Representation::Holistic] {
            let f32s: Vec<f32> = features.iter().map(|&v| v as f32).collect();
            let frame: Vec<f64> = match representation {
                Representation::Factorised => frame.clone(),
                Representation::Holistic => to_representation(&f32s, representation)
                    .iter()
                    .map(|&v| v as f64)
                    .collect(),
            };
            let wrists = WristDecoder::new(representation).wrists(&frame);
            for (side, joint) in [LEFT_WRIST, RIGHT_WRIST].into_iter().enumerate() {
                for a in 0..3 {
                    let expected = joints[joint][a] / ARM_LENGTH_M;
                    // f32 rounding of the holistic directions.
                    assert!((wrists[3 * side + a] - expected).abs() < 1e-6);
                }
            }
        }
    }

    /// Central differences of C_W against the analytic gradient, in f64:
    /// h = 1e-6 leaves a truncation error ~h² and rounding ~1e-16/h, both
    /// far below the 1e-6 relative tolerance; frames sit away from the kinks
    /// (ties of the max, boundaries) with probability one.
    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = Rng::new(11);
        for representation in [Representation::Factorised, Representation::Holistic] {
            let decoder = WristDecoder::new(representation);
            let x = frames(&mut rng, 5, representation);
            // A box the wrists leave on several sides.
            let workspace = [-0.2, 0.3, -0.6, 0.1, 0.0, 0.4];
            let analytic = cost(&decoder, &x, &workspace);
            assert!(analytic.max_violation > 0.05, "the test box must be left");
            let scale = analytic.gradient.iter().fold(0.0f64, |m, g| m.max(g.abs()));
            let h = 1e-6;
            let mut checked = 0;
            for i in 0..x.len() {
                let (mut plus, mut minus) = (x.clone(), x.clone());
                plus[i] += h;
                minus[i] -= h;
                let numeric = (cost(&decoder, &plus, &workspace).value
                    - cost(&decoder, &minus, &workspace).value)
                    / (2.0 * h);
                let error = (numeric - analytic.gradient[i]).abs();
                assert!(
                    error <= 1e-6 * scale,
                    "{representation:?} dim {i}: numeric {numeric}, analytic {}",
                    analytic.gradient[i]
                );
                checked += (analytic.gradient[i] != 0.0) as usize;
            }
            assert!(checked > 20, "only {checked} non-zero entries checked");
        }
    }

    /// The gradient the sampler adds, through the clean estimate and the
    /// normalisation, against central differences in the state (same
    /// tolerance argument as above).
    #[test]
    fn state_gradient_matches_finite_differences() {
        let mut rng = Rng::new(17);
        let decoder = WristDecoder::new(Representation::Factorised);
        let raw = frames(&mut rng, 4, Representation::Factorised);
        let normaliser = Normaliser {
            mean: (0..123).map(|d| 0.01 * (d % 7) as f32).collect(),
            std: (0..123).map(|d| 0.2 + 0.01 * (d % 11) as f32).collect(),
        };
        let alpha_bar: f64 = 0.43;
        let eps: Vec<f64> = rng.normals(raw.len()).iter().map(|&v| v as f64).collect();
        // The state whose clean estimate is `raw`.
        let x: Vec<f64> = raw
            .iter()
            .zip(&eps)
            .enumerate()
            .map(|(i, (r, e))| {
                let d = i % 123;
                let x0 = (r - normaliser.mean[d] as f64) / normaliser.std[d] as f64;
                alpha_bar.sqrt() * x0 + (1.0 - alpha_bar).sqrt() * e
            })
            .collect();
        let workspace = [-0.1, 0.2, -0.5, 0.0, 0.1, 0.3];
        let value = |x: &[f64]| {
            at_state(&decoder, &normaliser, x, &eps, alpha_bar, &workspace)
                .1
                .value
        };
        let (clean, analytic) = at_state(&decoder, &normaliser, &x, &eps, alpha_bar, &workspace);
        for (a, b) in clean.iter().zip(&raw) {
            assert!((a - b).abs() < 1e-9);
        }
        let scale = analytic.gradient.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        assert!(scale > 0.0);
        let h = 1e-6;
        for i in 0..x.len() {
            let (mut plus, mut minus) = (x.clone(), x.clone());
            plus[i] += h;
            minus[i] -= h;
            let numeric = (value(&plus) - value(&minus)) / (2.0 * h);
            assert!(
                (numeric - analytic.gradient[i]).abs() <= 1e-6 * scale,
                "dim {i}: numeric {numeric}, analytic {}",
                analytic.gradient[i]
            );
        }
    }

    #[test]
    fn cost_is_zero_inside_and_counts_both_terms() {
        let decoder = WristDecoder::new(Representation::Factorised);
        let mut rng = Rng::new(5);
        let x = frames(&mut rng, 3, Representation::Factorised);
        let inside = cost(&decoder, &x, &[-9.0, 9.0, -9.0, 9.0, -9.0, 9.0]);
        assert_eq!(inside.value, 0.0);
        assert!(inside.gradient.iter().all(|&g| g == 0.0));
        // A box that is a point at the origin: v = |w| on every axis.
        let point = cost(&decoder, &x, &[0.0; 6]);
        let w: Vec<f64> = x.chunks(123).flat_map(|f| decoder.wrists(f)).collect();
        let mean = w.iter().map(|v| v * v).sum::<f64>() / w.len() as f64;
        let max = w.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((point.value - (mean + max * max)).abs() < 1e-12);
        assert_eq!(point.max_violation, max);
    }

    #[test]
    fn weight_follows_the_paper() {
        // λ_k = 96·√(1 − ᾱ_k): ᾱ₂₅₀ = 0.280685 gives 81.42 (the notes: 81.4).
        assert!((weight(96.0, 0.280685, 250, 250) - 81.42).abs() < 0.01);
        assert_eq!(weight(96.0, 0.280685, 251, 250), 0.0);
    }
}
