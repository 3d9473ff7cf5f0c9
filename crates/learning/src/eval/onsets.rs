//! Audio onsets for the beat-consistency metric, computed as librosa 0.11.0's
//! `librosa.onset.onset_detect(y=y, sr=sr)` computes them with every default.
//!
//! This module owns the whole chain from mono samples to onset frames:
//!
//! 1. centred STFT: `N_FFT` = 2048 samples, hop `HOP` = 512, periodic Hann
//!    window, `N_FFT / 2` zeros added at both ends (`pad_mode='constant'`), so a
//!    signal of `len` samples has `1 + len / 512` frames;
//! 2. power spectrogram `|X|²` through a Slaney mel filterbank (`N_MELS` = 128
//!    bands, `htk=False`, `norm='slaney'`, 0 Hz to `sr / 2`);
//! 3. `power_to_db` with `ref = 1`, `amin = 1e-10`, `top_db = 80` (everything is
//!    floored at the clip's global maximum minus 80 dB);
//! 4. spectral flux with lag 1 and no maximum filter (`max_size = 1`): the mean
//!    over bands of `max(0, S[f, t] - S[f, t - 1])`, shifted right by
//!    `lag + N_FFT / (2 HOP)` = 3 frames and trimmed to the frame count — this
//!    is [`onset_strength`];
//! 5. the envelope rescaled to `[0, 1]` by `(e - min) / (max + tiny)` and
//!    peak-picked greedily ([`peak_pick`]) with the parameters librosa derives
//!    from the sample rate ([`PeakPickParams::for_sample_rate`]) — this is
//!    [`onset_frames`].
//!
//! At 16 kHz those parameters are `pre_max 0, post_max 1, pre_avg 3,
//! post_avg 4, wait 0, delta 0.07`: the local-maximum test is vacuous and there
//! is no refractory wait, so two consecutive frames that both clear the local
//! mean by 0.07 are both onsets. That is librosa's (and EMAGE's) behaviour and
//! is kept on purpose.
//!
//! Precision: librosa rounds the STFT to complex64 and does the mel product,
//! the dB conversion, the flux and the peak picking in float32. Everything here
//! is float64 (the input samples are the same float32 values librosa sees).
//! The envelope therefore differs from librosa's by float32 rounding only
//! (at most 6e-6 on two 64–68 s BEAT recordings whose envelopes peak near 22),
//! and the onset frames agreed with librosa frame for frame there (358 and 377
//! onsets); the closest threshold decision had a margin about 25 times the
//! difference. A frame whose margin is below float32 resolution could in
//! principle flip; mirroring float32 would not guarantee parity either, since
//! librosa's sums run in BLAS order.
//!
//! Input that has no onsets to find gives empty results rather than errors:
//! an empty signal, a sample rate of 0, or any non-finite sample gives an empty
//! envelope and no onsets (librosa raises on non-finite samples).

use realfft::RealFftPlanner;

/// Hop between analysis frames, in samples (librosa's default `hop_length`).
pub const HOP: usize = 512;

/// FFT and window length, in samples (librosa's default `n_fft`).
pub const N_FFT: usize = 2048;

/// Number of mel bands (librosa's default `n_mels`).
pub const N_MELS: usize = 128;

/// `power_to_db`'s `amin`: powers below it are clamped before the logarithm.
const AMIN: f64 = 1e-10;

/// `power_to_db`'s `top_db`: dB values are floored at the global maximum minus this.
const TOP_DB: f64 = 80.0;

/// Frames the flux is delayed by: `lag` (1) plus `N_FFT / (2 HOP)` (2), which
/// undoes the half-window shift of centred framing.
const ENVELOPE_SHIFT: usize = 1 + N_FFT / (2 * HOP);

/// Peak-picking parameters in frames, as `librosa.util.peak_pick` takes them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeakPickParams {
    /// Frames before `n` in the local-maximum window.
    pub pre_max: usize,
    /// Frames from `n` (inclusive) in the local-maximum window; at least 1.
    pub post_max: usize,
    /// Frames before `n` in the local-mean window.
    pub pre_avg: usize,
    /// Frames from `n` (inclusive) in the local-mean window; at least 1.
    pub post_avg: usize,
    /// Margin above the local mean a peak needs, in envelope units.
    pub delta: f64,
    /// Frames skipped after each peak.
    pub wait: usize,
}

