//! Speech audio as the dataset takes it: WAV files (through
//! [`gestadapt_formats::wav`]) and the audio arrays inside TED-Expressive
//! exports, mixed to mono, resampled to the dataset's 16 kHz, and the
//! silence measure the dataset filter uses.
//!
//! [`resample`] is rubato's FFT resampler, a band-limited synchronous
//! converter that keeps the signal's timing exactly; [`load_16k`] reads a
//! WAV file and resamples it. TED-Expressive exports carry their audio as
//! arrays inside the clip's `.npz`: [`read_embedded`] and
//! [`load_embedded_16k`] read it. Shards store the 16 kHz samples as int16
//! through [`gestadapt_formats::wav::to_i16`].

use std::path::{Path, PathBuf};

use gestadapt_formats::wav::{self, WavError};
use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Indexing, Resampler, WindowFunction};

/// The dataset's audio rate (docs/data-contract.md "Audio").
pub const DATASET_RATE_HZ: u32 = 16_000;

/// The frame length [`voiced_fraction`] is meant to be called with.
pub const VOICED_FRAME_MS: u32 = 20;

/// The default RMS threshold of a voiced frame: -40 dBFS, a common
/// energy-VAD threshold, well above the near-digital silence of recorded
/// pauses and well below normal speech levels.
pub const VOICED_THRESHOLD_DBFS: f32 = -40.0;

/// The highest rate [`resample`] accepts, the top rate of audio
/// interfaces; it bounds the FFT size a bogus header can ask for.
const MAX_RATE_HZ: u32 = 768_000;

/// The smallest FFT block [`resample`] uses on the lower-rate side: rubato's
/// BlackmanHarris2 cutoff there is 97% of that side's Nyquist frequency.
const MIN_FFT_FRAMES: usize = 512;

/// Mono audio at a known rate; samples nominally in [-1, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    pub rate_hz: u32,
    pub samples: Vec<f32>,
}

/// Audio that cannot be read or resampled. Every file error names the file.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    #[error(transparent)]
    Wav(#[from] WavError),
    #[error("{}: audio arrays: {what}", path.display())]
    Embedded { path: PathBuf, what: String },
    #[error("cannot resample {from_hz} Hz to {to_hz} Hz: {reason}")]
    Resample {
        from_hz: u32,
        to_hz: u32,
        reason: String,
    },
}

/// Audio stored as arrays of an `.npz` motion file, as TED-Expressive
/// exports carry it: `samples` of shape (N,) (mono) and `rate`, a scalar in
/// Hz. At its own rate.
pub fn read_embedded(path: &Path, samples: &str, rate: &str) -> Result<Audio, AudioError> {
    let embedded = |what: String| AudioError::Embedded {
        path: path.to_path_buf(),
        what,
    };
    let mut npz =
        gestadapt_formats::npz::NpzReader::open(path).map_err(|e| embedded(e.to_string()))?;
    let rate_array = npz.read(rate).map_err(|e| embedded(e.to_string()))?;
    let rate_hz = match rate_array.to_f64().as_deref() {
        Some([r]) if r.fract() == 0.0 && *r >= 1.0 && *r <= u32::MAX as f64 => *r as u32,
        _ => {
            return Err(embedded(format!(
                "`{rate}` is not one positive whole rate in Hz"
            )))
        }
    };
    // As for a WAV: a rate outside the limits would resample to gigabytes.
    let limits = gestadapt_formats::limits::limits();
    limits
        .check_sample_rate(&format!("`{rate}`"), rate_hz)
        .map_err(|e| embedded(e.to_string()))?;
    let array = npz.read(samples).map_err(|e| embedded(e.to_string()))?;
    if array.shape.len() != 1 {
        return Err(embedded(format!(
            "`{samples}` has shape {:?}, expected (N,) mono samples",
            array.shape
        )));
    }
    let values = array.to_f64().ok_or_else(|| {
        embedded(format!(
            "`{samples}` holds {}, not numbers",
            array.dtype_name()
        ))
    })?;
    if values.iter().any(|v| !v.is_finite()) {
        return Err(embedded(format!("`{samples}` has non-finite samples")));
    }
    limits
        .check_duration(
            &format!("`{samples}`"),
            values.len() as f64 / f64::from(rate_hz),
        )
        .map_err(|e| embedded(e.to_string()))?;
    Ok(Audio {
        rate_hz,
        samples: values.into_iter().map(|v| v as f32).collect(),
    })
}

