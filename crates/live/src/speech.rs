//! The speech as it arrives: a growing 16 kHz buffer shared between the
//! thread that reads it and the one that generates windows from it, and
//! the readers that fill it (a whole track at once, a track paced at real
//! time, raw PCM16 from a stream).

use std::io::Read;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use gestadapt_dataset::audio::DATASET_RATE_HZ;
use gestadapt_dataset::shard::AUDIO_SAMPLES;

/// Speech known so far, and whether more will come.
pub struct Speech {
    state: Mutex<State>,
    arrived: Condvar,
    /// When reading began: the origin of every time the run reports.
    pub started: Instant,
}

#[derive(Default)]
struct State {
    /// The samples from `dropped` on: those before it no window will hear
    /// again (so a long stream holds a few seconds, not all of itself).
    samples: Vec<f32>,
    dropped: usize,
    ended: bool,
    error: Option<String>,
    cancelled: bool,
}

/// What a wait for speech found.
#[derive(Debug, Clone, PartialEq)]
pub struct Known {
    /// The window's 36,266 samples (zero past what is known), int16.
    pub slice: Vec<i16>,
    /// Samples known when the wait ended.
    pub samples: usize,
    /// No more will come: `samples` is the whole track.
    pub ended: bool,
}

/// Why waiting for speech stopped without it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpeechError {
    /// The reader failed (named in the message).
    #[error("{0}")]
    Read(String),
    /// The run stopped waiting.
    #[error("cancelled")]
    Cancelled,
}

impl Speech {
    pub fn new() -> Arc<Speech> {
        Arc::new(Speech {
            state: Mutex::new(State::default()),
            arrived: Condvar::new(),
            started: Instant::now(),
        })
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        // A reader that panicked leaves samples that are still samples.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Appends samples in [−1, 1].
    pub fn push(&self, samples: &[f32]) {
        self.state().samples.extend_from_slice(samples);
        self.arrived.notify_all();
    }

    /// No more samples will come.
    pub fn end(&self) {
        self.state().ended = true;
        self.arrived.notify_all();
    }

    /// The reader failed: waits return `message`.
    pub fn fail(&self, message: String) {
        self.state().error = Some(message);
        self.arrived.notify_all();
    }

    /// Stops every wait (the run is over).
    pub fn cancel(&self) {
        self.state().cancelled = true;
        self.arrived.notify_all();
    }

    /// Whether the run stopped waiting.
    pub fn cancelled(&self) -> bool {
        self.state().cancelled
    }

    /// Blocks until `needed` samples are known or the speech ends, then
    /// cuts the slice of 36,266 samples from `first_frame` (15 Hz) out of
    /// the first `needed` samples: what a listener that knows only those
    /// would hear. The samples before the slice are let go: each wait must
    /// start at or after the one before it.
    pub fn wait(&self, needed: usize, first_frame: i64) -> Result<Known, SpeechError> {
        let mut state = self.state();
        loop {
            if state.cancelled {
                return Err(SpeechError::Cancelled);
            }
            if let Some(error) = &state.error {
                return Err(SpeechError::Read(error.clone()));
            }
            if state.dropped + state.samples.len() >= needed || state.ended {
                break;
            }
            state = self.arrived.wait(state).unwrap_or_else(|e| e.into_inner());
        }
        let total = state.dropped + state.samples.len();
        let known = total.min(needed) as i64;
        // `audio_slice` of the track's first `known` samples, from what is kept.
        let first = gestadapt_dataset::shard::audio_start(first_frame);
        let dropped = state.dropped as i64;
        let mut slice = vec![0.0f32; AUDIO_SAMPLES];
        let (from, to) = (
            first.max(dropped),
            (first + AUDIO_SAMPLES as i64).min(known),
        );
        if from < to {
            slice[(from - first) as usize..(to - first) as usize].copy_from_slice(
                &state.samples[(from - dropped) as usize..(to - dropped) as usize],
            );
        }
        if first > dropped {
            let keep_from = ((first - dropped) as usize).min(state.samples.len());
            state.samples.drain(..keep_from);
            state.dropped += keep_from;
        }
        Ok(Known {
            slice: gestadapt_formats::wav::to_i16(&slice),
            samples: total,
            ended: state.ended,
        })
    }
}

/// Makes the whole of `samples` known at once, and ends the speech.
pub fn feed_all(speech: &Speech, samples: &[f32]) {
    speech.push(samples);
    speech.end();
}

/// Samples per chunk of a paced track: 10 ms.
const CHUNK: usize = DATASET_RATE_HZ as usize / 100;

/// Makes `samples` known as a player would play them: 10 ms at a time, each
/// when its last sample has been played. Runs on its own thread.
pub fn feed_paced(speech: Arc<Speech>, samples: Vec<f32>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        for (i, chunk) in samples.chunks(CHUNK).enumerate() {
            let due = Duration::from_secs_f64(
                ((i * CHUNK + chunk.len()) as f64) / f64::from(DATASET_RATE_HZ),
            );
            let elapsed = speech.started.elapsed();
            if due > elapsed {
                std::thread::sleep(due - elapsed);
            }
            if speech.cancelled() {
                return;
            }
            speech.push(chunk);
        }
        speech.end();
    })
}

