//! A fixed look at the model during training: the same held-out windows,
//! diffusion steps and noise every time, scored per diffusion-step bucket.
//!
//! Per bucket it reports the training objective on those windows and the
//! clean-estimate error, the RMS of x̂₀ − x₀ over the target frames and
//! dimensions in normalised units (1 is the data's own spread: a model that
//! always answers the mean scores about 1). Both come from one forward pass
//! without a graph. The probe draws from its own generator, so probing
//! changes nothing of the run it watches.
//!
//! Buckets cover k ∈ 1..=K in the proportions 10, 50, 150, 300 and 500 of
//! 500; each window is probed at `STEPS_PER_BUCKET` steps evenly spread
//! inside each bucket.

use candle_core::{DType, Tensor};
use serde::Serialize;

use crate::model::config::Config;
use crate::model::data::{to_representation, Batch, Normaliser};
use crate::model::diffusion::Schedule;
use crate::model::network::{Denoiser, Inputs};
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::reader::{RowId, Split, Window};
use gestadapt_dataset::shard::TARGET;

/// Upper ends of the buckets, as steps of a 500-step schedule.
const BUCKET_ENDS_OF_500: [usize; 5] = [10, 50, 150, 300, 500];

/// Steps probed inside each bucket, per window.
const STEPS_PER_BUCKET: usize = 4;

/// Held-out windows probed (at most).
pub const PROBE_WINDOWS: usize = 8;

/// One bucket's figures.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BucketScore {
    /// First and last step of the bucket.
    pub k: [usize; 2],
    /// The training objective (mean square, normalised units).
    pub loss: f64,
    /// RMS of x̂₀ − x₀ (normalised units).
    pub x0_rms: f64,
}

/// The windows, steps and noise of a probe.
pub struct Probe {
    batch: Batch,
    /// x₀ of each window, repeated per probed step.
    steps: Vec<usize>,
    noise: Vec<f32>,
    /// (first, last) step of each bucket.
    buckets: Vec<[usize; 2]>,
    /// Which split the windows came from.
    pub split: String,
}

/// The bucket bounds of a K-step schedule.
pub fn buckets(steps: usize) -> Vec<[usize; 2]> {
    let mut out = Vec::new();
    let mut first = 1;
    for end in BUCKET_ENDS_OF_500 {
        if first > steps {
            break;
        }
        let last = (end * steps).div_ceil(500).max(first).min(steps);
        out.push([first, last]);
        first = last + 1;
    }
    out
}

impl Probe {
    /// Up to [`PROBE_WINDOWS`] windows spread over `split`'s, each probed
    /// at every bucket's steps with noise from `seed`.
    pub fn new(
        windows: Vec<Window>,
        split: &str,
        config: &Config,
        normaliser: &Normaliser,
        seed: u64,
    ) -> Probe {
        let representation = config.model.representation;
        let buckets = buckets(config.diffusion.steps);
        let mut batch = Batch::new(representation.dim());
        let mut steps = Vec::new();
        for window in &windows {
            let mut frames = to_representation(&window.motion, representation);
            normaliser.normalise(&mut frames);
            for &[first, last] in &buckets {
                for i in 0..STEPS_PER_BUCKET {
                    // Evenly inside the bucket, both ends included.
                    let span = (last - first) as f64;
                    let k =
                        first + (span * i as f64 / (STEPS_PER_BUCKET - 1) as f64).round() as usize;
                    batch.push(&frames, &window.audio, &window.envelope);
                    steps.push(k);
                }
            }
        }
        let noise = Rng::new(seed).normals(batch.size * TARGET * batch.dim);
        Probe {
            batch,
            steps,
            noise,
            buckets,
            split: split.to_string(),
        }
    }

    /// Windows probed.
    pub fn windows(&self) -> usize {
        self.batch.size / (self.buckets.len() * STEPS_PER_BUCKET).max(1)
    }

    /// The model's figures per bucket.
    pub fn score(
        &self,
        model: &Denoiser,
        schedule: &Schedule,
    ) -> candle_core::Result<Vec<BucketScore>> {
        let prediction = schedule.prediction;
        if self.batch.size == 0 {
            return Ok(Vec::new());
        }
        let device = crate::model::device();
        let [history, audio, workspace] = self.batch.conditions(DType::F32, &device)?;
        let noisy = schedule.noised(&self.batch.target, &self.noise, &self.steps);
        let shape = (self.batch.size, TARGET, self.batch.dim);
        let noisy_t = Tensor::from_slice(&noisy, shape, &device)?;
        let out = model
            .forward(&Inputs {
                noisy: &noisy_t,
                history: &history,
                audio: &audio,
                workspace: &workspace,
                steps: &self.steps,
            })?
            .detach()
            .flatten_all()?
            .to_vec1::<f32>()?;
        let per = TARGET * self.batch.dim;
        let mut sums = vec![(0.0f64, 0.0f64, 0usize); self.buckets.len()];
        for (w, &k) in self.steps.iter().enumerate() {
            let range = w * per..(w + 1) * per;
            let x0 = &self.batch.target[range.clone()];
            let eps = &self.noise[range.clone()];
            let xk = &noisy[range.clone()];
            let pred = &out[range];
            let b = self
                .buckets
                .iter()
                .position(|&[first, last]| (first..=last).contains(&k))
                .expect("every probed step is in a bucket");
            let a = schedule.alpha_bar(k);
            for i in 0..per {
                let target = prediction.target(x0[i], eps[i], a) as f64;
                let clean = prediction.clean(pred[i] as f64, xk[i] as f64, a);
                sums[b].0 += (pred[i] as f64 - target).powi(2);
                sums[b].1 += (clean - x0[i] as f64).powi(2);
            }
            sums[b].2 += per;
        }
        Ok(self
            .buckets
            .iter()
            .zip(sums)
            .map(|(&k, (loss, x0, n))| BucketScore {
                k,
                loss: loss / n.max(1) as f64,
                x0_rms: (x0 / n.max(1) as f64).sqrt(),
            })
            .collect())
    }
}

/// Up to [`PROBE_WINDOWS`] windows evenly spread over `split`, in file
/// order.
pub fn spread_windows(
    split: &Split,
) -> Result<Vec<Window>, gestadapt_dataset::shard::reader::ReaderError> {
    let n = split.entries.len();
    let take = n.min(PROBE_WINDOWS);
    let ids: Vec<RowId> = (0..take).map(|i| split.entries[i * n / take].id).collect();
    split.read(&ids)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_tile_the_schedule() {
        assert_eq!(
            buckets(500),
            vec![[1, 10], [11, 50], [51, 150], [151, 300], [301, 500]]
        );
        assert_eq!(
            buckets(100),
            vec![[1, 2], [3, 10], [11, 30], [31, 60], [61, 100]]
        );
        // Short schedules merge buckets rather than leave gaps.
        let few = buckets(4);
        assert_eq!(few.first().unwrap()[0], 1);
        assert_eq!(few.last().unwrap()[1], 4);
        for pair in few.windows(2) {
            assert_eq!(pair[0][1] + 1, pair[1][0]);
        }
    }
}
