//! The crate's seeded generators, pure functions of a seed (no time, no
//! threads): SplitMix64, which drives the synthesiser and expands seeds,
//! and xoshiro256++ ([`Rng`]) for training and sampling, with uniform and
//! normal draws and a state that a checkpoint stores as four integers.
//!
//! Ours rather than candle's for the model: candle's CPU generator cannot
//! be seeded (`Device::Cpu.set_seed` fails) and its state cannot be saved,
//! and a resumed run must draw the same numbers as an uninterrupted one.

use serde::{Deserialize, Serialize};

/// SplitMix64 (Steele, Lea and Flood): one word of state.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// The synthesiser's seeding: the state starts at `seed` XOR the
    /// golden-ratio increment.
    pub fn new(seed: u64) -> SplitMix64 {
        SplitMix64(seed ^ GOLDEN)
    }

    /// The generator whose state is `state` as given.
    pub fn from_state(state: u64) -> SplitMix64 {
        SplitMix64(state)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(GOLDEN);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }
}

const GOLDEN: u64 = 0x9E37_79B9_7F4A_7C15;

/// xoshiro256++ (Blackman and Vigna); the whole state is the four words.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose state is `seed` expanded by SplitMix64, so nearby
    /// seeds give unrelated streams.
    pub fn new(seed: u64) -> Rng {
        let mut expand = SplitMix64::from_state(seed);
        Rng {
            s: std::array::from_fn(|_| expand.next_u64()),
        }
    }

    /// A generator for a named sub-stream of `self`'s seed (e.g. the
    /// parameter initialisation apart from the batch noise), leaving `self`
    /// untouched.
    pub fn fork(&self, stream: u64) -> Rng {
        Rng::new(self.s[0] ^ stream.wrapping_mul(0xd134_2543_de82_ef95))
    }

    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform integer in [0, n) without modulo bias (Lemire's method).
    pub fn below(&mut self, n: u64) -> u64 {
        assert!(n > 0, "below(0)");
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            let low = m as u64;
            if low >= n.wrapping_neg() % n {
                return (m >> 64) as u64;
            }
        }
    }

    /// `n` standard normal draws (Box–Muller, both values of each pair used;
    /// an odd `n` discards the last one, so no state hides between calls).
    pub fn normals(&mut self, n: usize) -> Vec<f32> {
        let mut out = Vec::with_capacity(n + 1);
        while out.len() < n {
            // 1 − u is in (0, 1], so the logarithm is finite.
            let u1 = 1.0 - self.uniform();
            let u2 = self.uniform();
            let r = (-2.0 * u1.ln()).sqrt();
            let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
            out.push((r * c) as f32);
            out.push((r * s) as f32);
        }
        out.truncate(n);
        out
    }

    /// A uniformly random permutation of 0..n (Fisher–Yates).
    pub fn permutation(&mut self, n: usize) -> Vec<usize> {
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = self.below(i as u64 + 1) as usize;
            order.swap(i, j);
        }
        order
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// xoshiro256++ from state [1, 2, 3, 4], as the published algorithm
    /// (`xoshiro256plusplus.c`) gives it, computed apart in Python.
    #[test]
    fn matches_the_reference_generator() {
        let mut rng = Rng { s: [1, 2, 3, 4] };
        let first: Vec<u64> = (0..4).map(|_| rng.next_u64()).collect();
        assert_eq!(
            first,
            [41943041, 58720359, 3588806011781223, 3591011842654386]
        );
    }

    #[test]
    fn normals_have_unit_moments_and_the_state_round_trips() {
        let mut rng = Rng::new(7);
        let x = rng.normals(200_001);
        let n = x.len() as f64;
        let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
        // Standard errors: 1/√n = 0.0022 for the mean, √(2/n) = 0.0032 for the variance.
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.015, "variance {var}");

        let saved = serde_json::to_string(&rng).unwrap();
        let mut restored: Rng = serde_json::from_str(&saved).unwrap();
        assert_eq!(rng.normals(5), restored.normals(5));
    }

    #[test]
    fn below_and_permutation_are_uniform_enough() {
        let mut rng = Rng::new(3);
        let mut counts = [0u32; 6];
        for _ in 0..60_000 {
            counts[rng.below(6) as usize] += 1;
        }
        // Expected 10,000 each, standard deviation ≈ 91.
        assert!(
            counts.iter().all(|&c| (9_600..10_400).contains(&c)),
            "{counts:?}"
        );
        let mut p = rng.permutation(50);
        p.sort_unstable();
        assert_eq!(p, (0..50).collect::<Vec<_>>());
        assert_ne!(Rng::new(1).permutation(20), Rng::new(2).permutation(20));
        assert_ne!(
            Rng::new(1).fork(1).next_u64(),
            Rng::new(1).fork(2).next_u64()
        );
    }
}
