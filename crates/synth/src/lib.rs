//! Synthetic corpora in the native release layouts, for the demo and tests.
//!
//! [`synthesise_bvh_corpora`] writes small BEAT, Trinity (GENEA 2020) and
//! ZEGGS corpora: BVH motion with each corpus's real joint names, hierarchy
//! and channel order (offsets invented, see [`bvh`]) driven by a speech plan
//! ([`gesture`]), and WAV audio of the same plan beside it. Everything is a
//! pure function of [`SynthConfig`]: the same seed gives byte-identical files.
//!
//! Layout under `out` (durations for the default 2 minutes):
//!
//! ```text
//! beat/beat_english_v0.2.1/1/1_wayne_0_1_1.{bvh,wav}    120 fps; 16 kHz mono PCM16 + LIST chunk
//! beat/beat_english_v0.2.1/2/2_scott_0_2_2.{bvh,wav}    120 fps, `Frames: N.0`; 16 kHz mono float32
//! beat/beat_english_v0.2.1/2/2_scott_0_3_3.{bvh,wav}    CORRUPT: BVH cut inside a data line
//! trinity/GENEA_Challenge_2020_data_release/Training_data/Motion/Recording_00N.bvh   60 fps, `End site`
//! trinity/GENEA_Challenge_2020_data_release/Training_data/Audio/Recording_00N.wav    48 kHz stereo PCM16
//! zeggs/clean/001_Neutral_0_x_1_0.{bvh,wav}             60 fps; 44.1 kHz mono PCM16 + LIST chunk
//! zeggs/clean/001_Neutral_0_mirror_x_1_0.{bvh,wav}      left-right mirrored motion, same audio
//! zeggs/info.csv                                        the take table (`validation` FALSE)
//! ```
//!
//! Where `_mirror` sits in a ZEGGS name is not documented (§6.1); before
//! the `_x_1_0` stretch suffix is a guess. The BEAT header has the real
//! 431-line shape (`MOTION` on line 429), since the joint and End Site
//! counts are the real ones.
//!
//! File-format quirks follow what real files show, per corpus: Trinity's
//! `End site` (issue 17), BEAT's tab indentation and `Frames: N.0`
//! (beat2smpl README), BEAT2's `<U9`/`<U7` string members ([`smplx`]).
//! They change the bytes, never the decoded motion.
//!
//! The real Trinity audio rate is not documented by its release: 48 kHz stereo is a choice here, so that readers exercise resampling
//! and mixdown. ZEGGS's native rate is not verified either (§6.3).

pub mod bvh;
mod bvh_corpora;
mod config;
mod error;
pub mod gesture;
mod output;
mod report;
pub mod smplx;

pub use bvh_corpora::synthesise_bvh_corpora;
pub use config::SynthConfig;
pub use error::SynthError;
pub use report::{CorruptFile, SynthCorpus, SynthReport, SynthTake};
pub use smplx::synthesise_smplx_corpora;