/// [`read_embedded`], resampled to 16 kHz.
pub fn load_embedded_16k(path: &Path, samples: &str, rate: &str) -> Result<Audio, AudioError> {
    let audio = read_embedded(path, samples, rate)?;
    Ok(Audio {
        rate_hz: DATASET_RATE_HZ,
        samples: resample(&audio.samples, audio.rate_hz, DATASET_RATE_HZ)?,
    })
}

// ---------------------------------------------------------------------------
// resampling

/// Resamples mono `audio` from `from_hz` to `to_hz` with rubato's FFT
/// resampler (band-limited, BlackmanHarris2 anti-aliasing window, cutoff at
/// 97% of the lower Nyquist frequency or above). The output holds
/// round(n·to/from) samples (halves round up), and output sample k is the
/// band-limited input at time k/to_hz: the resampler's delay is removed
/// exactly. The first and last few milliseconds show the filter's ringing
/// when the audio starts or stops abruptly. Equal rates return a copy.
///
/// Errors: [`AudioError::Resample`] for a rate of 0 Hz or above 768 kHz.
pub fn resample(audio: &[f32], from_hz: u32, to_hz: u32) -> Result<Vec<f32>, AudioError> {
    let resample_error = |reason: String| AudioError::Resample {
        from_hz,
        to_hz,
        reason,
    };
    if from_hz == 0 || to_hz == 0 {
        return Err(resample_error("sample rates must be positive".into()));
    }
    if from_hz.max(to_hz) > MAX_RATE_HZ {
        return Err(resample_error(format!(
            "rates above {MAX_RATE_HZ} Hz are not supported"
        )));
    }
    if from_hz == to_hz {
        return Ok(audio.to_vec());
    }
    let target =
        ((audio.len() as u128 * to_hz as u128 + from_hz as u128 / 2) / from_hz as u128) as usize;
    if target == 0 {
        return Ok(Vec::new());
    }

    // rubato 4.0's FFT blocks are multiples of rate/gcd frames on each side.
    // Its reported delay (half the output block) is exact only when both
    // blocks are even: with an odd input block the filter centre falls half
    // an input frame early (0.36 output frames for 22,050 -> 16,000 Hz,
    // measured). So the block is an even multiple, large enough for a sharp
    // cutoff.
    let (from, to) = (from_hz as usize, to_hz as usize);
    let divisor = gcd(from, to);
    let smaller_block = (from / divisor).min(to / divisor);
    let multiple = 2 * MIN_FFT_FRAMES.div_ceil(2 * smaller_block);
    let mut resampler = Fft::<f32>::new_custom(
        from,
        to,
        multiple * (from / divisor),
        1,
        1,
        WindowFunction::BlackmanHarris2,
        FixedSync::Input,
    )
    .map_err(|e| resample_error(e.to_string()))?;

    // Resampler::process_all in rubato 4.0.0 moves only `delay` frames of
    // the first chunk when trimming the delay, corrupting the start; this
    // loop trims it itself. Past the end of the input, empty partial chunks
    // feed the zeros that flush the filter.
    let delay = resampler.output_delay();
    let mut out = Vec::with_capacity(delay + target + resampler.output_frames_max());
    let mut chunk = vec![0.0f32; resampler.output_frames_max()];
    let mut consumed = 0;
    while out.len() < delay + target {
        let take = (audio.len() - consumed).min(resampler.input_frames_next());
        let input = InterleavedSlice::new(&audio[consumed..consumed + take], 1, take)
            .expect("the slice holds `take` mono frames");
        let frames = chunk.len();
        let mut output = InterleavedSlice::new_mut(&mut chunk[..], 1, frames)
            .expect("the buffer holds output_frames_max mono frames");
        let indexing = Indexing {
            partial_len: Some(take),
            ..Indexing::default()
        };
        let (_, written) = resampler
            .process_into_buffer(&input, &mut output, Some(&indexing))
            .map_err(|e| resample_error(e.to_string()))?;
        out.extend_from_slice(&chunk[..written]);
        consumed += take;
    }
    out.drain(..delay);
    out.truncate(target);
    Ok(out)
}

fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Reads a WAV file, mixes it down to mono and resamples it to 16 kHz.
///
/// Errors: those of [`wav::read_wav`], and [`AudioError::Resample`] for a file
/// above 768 kHz.
pub fn load_16k(path: &Path) -> Result<Audio, AudioError> {
    let wav = wav::read_wav(path)?;
    Ok(Audio {
        rate_hz: DATASET_RATE_HZ,
        samples: resample(&wav.mono, wav.rate_hz, DATASET_RATE_HZ)?,
    })
}

/// Share of the whole `frame_ms` frames of 16 kHz mono audio whose RMS
/// exceeds `threshold_dbfs`, in [0, 1]; 0 when the audio is shorter than a
/// frame. dBFS here is 20·log10(RMS) with 1.0 as full scale (a full-scale
/// sine is -3 dBFS). Call it with [`VOICED_FRAME_MS`] and
/// [`VOICED_THRESHOLD_DBFS`] unless a spec says otherwise.
pub fn voiced_fraction(audio_16k: &[f32], frame_ms: u32, threshold_dbfs: f32) -> f64 {
    voiced_share(audio_16k, frame_ms, threshold_dbfs, |frame| {
        frame.iter().map(|&x| x as f64 * x as f64).sum()
    })
}

/// [`voiced_fraction`] of int16 samples read as s / 32768 (what a shard's
/// audio decodes to), with the same bits as on the decoded floats: there
/// each square is s²·2⁻³⁰ and a frame's sum stays under 2⁵³·2⁻³⁰, so the
/// float sum is exact and equals the integer sum of s², scaled.
pub fn voiced_fraction_i16(audio_16k: &[i16], frame_ms: u32, threshold_dbfs: f32) -> f64 {
    voiced_share(audio_16k, frame_ms, threshold_dbfs, |frame| {
        let sum: i64 = frame.iter().map(|&s| i64::from(s as i32 * s as i32)).sum();
        sum as f64 / (1u64 << 30) as f64
    })
}