impl PeakPickParams {
    /// The defaults `onset_detect` derives from the sample rate (Hz) at hop
    /// `HOP`: `pre_max = 0.03 sr // hop`, `post_max = 0.00 sr // hop + 1`,
    /// `pre_avg = 0.10 sr // hop`, `post_avg = 0.10 sr // hop + 1`,
    /// `wait = 0.03 sr // hop`, `delta = 0.07`, with Python's float floor
    /// division. At 16 kHz: 0, 1, 3, 4, wait 0; at 22.05 kHz: 1, 1, 4, 5, wait 1.
    pub fn for_sample_rate(sample_rate: u32) -> Self {
        let sr = f64::from(sample_rate);
        let hop = HOP as f64;
        // Values are small non-negative whole numbers, so the cast is exact.
        let frames =
            |seconds: f64, plus: f64| (py_floor_div(seconds * sr, hop) + plus).ceil() as usize;
        Self {
            pre_max: frames(0.03, 0.0),
            post_max: frames(0.00, 1.0),
            pre_avg: frames(0.10, 0.0),
            post_avg: frames(0.10, 1.0),
            delta: 0.07,
            wait: frames(0.03, 0.0),
        }
    }
}

/// Python's `float.__floordiv__` for finite operands (CPython's
/// `float_floor_div`), so that the derived window sizes match librosa even when
/// `a / b` would round up onto a whole number.
fn py_floor_div(a: f64, b: f64) -> f64 {
    let m = a % b;
    let mut div = (a - m) / b;
    if m != 0.0 && ((b < 0.0) != (m < 0.0)) {
        div -= 1.0;
    }
    if div == 0.0 {
        return 0.0_f64.copysign(a / b);
    }
    let floored = div.floor();
    if div - floored > 0.5 {
        floored + 1.0
    } else {
        floored
    }
}

/// Number of centred frames of a signal of `len` samples: `1 + len / HOP`.
fn frame_count(len: usize) -> usize {
    1 + len / HOP
}

/// Slaney's mel scale (librosa `hz_to_mel`, `htk=False`): linear below 1 kHz
/// (200/3 Hz per mel), logarithmic above (27 mels per factor 6.4).
fn hz_to_mel(hz: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let logstep = 6.4_f64.ln() / 27.0;
    if hz >= MIN_LOG_HZ {
        min_log_mel + (hz / MIN_LOG_HZ).ln() / logstep
    } else {
        hz / F_SP
    }
}

/// Inverse of [`hz_to_mel`] (librosa `mel_to_hz`, `htk=False`).
fn mel_to_hz(mel: f64) -> f64 {
    const F_SP: f64 = 200.0 / 3.0;
    const MIN_LOG_HZ: f64 = 1000.0;
    let min_log_mel = MIN_LOG_HZ / F_SP;
    let logstep = 6.4_f64.ln() / 27.0;
    if mel >= min_log_mel {
        MIN_LOG_HZ * (logstep * (mel - min_log_mel)).exp()
    } else {
        F_SP * mel
    }
}

/// `numpy.linspace(start, stop, num)` with the endpoint included.
fn linspace(start: f64, stop: f64, num: usize) -> Vec<f64> {
    if num == 1 {
        return vec![start];
    }
    let step = (stop - start) / (num - 1) as f64;
    let mut out: Vec<f64> = (0..num).map(|i| start + i as f64 * step).collect();
    if let Some(last) = out.last_mut() {
        *last = stop;
    }
    out
}

/// One mel filter's non-zero weights, starting at FFT bin `first_bin`.
struct MelBand {
    first_bin: usize,
    weights: Vec<f64>,
}

