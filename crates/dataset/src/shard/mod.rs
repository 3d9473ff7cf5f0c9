//! The data contract between the build and every consumer of the shards:
//! the window's shape, the speech a window hears, the column names, the
//! thresholds windows are cut under ([`config`]), `build.json` ([`manifest`]),
//! and the shard schema with its one writer ([`writer`]) and its one
//! streaming reader ([`reader`]). Nothing here depends on how the build
//! works: `build` produces into this module, and every consumer reads
//! through it.
//!
//! A window is `HISTORY` observed frames and `TARGET` generated ones at
//! 15 Hz (`STORED` in all), with the 16 kHz audio of those frames. Training,
//! FGD and evaluation read windows through [`reader`], sampling cuts its
//! audio with [`audio_slice`] as the build does, and the statistics read the
//! columns [`column`] names, so the build and its consumers cannot drift
//! apart.

pub mod config;
pub mod manifest;
pub mod reader;
pub mod writer;

pub use reader::{Entry, Position, Reader, ReaderError, RowId, Split};
pub use writer::{ShardError, SCHEMA_VERSION};

use crate::features::FEATURE_DIM;

/// The shard's column names (`schemas/shard.json`), spelled once for the
/// writer, the reader and the statistics.
pub mod column {
    pub const CORPUS: &str = "corpus";
    pub const RECORDING: &str = "recording";
    pub const SPEAKER: &str = "speaker";
    pub const SPLIT: &str = "split";
    pub const START_FRAME: &str = "start_frame";
    /// `STORED`·123 f32, frame-major.
    pub const MOTION: &str = "motion";
    /// `STORED`·6 f32: left then right wrist, normalised units.
    pub const WRISTS: &str = "wrists";
    pub const ENVELOPE: &str = "envelope";
    pub const BODY_ENVELOPE: &str = "body_envelope";
    /// `AUDIO_SAMPLES` int16 at 16 kHz.
    pub const AUDIO: &str = "audio";
}

/// Observed frames before the target.
pub const HISTORY: usize = 4;
/// Frames the model generates.
pub const TARGET: usize = 30;
/// Frames after the target that only test the envelope's stability.
pub const EXTENSION: usize = 4;
/// Frames a window stores: history and target.
pub const STORED: usize = HISTORY + TARGET;
/// Frames a candidate needs.
pub const SPAN: usize = STORED + EXTENSION;
/// Audio samples of a window: its 34 frames at 16 kHz, 34·16000/15 rounded down.
pub const AUDIO_SAMPLES: usize = STORED * crate::audio::DATASET_RATE_HZ as usize / 15;
/// Uncompressed bytes of one window's arrays (motion, wrists, envelopes,
/// audio, start frame), for sizing shards.
pub const WINDOW_BYTES: usize =
    STORED * FEATURE_DIM * 4 + STORED * 6 * 4 + 2 * 6 * 4 + AUDIO_SAMPLES * 2 + 4;

/// The first 16 kHz sample heard by a window whose first (history) frame is
/// `first_frame`: ⌊first_frame·16000/15⌋. The window hears `AUDIO_SAMPLES`
/// samples from there on.
pub fn audio_start(first_frame: i64) -> i64 {
    (first_frame * crate::audio::DATASET_RATE_HZ as i64).div_euclid(15)
}

/// The `AUDIO_SAMPLES` samples heard by a window whose first (history) frame
/// is `first_frame` of a recording whose audio is `audio_16k` (16 kHz): from
/// sample [`audio_start`] on, int16, zero outside the track. The build cuts
/// only windows inside the track; sampling's first window starts before it
/// (a negative `first_frame`).
pub fn audio_slice(audio_16k: &[f32], first_frame: i64) -> Vec<i16> {
    let first = audio_start(first_frame);
    let mut slice = vec![0.0f32; AUDIO_SAMPLES];
    // Zeros before the track (a negative `first`), then the track, then zeros.
    let skip = usize::try_from(-first).unwrap_or(0).min(AUDIO_SAMPLES);
    let from = usize::try_from(first).unwrap_or(0);
    if from < audio_16k.len() {
        let n = (AUDIO_SAMPLES - skip).min(audio_16k.len() - from);
        slice[skip..skip + n].copy_from_slice(&audio_16k[from..from + n]);
    }
    gestadapt_formats::wav::to_i16(&slice)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn audio_slice_before_and_inside_the_track() {
        let audio: Vec<f32> = (0..100_000).map(|i| (i % 1000) as f32 / 2000.0).collect();
        // Sampling's first window starts 4 history frames before the track:
        // it hears from floor(−4·16000/15) = −4267, so 4267 zeros first.
        let before = audio_slice(&audio, -4);
        assert_eq!(before.len(), AUDIO_SAMPLES);
        assert!(before[..4267].iter().all(|&s| s == 0));
        assert_eq!(before[4267], 0);
        assert_eq!(before[4268], gestadapt_formats::wav::to_i16(&[audio[1]])[0]);
        // Frame 40 starts at sample 40·16000/15 = 42,666.67, rounded down.
        let inside = audio_slice(&audio, 40);
        assert_eq!(
            inside,
            gestadapt_formats::wav::to_i16(&audio[42_666..42_666 + AUDIO_SAMPLES])
        );
    }

    #[test]
    fn a_click_lands_at_its_sample_of_each_window() {
        // A click at 3.0 s (sample 48,000); a window starting at frame 40
        // begins at sample floor(40·16000/15) = 42,666.
        let mut audio = vec![0.0f32; 100_000];
        audio[48_000] = 0.5;
        let slice = audio_slice(&audio, 40);
        assert_eq!(slice.len(), AUDIO_SAMPLES);
        let loudest = (0..slice.len()).max_by_key(|&i| slice[i].abs()).unwrap();
        assert_eq!((loudest, slice[loudest]), (48_000 - 42_666, 16_384));
        // Past the end: zero padding.
        let tail = audio_slice(&audio, 80);
        assert!(tail[100_000 - 85_333..].iter().all(|&s| s == 0));
        assert_eq!(audio_slice(&audio, 1000), vec![0; AUDIO_SAMPLES]);
    }
}