/// Reads raw PCM16 (little-endian, mono, 16 kHz) from `input` as it
/// arrives, until its end; more than `max_samples` fails the speech,
/// naming `name` and the cap. Runs on its own thread (detached: a stream
/// that never ends must not hold the run).
pub fn feed_pcm16(
    speech: Arc<Speech>,
    mut input: impl Read + Send + 'static,
    name: String,
    max_samples: usize,
) {
    std::thread::spawn(move || {
        let mut buffer = vec![0u8; 4096];
        // A read may end inside a sample: its first byte waits here.
        let mut odd: Option<u8> = None;
        let mut total = 0usize;
        let mut samples = Vec::with_capacity(buffer.len() / 2 + 1);
        loop {
            let read = match input.read(&mut buffer) {
                Ok(0) => break,
                Ok(n) => n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return speech.fail(format!("{name}: {e}")),
            };
            samples.clear();
            let mut bytes = &buffer[..read];
            if let Some(first) = odd.take() {
                samples.push(i16::from_le_bytes([first, bytes[0]]) as f32 / 32_768.0);
                bytes = &bytes[1..];
            }
            let pairs = bytes.chunks_exact(2);
            odd = pairs.remainder().first().copied();
            samples.extend(pairs.map(|b| i16::from_le_bytes([b[0], b[1]]) as f32 / 32_768.0));
            total += samples.len();
            if total > max_samples {
                return speech.fail(format!(
                    "{name}: more than {max_samples} samples ({:.0} s at 16 kHz, the \
                     max_duration_s limit; raise it with --limit max_duration_s=SECONDS)",
                    max_samples as f64 / f64::from(DATASET_RATE_HZ)
                ));
            }
            speech.push(&samples);
            if speech.cancelled() {
                return;
            }
        }
        if odd.is_some() {
            log::warn!("{name}: ended inside a sample; its last byte is dropped");
        }
        speech.end();
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reader that hands out its bytes a few at a time, odd counts
    /// included.
    struct Trickle {
        bytes: Vec<u8>,
        at: usize,
        step: usize,
    }

    impl Read for Trickle {
        fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
            let n = self.step.min(out.len()).min(self.bytes.len() - self.at);
            out[..n].copy_from_slice(&self.bytes[self.at..self.at + n]);
            self.at += n;
            self.step = self.step % 7 + 1;
            Ok(n)
        }
    }

    #[test]
    fn pcm16_split_anywhere_reads_back_every_sample() {
        let values: Vec<i16> = (0..5000)
            .map(|i| ((i * 37) % 65536 - 32768) as i16)
            .collect();
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let speech = Speech::new();
        feed_pcm16(
            speech.clone(),
            Trickle {
                bytes,
                at: 0,
                step: 3,
            },
            "stdin".into(),
            10_000,
        );
        let known = speech.wait(usize::MAX, 0).unwrap();
        assert!(known.ended);
        assert_eq!(known.samples, values.len());
        assert_eq!(&known.slice[..values.len()], &values[..]);
    }

    #[test]
    fn too_long_a_stream_fails_naming_the_cap() {
        let speech = Speech::new();
        feed_pcm16(speech.clone(), std::io::repeat(0), "stdin".into(), 16_000);
        let error = speech.wait(usize::MAX, 0).unwrap_err();
        assert!(
            error
                .to_string()
                .starts_with("stdin: more than 16000 samples (1 s"),
            "{error}"
        );
    }

    /// Window after window, the slices are `audio_slice` of the whole
    /// track, while what is kept stays within a window of audio.
    #[test]
    fn slices_match_the_whole_track_while_old_speech_is_let_go() {
        let track: Vec<f32> = (0..200_000)
            .map(|i| ((i % 977) as f32 - 488.0) / 1000.0)
            .collect();
        let speech = Speech::new();
        feed_all(&speech, &track);
        for w in 0..6i64 {
            let first_frame = 30 * w - 4;
            let known = speech.wait(usize::MAX, first_frame).unwrap();
            assert_eq!(
                known.slice,
                gestadapt_dataset::shard::audio_slice(&track, first_frame)
            );
            assert_eq!(known.samples, track.len());
            let state = speech.state();
            assert_eq!(
                state.dropped as i64,
                gestadapt_dataset::shard::audio_start(first_frame).max(0)
            );
        }
    }

    #[test]
    fn a_listener_hears_only_what_it_was_told() {
        let speech = Speech::new();
        feed_all(&speech, &[0.5; 40_000]);
        let known = speech.wait(20_000, 0).unwrap();
        assert_eq!(known.samples, 40_000);
        let half = gestadapt_formats::wav::to_i16(&[0.5])[0];
        assert!(known.slice[..20_000].iter().all(|&v| v == half));
        assert!(known.slice[20_000..].iter().all(|&v| v == 0));
    }
}