/// The Slaney-normalised triangular filterbank of `librosa.filters.mel(sr,
/// n_fft=2048, n_mels=128, fmin=0, fmax=sr/2)`, stored sparsely because each
/// FFT bin feeds at most two bands.
fn mel_filterbank(sample_rate: u32) -> Vec<MelBand> {
    let sr = f64::from(sample_rate);
    let n_bins = 1 + N_FFT / 2;
    // rfftfreq(n_fft, d = 1/sr), written the way numpy evaluates it.
    let bin_hz = 1.0 / (N_FFT as f64 * (1.0 / sr));
    let fft_hz: Vec<f64> = (0..n_bins).map(|k| k as f64 * bin_hz).collect();
    let mel_hz: Vec<f64> = linspace(hz_to_mel(0.0), hz_to_mel(0.5 * sr), N_MELS + 2)
        .into_iter()
        .map(mel_to_hz)
        .collect();
    (0..N_MELS)
        .map(|i| {
            let (lo, mid, hi) = (mel_hz[i], mel_hz[i + 1], mel_hz[i + 2]);
            let enorm = 2.0 / (hi - lo);
            let weight = |f: f64| {
                let rising = (f - lo) / (mid - lo);
                let falling = (hi - f) / (hi - mid);
                rising.min(falling).max(0.0) * enorm
            };
            let first = fft_hz.iter().position(|&f| weight(f) > 0.0);
            match first {
                None => MelBand {
                    first_bin: 0,
                    weights: Vec::new(),
                },
                Some(first_bin) => {
                    let last = fft_hz
                        .iter()
                        .rposition(|&f| weight(f) > 0.0)
                        .unwrap_or(first_bin);
                    let weights = fft_hz[first_bin..=last]
                        .iter()
                        .map(|&f| weight(f))
                        .collect();
                    MelBand { first_bin, weights }
                }
            }
        })
        .collect()
}

/// The periodic Hann window of `scipy.signal.get_window('hann', N_FFT)`:
/// the symmetric window of `N_FFT + 1` points without its last point.
fn hann_periodic() -> Vec<f64> {
    let step = 2.0 * std::f64::consts::PI / N_FFT as f64;
    (0..N_FFT)
        .map(|n| 0.5 + 0.5 * (-std::f64::consts::PI + n as f64 * step).cos())
        .collect()
}

/// The log-mel spectrogram in dB, frame-major (`frames × N_MELS`), already
/// floored at its maximum minus `TOP_DB`.
fn log_mel_db(y: &[f32], sample_rate: u32) -> Vec<[f64; N_MELS]> {
    let frames = frame_count(y.len());
    let window = hann_periodic();
    let bands = mel_filterbank(sample_rate);
    let fft = RealFftPlanner::<f64>::new().plan_fft_forward(N_FFT);
    let mut input = fft.make_input_vec();
    let mut spectrum = fft.make_output_vec();
    let mut scratch = fft.make_scratch_vec();
    let mut power = vec![0.0_f64; spectrum.len()];
    let half = (N_FFT / 2) as isize;
    let mut db = Vec::with_capacity(frames);
    for t in 0..frames {
        // Frame t covers padded samples [t·HOP, t·HOP + N_FFT), i.e. signal
        // samples starting at t·HOP − N_FFT/2; outside the signal is zero.
        let start = (t * HOP) as isize - half;
        for (n, slot) in input.iter_mut().enumerate() {
            let i = start + n as isize;
            *slot = if i >= 0 && (i as usize) < y.len() {
                window[n] * f64::from(y[i as usize])
            } else {
                0.0
            };
        }
        fft.process_with_scratch(&mut input, &mut spectrum, &mut scratch)
            .expect("realfft buffers come from the same plan");
        for (p, c) in power.iter_mut().zip(&spectrum) {
            *p = c.re * c.re + c.im * c.im;
        }
        let mut row = [0.0_f64; N_MELS];
        for (value, band) in row.iter_mut().zip(&bands) {
            let e: f64 = band
                .weights
                .iter()
                .zip(&power[band.first_bin..])
                .map(|(w, p)| w * p)
                .sum();
            *value = 10.0 * e.max(AMIN).log10();
        }
        db.push(row);
    }
    let peak = db
        .iter()
        .flatten()
        .fold(f64::NEG_INFINITY, |m, &v| m.max(v));
    let floor = peak - TOP_DB;
    for v in db.iter_mut().flatten() {
        *v = v.max(floor);
    }
    db
}

