//! What to synthesise.

/// What to synthesise.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthConfig {
    /// Seed of every random choice; default 0.
    pub seed: u64,
    /// Total minutes of motion across the BVH corpora, mirrors and the
    /// corrupt file not counted; default 2.0 (five takes of 24 s), small so
    /// tests stay fast.
    pub minutes: f64,
}

impl Default for SynthConfig {
    fn default() -> Self {
        SynthConfig {
            seed: 0,
            minutes: 2.0,
        }
    }
}