/// The share of whole frames whose sum of squares (`energy`) over the
/// frame length passes the threshold.
fn voiced_share<T>(
    audio_16k: &[T],
    frame_ms: u32,
    threshold_dbfs: f32,
    energy: impl Fn(&[T]) -> f64,
) -> f64 {
    let frame_len = (DATASET_RATE_HZ as usize * frame_ms as usize / 1000).max(1);
    let frames = audio_16k.len() / frame_len;
    if frames == 0 {
        return 0.0;
    }
    // Compare mean squares, not logarithms: RMS > 10^(dB/20) <=> MS > 10^(dB/10).
    let threshold = 10f64.powf(threshold_dbfs as f64 / 10.0);
    let voiced = audio_16k
        .chunks_exact(frame_len)
        .filter(|frame| energy(frame) / frame_len as f64 > threshold)
        .count();
    voiced as f64 / frames as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_formats::wav::{read_wav, write_wav, SampleFormat};
    use gestadapt_testkit::shared;
    use std::f64::consts::TAU;

    const BEAT_FLOAT: &str = "samples/beat/2_scott_0_1_1.wav";
    const BEAT_PCM16: &str = "samples/beat/2_scott_0_3_3.wav";

    /// Three tones well inside the 8 kHz band, faded in and out over 40 ms
    /// with a raised cosine so the signal is band-limited at its edges too
    /// (an abrupt start would ring in any resampler). Peak below 0.9.
    fn speechlike(t: f64, duration_s: f64) -> f64 {
        let fade_s = 0.04;
        let ramp = |u: f64| 0.5 - 0.5 * (std::f64::consts::PI * (u / fade_s).clamp(0.0, 1.0)).cos();
        let envelope = ramp(t) * ramp(duration_s - t);
        envelope
            * (0.4 * (TAU * 220.0 * t).sin()
                + 0.3 * (TAU * 1000.0 * t + 0.3).sin()
                + 0.2 * (TAU * 3100.0 * t + 1.0).sin())
    }

    /// The stereo difference signal: left = s + d, right = s - d, so the
    /// mix-down is s again. |s ± d| < 0.95, so nothing clips.
    fn side(t: f64) -> f64 {
        0.05 * (TAU * 470.0 * t).sin()
    }

    fn render(rate_hz: u32, frames: usize, duration_s: f64, channels: u16) -> Vec<f32> {
        let mut out = Vec::with_capacity(frames * channels as usize);
        for i in 0..frames {
            let t = i as f64 / rate_hz as f64;
            let s = speechlike(t, duration_s);
            match channels {
                1 => out.push(s as f32),
                _ => {
                    out.push((s + side(t)) as f32);
                    out.push((s - side(t)) as f32);
                }
            }
        }
        out
    }

    fn round_len(n: usize, from_hz: u32, to_hz: u32) -> usize {
        ((n as u64 * to_hz as u64 + from_hz as u64 / 2) / from_hz as u64) as usize
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(&x, &y)| (x as f64 - y as f64).abs())
            .fold(0.0, f64::max)
    }

    /// The largest L1 norm of the resampler's kernel over output samples:
    /// sum over input p of |resample(unit impulse at p)[k]|, maximised over
    /// k. It bounds how much per-sample input error (quantisation) can
    /// grow: |error out| <= norm · max |error in|.
    fn kernel_l1_norm(from_hz: u32, to_hz: u32) -> f64 {
        let n = 2048;
        let mut l1 = vec![0.0f64; round_len(n, from_hz, to_hz)];
        let mut impulse = vec![0.0f32; n];
        for p in 0..n {
            impulse[p] = 1.0;
            let response = resample(&impulse, from_hz, to_hz).unwrap();
            for (sum, y) in l1.iter_mut().zip(response) {
                *sum += (y as f64).abs();
            }
            impulse[p] = 0.0;
        }
        l1.into_iter().fold(0.0, f64::max)
    }

    const LIST: &[(&str, &str)] = &[("ISFT", "Lavf58.76.100"), ("INAM", "take 1")];

    #[test]
    fn every_variant_round_trips_through_load_16k() {
        // Tolerances, per sample, of load_16k(write_wav(s)) against s at
        // 16 kHz. Writing rounds x·2^(b-1), so an integer format is off by
        // at most half a step q = 0.5/2^(b-1): 1.53e-5 for PCM16, 6.0e-8 for
        // PCM24, 2.3e-10 for PCM32 (then 3e-8 from i32 -> f32); the stereo
        // mean of two such values is off by no more. f32 rounding of the
        // signal and the mean adds ~1e-7. Resampling is linear, so at
        // 22,050 Hz the rounding errors reach the output weighted by the
        // resampler's kernel: at most q times its L1 norm, measured below
        // (2.96). The resampler's own error on this signal (tones far below
        // the cutoff, fades keeping it band-limited) is measured at 6.6e-7
        // and bounded here by 2e-6.
        let f32_rounding = 2e-7;
        let resampler = 2e-6;
        let gain = kernel_l1_norm(22_050, DATASET_RATE_HZ);
        eprintln!("resampler kernel L1 norm, 22,050 -> 16,000 Hz: {gain:.3}");
        assert!((1.0..4.0).contains(&gain), "kernel L1 norm {gain}");
        let duration_s = 0.5;
        let mut worst = Vec::new();
        let dir = tempfile::tempdir().unwrap();
        for format in [
            SampleFormat::Pcm16,
            SampleFormat::Pcm24,
            SampleFormat::Pcm32,
            SampleFormat::Float32,
        ] {
            let quantisation = match format {
                SampleFormat::Pcm16 => 0.5 / 32_768.0,
                SampleFormat::Pcm24 => 0.5 / 8_388_608.0,
                SampleFormat::Pcm32 => 0.5 / 2_147_483_648.0,
                SampleFormat::Float32 => 0.0,
            };
            for rate_hz in [16_000, 22_050] {
                // A length that is no round number, so the output length rounds.
                let frames = (duration_s * rate_hz as f64) as usize + 7;
                let expected_len = round_len(frames, rate_hz, DATASET_RATE_HZ);
                let reference = render(DATASET_RATE_HZ, expected_len, duration_s, 1);
                for channels in [1, 2] {
                    for list in [None, Some(LIST)] {
                        let name =
                            format!("{format:?}-{rate_hz}-{channels}-{}.wav", list.is_some());
                        let path = dir.path().join(&name);
                        let signal = render(rate_hz, frames, duration_s, channels);
                        write_wav(&path, rate_hz, channels, format, &signal, list).unwrap();

                        let audio = load_16k(&path).unwrap();
                        assert_eq!(audio.rate_hz, DATASET_RATE_HZ);
                        let error = max_abs_diff(&audio.samples, &reference);
                        let tolerance = if rate_hz == DATASET_RATE_HZ {
                            quantisation + f32_rounding
                        } else {
                            quantisation * gain + f32_rounding + resampler
                        };
                        assert!(
                            error <= tolerance,
                            "{name}: error {error:.3e} > {tolerance:.3e}"
                        );
                        worst.push((name, error));
                    }
                }
            }
        }
        for (name, error) in worst {
            eprintln!("{name}: max error {error:.3e}");
        }
    }

    /// Goertzel power of `x` at `freq_hz`.
    fn goertzel(x: &[f32], rate_hz: u32, freq_hz: f64) -> f64 {
        let coefficient = 2.0 * (TAU * freq_hz / rate_hz as f64).cos();
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for &v in x {
            (s1, s2) = (v as f64 + coefficient * s1 - s2, s1);
        }
        s1 * s1 + s2 * s2 - coefficient * s1 * s2
    }

    #[test]
    fn audio_inside_an_export_decodes_as_the_same_audio_in_a_wav() {
        use gestadapt_formats::array::{Array, ArrayData};
        use gestadapt_formats::npz::{write_npz, Compression};
        let dir = tempfile::tempdir().unwrap();
        let signal = render(22_050, 11_111, 0.5, 1);
        let npz = dir.path().join("0000.npz");
        let samples = Array {
            shape: vec![signal.len()],
            data: ArrayData::F32(signal.clone()),
        };
        let rate = Array {
            shape: vec![],
            data: ArrayData::I32(vec![22_050]),
        };
        write_npz(
            &npz,
            &[("audio_raw", &samples), ("audio_rate", &rate)],
            Compression::Stored,
        )
        .unwrap();
        let wav = dir.path().join("same.wav");
        write_wav(&wav, 22_050, 1, SampleFormat::Float32, &signal, None).unwrap();
        // The same f32 samples through the same resampler: bit for bit.
        assert_eq!(
            load_embedded_16k(&npz, "audio_raw", "audio_rate").unwrap(),
            load_16k(&wav).unwrap()
        );
        let native = read_embedded(&npz, "audio_raw", "audio_rate").unwrap();
        assert_eq!((native.rate_hz, native.samples), (22_050, signal));

        let stereo = Array {
            shape: vec![2, 4],
            data: ArrayData::F32(vec![0.0; 8]),
        };
        write_npz(
            &npz,
            &[("audio_raw", &stereo), ("audio_rate", &rate)],
            Compression::Stored,
        )
        .unwrap();
        let err = read_embedded(&npz, "audio_raw", "audio_rate")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            format!(
                "{}: audio arrays: `audio_raw` has shape [2, 4], expected (N,) mono samples",
                npz.display()
            )
        );
        let err = read_embedded(&npz, "audio", "audio_rate")
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(&npz.display().to_string()) && err.contains("audio"),
            "{err}"
        );

        // A rate of 1 Hz (which would resample to 16,000 times the samples)
        // is refused as a WAV's is.
        let slow = Array {
            shape: vec![],
            data: ArrayData::I32(vec![1]),
        };
        write_npz(
            &npz,
            &[("audio_raw", &samples), ("audio_rate", &slow)],
            Compression::Stored,
        )
        .unwrap();
        let err = read_embedded(&npz, "audio_raw", "audio_rate")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            format!(
                "{}: audio arrays: `audio_rate` is 1 Hz, below the limit min_sample_rate = 4000 \
                 (lower it with --limit min_sample_rate=VALUE)",
                npz.display()
            )
        );
    }

    #[test]
    fn tone_keeps_its_frequency_and_length() {
        let frames = 22_050 + 11;
        let tone: Vec<f32> = (0..frames)
            .map(|i| (0.5 * (TAU * 1000.0 * i as f64 / 22_050.0).sin()) as f32)
            .collect();
        let out = resample(&tone, 22_050, 16_000).unwrap();
        // round(22061 · 16000 / 22050) = round(16007.98) = 16008.
        assert_eq!(out.len(), 16_008);

        let at_1k = goertzel(&out, 16_000, 1000.0);
        for neighbour in [900.0, 950.0, 1050.0, 1100.0, 2000.0] {
            let ratio = at_1k / goertzel(&out, 16_000, neighbour);
            assert!(
                ratio > 1e4,
                "1 kHz only {ratio:.1}x the power at {neighbour} Hz"
            );
        }
        // 1 kHz crosses zero 2000 times a second: 16008 samples hold
        // 2001 crossings, give or take one at each end.
        let crossings = out
            .windows(2)
            .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
            .count();
        assert!(
            (2000..=2002).contains(&crossings),
            "{crossings} zero crossings"
        );
    }

    #[test]
    fn resampling_is_aligned_at_every_rate() {
        // An odd FFT block in rubato 4.0 shifts the output by a fraction of
        // a sample; 3.1 kHz at amplitude 0.2 turns a 0.36-sample shift into
        // an error near 0.09. Aligned, the error measures 3e-7 to 2e-6, and
        // 3.6e-6 from 8 kHz, whose 4 kHz Nyquist frequency puts the 3.1 kHz
        // tone where the anti-aliasing filter starts to roll off; 1e-5
        // bounds them all.
        let duration_s = 0.5;
        for from_hz in [
            8_000, 11_025, 22_050, 24_000, 32_000, 44_100, 44_056, 48_000,
        ] {
            let frames = (duration_s * from_hz as f64) as usize + 3;
            let input = render(from_hz, frames, duration_s, 1);
            let out = resample(&input, from_hz, DATASET_RATE_HZ).unwrap();
            let reference = render(
                DATASET_RATE_HZ,
                round_len(frames, from_hz, 16_000),
                duration_s,
                1,
            );
            let error = max_abs_diff(&out, &reference);
            assert!(error < 1e-5, "{from_hz} Hz: error {error:.3e}");
        }
    }

    #[test]
    fn resampled_lengths_round_and_equal_rates_copy() {
        // A fixed-seed LCG picks lengths; every length must give round(n·to/from).
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 33) as usize
        };
        for (from_hz, to_hz) in [
            (22_050, 16_000),
            (48_000, 16_000),
            (8_000, 16_000),
            (44_100, 22_050),
        ] {
            for n in (0..8).chain((0..20).map(|_| next() % 30_000)) {
                let audio = vec![0.25f32; n];
                let out = resample(&audio, from_hz, to_hz).unwrap();
                assert_eq!(
                    out.len(),
                    round_len(n, from_hz, to_hz),
                    "{n} samples, {from_hz} -> {to_hz}"
                );
            }
        }
        let audio: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.01).sin()).collect();
        assert_eq!(resample(&audio, 16_000, 16_000).unwrap(), audio);
        assert_eq!(
            resample(&audio, 0, 16_000).unwrap_err().to_string(),
            "cannot resample 0 Hz to 16000 Hz: sample rates must be positive"
        );
        assert_eq!(
            resample(&audio, 4_000_000_000, 16_000)
                .unwrap_err()
                .to_string(),
            "cannot resample 4000000000 Hz to 16000 Hz: rates above 768000 Hz are not supported"
        );
    }

    #[test]
    fn real_beat_audio_is_copied_at_16_khz_and_mostly_voiced() {
        // The header facts of these files are checked in `formats::wav`.
        for relative in [BEAT_FLOAT, BEAT_PCM16] {
            let Some(path) = shared(
                "real_beat_audio_is_copied_at_16_khz_and_mostly_voiced",
                relative,
            ) else {
                return;
            };
            let wav = read_wav(&path).unwrap();
            assert_eq!(wav.rate_hz, DATASET_RATE_HZ, "{relative}");
            let audio = load_16k(&path).unwrap();
            assert_eq!(
                audio.samples, wav.mono,
                "{relative}: 16 kHz audio is not copied unchanged"
            );
            // A speech take: mostly voiced, with pauses.
            let voiced = voiced_fraction(&audio.samples, VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS);
            assert!(
                (0.5..0.99).contains(&voiced),
                "{relative}: voiced fraction {voiced}"
            );
        }
    }

    #[test]
    fn a_wav_error_reaches_load_16k_with_its_message() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("text.wav");
        std::fs::write(&path, b"hello world!\n").unwrap();
        let error = load_16k(&path).unwrap_err();
        assert!(
            matches!(error, AudioError::Wav(WavError::NotWave { .. })),
            "{error:?}"
        );
        assert_eq!(
            error.to_string(),
            format!(
                "{}: not a RIFF/WAVE file (starts with \"hello world!\")",
                path.display()
            )
        );
    }

    #[test]
    fn voiced_fraction_counts_loud_frames() {
        // 20 ms at 16 kHz is 320 samples. RMS of a sine of amplitude a is
        // a/√2: 0.028 gives -34 dBFS (voiced), 0.007 gives -46 dBFS (not).
        let sine = |amplitude: f64, frames: usize| -> Vec<f32> {
            (0..frames * 320)
                .map(|i| (amplitude * (TAU * 440.0 * i as f64 / 16_000.0).sin()) as f32)
                .collect()
        };
        let mut audio = sine(0.028, 30);
        audio.extend(sine(0.007, 10));
        audio.extend(vec![0.0; 20 * 320]);
        audio.extend(vec![0.5; 100]); // a partial frame is not counted
        assert_eq!(
            voiced_fraction(&audio, VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.5
        );
        assert_eq!(voiced_fraction(&audio, VOICED_FRAME_MS, -60.0), 40.0 / 60.0);
        assert_eq!(
            voiced_fraction(&audio[..319], VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.0
        );
        assert_eq!(
            voiced_fraction(&[], VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.0
        );
    }

    #[test]
    fn voiced_fraction_of_int16_is_that_of_the_decoded_floats() {
        // Frames from silent to full scale (both extremes of int16 too), and
        // thresholds every 0.01 dB, many within rounding of a frame's level.
        let mut state = 0x2545_f491_u32;
        let samples: Vec<i16> = (0..200 * 320)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                let amplitude = 1 << (i / 320 % 16);
                match i % 997 {
                    0 => i16::MIN,
                    1 => i16::MAX,
                    _ => (state as i32 % amplitude) as i16,
                }
            })
            .collect();
        let decoded: Vec<f32> = samples.iter().map(|&s| s as f32 / 32_768.0).collect();
        for step in 0..=9_000 {
            let threshold = -90.0 + step as f32 * 0.01;
            assert_eq!(
                voiced_fraction_i16(&samples, VOICED_FRAME_MS, threshold),
                voiced_fraction(&decoded, VOICED_FRAME_MS, threshold),
                "{threshold} dBFS"
            );
        }
        assert!(voiced_fraction(&decoded, VOICED_FRAME_MS, -40.0) > 0.3);
    }
}