/// The onset strength envelope as `librosa.onset.onset_strength(y=y, sr=sr)`
/// computes it with its defaults (see the module doc), one value per frame:
/// `1 + y.len() / HOP` values, the first three always 0. Units are dB of mean
/// positive spectral flux. `y` is mono audio at `sample_rate` Hz, nominally in
/// `[-1, 1]`.
///
/// Empty `y`, `sample_rate == 0`, or any non-finite sample gives an empty
/// vector.
pub fn onset_strength(y: &[f32], sample_rate: u32) -> Vec<f64> {
    if y.is_empty() || sample_rate == 0 || y.iter().any(|v| !v.is_finite()) {
        return Vec::new();
    }
    let db = log_mel_db(y, sample_rate);
    let frames = db.len();
    let mut env = vec![0.0_f64; frames];
    for t in ENVELOPE_SHIFT..frames {
        // env[t] is the flux between S[t − 2] and S[t − 3].
        let (prev, cur) = (&db[t - ENVELOPE_SHIFT], &db[t - ENVELOPE_SHIFT + 1]);
        let sum: f64 = cur.iter().zip(prev).map(|(c, p)| (c - p).max(0.0)).sum();
        env[t] = sum / N_MELS as f64;
    }
    env
}

/// Onset frame indices (ascending, hop `HOP`) as `librosa.onset.onset_detect(y=y,
/// sr=sr)` returns them with its defaults: no backtracking, the envelope of
/// [`onset_strength`] normalised to `[0, 1]` by `(e − min) / (max + tiny)`, and
/// [`peak_pick`] with [`PeakPickParams::for_sample_rate`].
///
/// Empty when [`onset_strength`] is empty or the envelope is all zeros
/// (silence, a constant signal, or fewer than four frames).
pub fn onset_frames(y: &[f32], sample_rate: u32) -> Vec<usize> {
    let mut env = onset_strength(y, sample_rate);
    if env.iter().any(|v| !v.is_finite()) {
        return Vec::new();
    }
    let min = env.iter().copied().fold(f64::INFINITY, f64::min);
    for v in env.iter_mut() {
        *v -= min;
    }
    let max = env.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for v in env.iter_mut() {
        *v /= max + f64::MIN_POSITIVE;
    }
    if env.iter().all(|&v| v == 0.0) {
        return Vec::new();
    }
    let p = PeakPickParams::for_sample_rate(sample_rate);
    peak_pick(
        &env, p.pre_max, p.post_max, p.pre_avg, p.post_avg, p.delta, p.wait,
    )
}

/// Onset times in seconds from the start of `y`: each of [`onset_frames`]
/// times `HOP / sample_rate` (librosa's `units='time'`). Empty whenever
/// [`onset_frames`] is.
pub fn onset_times(y: &[f32], sample_rate: u32) -> Vec<f64> {
    onset_frames(y, sample_rate)
        .into_iter()
        .map(|frame| (frame * HOP) as f64 / f64::from(sample_rate))
        .collect()
}

