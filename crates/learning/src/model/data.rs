//! What the model eats and gives back: a window's frames in the model's
//! representation, the per-dimension normalisation stored with every
//! checkpoint, and batches of windows as tensors.

use candle_core::{DType, Device, Result, Tensor};
use nalgebra::Vector3;

use super::config::Representation;
use gestadapt_dataset::features::{bone_directions, FEATURE_DIM};
use gestadapt_dataset::shard::{AUDIO_SAMPLES, HISTORY, STORED};

/// `motion` (frames × 123, frame-major) in `representation`: the features
/// themselves, or the 111-D world-frame bone directions of the holistic
/// ablation (the 37 bones in unified-joint order, from
/// [`bone_directions`]).
pub fn to_representation(motion: &[f32], representation: Representation) -> Vec<f32> {
    match representation {
        Representation::Factorised => motion.to_vec(),
        Representation::Holistic => motion
            .chunks(FEATURE_DIM)
            .flat_map(|frame| {
                let mut f = [0f64; FEATURE_DIM];
                for (a, b) in f.iter_mut().zip(frame) {
                    *a = *b as f64;
                }
                let directions: Vec<Vector3<f64>> = bone_directions(&f)[1..].to_vec();
                directions
                    .into_iter()
                    .flat_map(|d| [d.x as f32, d.y as f32, d.z as f32])
                    .collect::<Vec<_>>()
            })
            .collect(),
    }
}

/// Per-dimension mean and standard deviation over training frames.
#[derive(Clone, Debug, PartialEq)]
pub struct Normaliser {
    pub mean: Vec<f32>,
    pub std: Vec<f32>,
}

/// Running sums for a [`Normaliser`], in f64.
#[derive(Clone, Debug)]
pub struct Moments {
    count: u64,
    sum: Vec<f64>,
    squares: Vec<f64>,
}

impl Moments {
    pub fn new(dim: usize) -> Moments {
        Moments {
            count: 0,
            sum: vec![0.0; dim],
            squares: vec![0.0; dim],
        }
    }

    /// Adds frames (frames × dim, frame-major).
    pub fn add(&mut self, frames: &[f32]) {
        for frame in frames.chunks(self.sum.len()) {
            for ((s, q), &v) in self.sum.iter_mut().zip(&mut self.squares).zip(frame) {
                *s += v as f64;
                *q += (v as f64) * (v as f64);
            }
            self.count += 1;
        }
    }

    pub fn frames(&self) -> u64 {
        self.count
    }

    /// The normaliser, each standard deviation raised to at least `min_std`.
    pub fn normaliser(&self, min_std: f64) -> Normaliser {
        let n = self.count.max(1) as f64;
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let std = self
            .squares
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n - m * m).max(0.0).sqrt().max(min_std)) as f32)
            .collect();
        Normaliser {
            mean: mean.into_iter().map(|m| m as f32).collect(),
            std,
        }
    }
}

impl Normaliser {
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// (x − mean) / std, in place, frame by frame.
    pub fn normalise(&self, frames: &mut [f32]) {
        for frame in frames.chunks_mut(self.dim()) {
            for ((v, m), s) in frame.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }

    /// x · std + mean, in place.
    pub fn denormalise(&self, frames: &mut [f32]) {
        for frame in frames.chunks_mut(self.dim()) {
            for ((v, m), s) in frame.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }
}

/// B windows ready for the model, normalised, on the host.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    pub size: usize,
    /// Per-frame width (the representation's).
    pub dim: usize,
    /// B × 4 × dim.
    pub history: Vec<f32>,
    /// B × 30 × dim.
    pub target: Vec<f32>,
    /// B × 36266, in [−1, 1).
    pub audio: Vec<f32>,
    /// B × 6, arm lengths.
    pub workspace: Vec<f32>,
}

impl Batch {
    pub fn new(dim: usize) -> Batch {
        Batch {
            dim,
            ..Batch::default()
        }
    }

    /// Appends a window: `frames` (34 × dim, already in the representation
    /// and normalised), int16 audio and the six envelope bounds.
    pub fn push(&mut self, frames: &[f32], audio: &[i16], workspace: &[f32; 6]) {
        assert_eq!(frames.len(), STORED * self.dim);
        assert_eq!(audio.len(), AUDIO_SAMPLES);
        let (history, target) = frames.split_at(HISTORY * self.dim);
        self.history.extend_from_slice(history);
        self.target.extend_from_slice(target);
        self.audio.extend(audio.iter().map(|&s| s as f32 / 32768.0));
        self.workspace.extend_from_slice(workspace);
        self.size += 1;
    }

    /// The conditioning as tensors: history, audio and workspace (the
    /// target is noised on the host first).
    pub fn conditions(&self, dtype: DType, device: &Device) -> Result<[Tensor; 3]> {
        let t = |v: &[f32], shape: &[usize]| Tensor::from_slice(v, shape, device)?.to_dtype(dtype);
        Ok([
            t(&self.history, &[self.size, HISTORY, self.dim])?,
            t(&self.audio, &[self.size, AUDIO_SAMPLES])?,
            t(&self.workspace, &[self.size, 6])?,
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_dataset::features::{decode, encode};
    use gestadapt_dataset::skeleton::{JOINT_COUNT, PARENTS};

    /// A pose: joints spread on a curve, so every bone has a direction.
    fn features() -> [f64; FEATURE_DIM] {
        let mut joints = [Vector3::zeros(); JOINT_COUNT];
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let a = j as f64 * 0.7;
            joints[j] = joints[p] + Vector3::new(a.sin(), a.cos() - 0.3, (2.0 * a).sin()) * 0.05;
        }
        encode(&joints).unwrap()
    }

    #[test]
    fn holistic_frames_are_the_decoded_bone_directions() {
        let f = features();
        let frame: Vec<f32> = f.iter().map(|&v| v as f32).collect();
        let holistic = to_representation(&frame, Representation::Holistic);
        assert_eq!(holistic.len(), 111);
        let joints = decode(&f);
        for j in 1..JOINT_COUNT {
            let d = (joints[j] - joints[PARENTS[j].unwrap()]).normalize();
            for axis in 0..3 {
                let got = holistic[3 * (j - 1) + axis] as f64;
                // f32 storage of the features: ~1e-7 per component.
                assert!(
                    (got - d[axis]).abs() < 1e-5,
                    "bone {j} axis {axis}: {got} vs {}",
                    d[axis]
                );
            }
        }
        assert_eq!(to_representation(&frame, Representation::Factorised), frame);
    }

    #[test]
    fn normalisation_inverts_and_has_the_sample_moments() {
        let mut moments = Moments::new(2);
        let frames = [1.0, 5.0, 3.0, 5.0, 5.0, 5.0];
        moments.add(&frames);
        let n = moments.normaliser(0.01);
        assert_eq!(moments.frames(), 3);
        assert_eq!(n.mean, [3.0, 5.0]);
        // Population std of [1, 3, 5] is √(8/3); the constant column is floored.
        assert!((n.std[0] - (8f32 / 3.0).sqrt()).abs() < 1e-6);
        assert_eq!(n.std[1], 0.01);
        let mut x = frames;
        n.normalise(&mut x);
        assert!((x[0] + 1.2247449).abs() < 1e-6 && x[1] == 0.0);
        n.denormalise(&mut x);
        for (a, b) in x.iter().zip(frames) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