/// Greedy peak picking with `librosa.util.peak_pick` semantics, returning the
/// ascending indices of the peaks of `x`. Scanning `n` from 0, frame `n` is a
/// peak iff
///
/// * `x[n] == max(x[max(0, n − pre_max) .. min(n + post_max, len)])`, and
/// * `x[n] >= mean(x[max(0, n − pre_avg) .. min(n + post_avg, len)]) + delta`;
///
/// after a peak the next `wait` frames are skipped. Windows are half-open and
/// clipped at both ends; NaN values are never peaks.
///
/// librosa rejects `post_max == 0`, `post_avg == 0` and a negative `delta`;
/// here those (and a NaN `delta`) give an empty result, as does an empty `x`.
pub fn peak_pick(
    x: &[f64],
    pre_max: usize,
    post_max: usize,
    pre_avg: usize,
    post_avg: usize,
    delta: f64,
    wait: usize,
) -> Vec<usize> {
    if post_max == 0 || post_avg == 0 || delta.is_nan() || delta < 0.0 {
        return Vec::new();
    }
    let len = x.len();
    let mut peaks = Vec::new();
    let mut n = 0;
    while n < len {
        let max_window = &x[n.saturating_sub(pre_max)..(n + post_max).min(len)];
        let is_max = max_window.iter().all(|&v| v <= x[n]) && !x[n].is_nan();
        let is_peak = is_max && {
            let avg_window = &x[n.saturating_sub(pre_avg)..(n + post_avg).min(len)];
            let mean = avg_window.iter().sum::<f64>() / avg_window.len() as f64;
            x[n] >= mean + delta
        };
        if is_peak {
            peaks.push(n);
            n += wait + 1;
        } else {
            n += 1;
        }
    }
    peaks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peak_pick_defaults_follow_librosa_table() {
        // 0.03·16000 = 480 // 512 = 0; 0.10·16000 = 1600 // 512 = 3.
        let p = PeakPickParams::for_sample_rate(16_000);
        assert_eq!(
            (p.pre_max, p.post_max, p.pre_avg, p.post_avg, p.wait),
            (0, 1, 3, 4, 0)
        );
        // 0.03·22050 = 661.5 // 512 = 1; 0.10·22050 = 2205 // 512 = 4.
        let p = PeakPickParams::for_sample_rate(22_050);
        assert_eq!(
            (p.pre_max, p.post_max, p.pre_avg, p.post_avg, p.wait),
            (1, 1, 4, 5, 1)
        );
        // 0.03·44100 = 1323 // 512 = 2; 0.10·44100 = 4410 // 512 = 8.
        let p = PeakPickParams::for_sample_rate(44_100);
        assert_eq!(
            (p.pre_max, p.post_max, p.pre_avg, p.post_avg, p.wait),
            (2, 1, 8, 9, 2)
        );
        assert_eq!(p.delta, 0.07);
    }

    #[test]
    fn py_floor_div_matches_python() {
        // Python: 480.0 // 512 == 0.0, 1600.0 // 512 == 3.0, 1.0 // 0.1 == 9.0
        // (1.0 / 0.1 rounds to 10.0, floor division does not).
        assert_eq!(py_floor_div(480.0, 512.0), 0.0);
        assert_eq!(py_floor_div(1600.0, 512.0), 3.0);
        assert_eq!(py_floor_div(1024.0, 512.0), 2.0);
        assert_eq!(py_floor_div(1.0, 0.1), 9.0);
    }

    #[test]
    fn peak_pick_hand_vector_16k_parameters() {
        // pre_max 0, post_max 1, pre_avg 3, post_avg 4, delta 0.07, wait 0.
        let x = [0.0, 0.0, 0.0, 0.5, 0.6, 0.1, 0.0, 0.0, 0.08, 0.0];
        // n=3: mean(x[0..7]) = 1.2/7 = 0.1714, 0.5 >= 0.2414 → peak.
        // n=4: mean(x[1..8]) = 1.2/7, 0.6 >= 0.2414 → peak (consecutive, wait 0).
        // n=5: mean(x[2..9]) = 1.28/7 = 0.1829, 0.1 < 0.2529 → no.
        // n=8: mean(x[5..10]) = 0.18/5 = 0.036, 0.08 < 0.106 → no.
        assert_eq!(peak_pick(&x, 0, 1, 3, 4, 0.07, 0), vec![3, 4]);
    }

    #[test]
    fn peak_pick_max_window_and_wait() {
        let x = [0.0, 0.9, 1.0, 0.0, 0.0, 0.8, 0.0, 0.7, 0.0, 0.0];
        // Checked against librosa.util.peak_pick. pre_max 1, post_max 1, pre_avg 4,
        // post_avg 5, wait 1:
        // n=1: max of x[0..2] = 0.9 ✓; mean x[0..6] = 2.7/6 = 0.45, 0.9 >= 0.52 ✓ → peak;
        //      wait 1 skips n=2 although x[2] is larger (greedy, as librosa).
        // n=5: max of x[4..6] ✓; mean x[1..10] = 3.4/9 = 0.378, 0.8 >= 0.448 ✓ → peak; skip 6.
        // n=7: max of x[6..8] ✓; mean x[3..10] = 1.5/7 = 0.214, 0.7 >= 0.284 ✓ → peak.
        assert_eq!(peak_pick(&x, 1, 1, 4, 5, 0.07, 1), vec![1, 5, 7]);
        // wait 0: n=2 is also the max of its window x[1..3] and clears its mean.
        assert_eq!(peak_pick(&x, 1, 1, 4, 5, 0.07, 0), vec![1, 2, 5, 7]);
        // post_max 2: n=1 loses to x[2] in its window x[0..3].
        assert_eq!(peak_pick(&x, 1, 2, 4, 5, 0.07, 0), vec![2, 5, 7]);
    }

    #[test]
    fn peak_pick_first_frame_and_bad_parameters() {
        // Frame 0 is compared with x[..post_max] and x[..post_avg] only.
        let x = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(peak_pick(&x, 3, 1, 3, 4, 0.07, 0), vec![0]);
        assert!(peak_pick(&x, 0, 0, 3, 4, 0.07, 0).is_empty());
        assert!(peak_pick(&x, 0, 1, 3, 0, 0.07, 0).is_empty());
        assert!(peak_pick(&x, 0, 1, 3, 4, -0.1, 0).is_empty());
        assert!(peak_pick(&x, 0, 1, 3, 4, f64::NAN, 0).is_empty());
        assert!(peak_pick(&[], 0, 1, 3, 4, 0.07, 0).is_empty());
        assert!(peak_pick(&[f64::NAN, 1.0], 0, 1, 0, 1, 0.0, 0) == vec![1]);
    }

    #[test]
    fn slaney_mel_scale() {
        assert!((hz_to_mel(1000.0) - 15.0).abs() < 1e-12);
        assert!((hz_to_mel(500.0) - 7.5).abs() < 1e-12);
        // 6400 Hz is 27 mels above 1 kHz by construction.
        assert!((hz_to_mel(6400.0) - 42.0).abs() < 1e-12);
        for hz in [0.0, 123.0, 999.0, 1000.0, 4321.0, 8000.0] {
            assert!((mel_to_hz(hz_to_mel(hz)) - hz).abs() < 1e-9 * (1.0 + hz));
        }
    }

    #[test]
    fn mel_filterbank_is_slaney_normalised() {
        // With norm='slaney' each triangle has area 1 in Hz: peak 2/(hi−lo) over a
        // base of (hi−lo). Summing weights × bin width (7.8125 Hz at 16 kHz)
        // approximates that area; narrow low bands are sampled coarsely.
        let bands = mel_filterbank(16_000);
        assert_eq!(bands.len(), N_MELS);
        for band in &bands[20..] {
            let area: f64 = band.weights.iter().sum::<f64>() * 7.8125;
            assert!((area - 1.0).abs() < 0.05, "area {area}");
        }
        assert!(bands.iter().all(|b| !b.weights.is_empty()));
    }

    #[test]
    fn empty_and_degenerate_input() {
        assert!(onset_strength(&[], 16_000).is_empty());
        assert!(onset_frames(&[], 16_000).is_empty());
        assert!(onset_strength(&[0.1; 100], 0).is_empty());
        assert!(onset_strength(&[0.0, f32::NAN, 0.0], 16_000).is_empty());
        assert!(onset_times(&[0.0, f32::INFINITY], 16_000).is_empty());
        // Shorter than a hop: one frame, which is one of the three leading zeros.
        assert_eq!(onset_strength(&[0.5; 300], 16_000), vec![0.0]);
        assert!(onset_frames(&[0.5; 300], 16_000).is_empty());
        // Silence: a flat envelope has nothing to pick.
        let silence = vec![0.0_f32; 16_000];
        assert_eq!(onset_strength(&silence, 16_000).len(), 1 + 16_000 / 512);
        assert!(onset_frames(&silence, 16_000).is_empty());
    }

    #[test]
    fn frame_count_is_one_plus_len_over_hop() {
        for len in [1, 511, 512, 513, 2047, 2048, 5000] {
            let y: Vec<f32> = (0..len).map(|i| ((i as f32) * 0.37).sin()).collect();
            assert_eq!(onset_strength(&y, 16_000).len(), 1 + len / 512, "len {len}");
        }
    }

    /// xorshift64 white noise in [−1, 1), deterministic.
    fn noise(len: usize, mut state: u64) -> Vec<f32> {
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                ((state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0) as f32
            })
            .collect()
    }

    /// 1.5 s at 16 kHz: a quiet 440 Hz tone with three 50-ms noise bursts at
    /// 0.25, 0.70 and 1.10 s (samples 4000, 11200, 17600).
    fn burst_clip() -> Vec<f32> {
        let sr = 16_000.0_f64;
        let hiss = noise(24_000, 0x9E37_79B9_7F4A_7C15);
        (0..24_000)
            .map(|i| {
                let t = i as f64 / sr;
                let mut v = 0.02 * (2.0 * std::f64::consts::PI * 440.0 * t).sin();
                for onset in [4_000usize, 11_200, 17_600] {
                    if i >= onset && i < onset + 800 {
                        v += 0.5 * f64::from(hiss[i]);
                    }
                }
                v as f32
            })
            .collect()
    }

    #[test]
    fn bursts_are_found_where_they_start() {
        let y = burst_clip();
        let times = onset_times(&y, 16_000);
        // Each burst is reported within two hops (64 ms) of its start, possibly
        // twice in a row (16 kHz defaults have no wait), and nothing else.
        assert!(!times.is_empty());
        for t in &times {
            assert!(
                [0.25, 0.70, 1.10].iter().any(|b| (t - b).abs() <= 0.065),
                "spurious onset at {t} s in {times:?}"
            );
        }
        for b in [0.25, 0.70, 1.10] {
            assert!(
                times.iter().any(|t| (t - b).abs() <= 0.065),
                "missed {b} s in {times:?}"
            );
        }
    }

    #[test]
    fn burst_clip_matches_librosa() {
        // Expected values from scripts/oracle_onsets.py (librosa 0.11.0) on
        // burst_clip() written as a float32 WAV; the envelope agrees to float32
        // rounding.
        let y = burst_clip();
        let env = onset_strength(&y, 16_000);
        let expected_frames: Vec<usize> = EXPECTED_FRAMES.to_vec();
        assert_eq!(onset_frames(&y, 16_000), expected_frames);
        assert_eq!(env.len(), EXPECTED_ENVELOPE.len());
        for (t, (a, b)) in env.iter().zip(EXPECTED_ENVELOPE).enumerate() {
            assert!((a - b).abs() < 1e-4, "frame {t}: {a} vs {b}");
        }
    }

    /// librosa 0.11.0 `onset_detect` on `burst_clip()`: the first burst (sample
    /// 4000, frame 7.8) gives frames 8 and 9, the second (frame 21.9) frame 23,
    /// the third (frame 34.4) frames 35 and 36.
    const EXPECTED_FRAMES: [usize; 5] = [8, 9, 23, 35, 36];

    /// librosa 0.11.0 `onset_strength` on `burst_clip()`, 47 frames, rounded to 6 decimals.
    #[rustfmt::skip]
    const EXPECTED_ENVELOPE: [f64; 47] = [
        0.000000, 0.000000, 0.000000, 0.046386, 0.002511, 0.000062,
        0.000032, 0.000084, 20.908432, 39.097172, 9.481033, 1.172854,
        0.000000, 0.000000, 0.000554, 0.000000, 0.000089, 0.000095,
        0.000013, 0.000066, 0.000082, 0.000021, 13.249335, 46.770092,
        9.811570, 1.256518, 0.000000, 0.000000, 0.000008, 0.000105,
        0.000062, 0.000032, 0.000084, 0.000059, 0.000026, 46.527279,
        18.728542, 5.038328, 0.082462, 0.000000, 0.000533, 0.000089,
        0.000095, 0.000013, 0.000066, 0.000082, 0.000021,
    ];
}
