//! Motion beats and the beat-consistency (BC) score between motion and audio.
//!
//! This module owns the motion side of BC and the score itself; audio onsets
//! come from elsewhere as times in seconds (for this project, librosa-default
//! onsets of the 16 kHz audio, hop 512). The primitives follow the public
//! reference code exactly:
//!
//! * [`speed`]: per-frame speed of a point with `numpy.gradient` semantics;
//! * [`local_minima`]: `scipy.signal.argrelextrema(v, np.less, order)`;
//! * [`beat_consistency`]: BEAT's `GAHR` score (also EMAGE's BC): for every
//!   audio onset the nearest motion beat, `exp(−d² / 2σ²)`, averaged over onsets.
//!
//! The paper we reproduce does not say how it computes BC at 15 fps, so the
//! convenience layer ([`motion_beat_frames`], [`motion_beats_s`], [`bc_wrists`])
//! fixes these choices:
//!
//! * **Joints: the two wrists, scored separately and averaged** — EMAGE scores
//!   each joint against the audio and averages over joints; it does not merge
//!   the joints' beats into one list (merging would let either hand "cover" an
//!   onset and inflate the score).
//! * **Motion beats: speed minima of order [`ORDER`] = 4 frames** (±0.27 s at
//!   15 fps), close to EMAGE's order 7 at 30 fps (±0.23 s); BEAT's order 2
//!   (±0.13 s at 15 fps) is tied to its rotation-difference speed of the
//!   right arm only.
//! * **Speed mask: a minimum counts only where the speed exceeds `threshold` ×
//!   that wrist's mean speed over the trajectory passed in** (the clip or
//!   window); [`SPEED_THRESHOLD`] = 0.3 is EMAGE's value. EMAGE divides by
//!   each joint's training-set mean speed, which a metric on one clip does
//!   not have; the trajectory's own mean keeps the mask unit-free and drops
//!   the minima where the hand is nearly still relative to its own motion
//!   (rest poses, jitter). The mask
//!   is tested at the minimum's own frame (EMAGE's code tests an offset frame,
//!   a bug not replicated). A threshold of 0 disables the mask.
//! * **σ = [`SIGMA_S`] = 0.3 s**, as in both BEAT and EMAGE.
//! * Speed uses central differences (`numpy.gradient`), as EMAGE; BEAT's
//!   forward differences shift beats by half a frame.
//!
//! Times on both sides start at 0 at the first frame / first sample of the
//! clip. Trimming (EMAGE drops 2 s at both ends) and the length-weighted
//! average over clips are the caller's.

/// Neighbourhood of a motion beat, in frames on each side ([`local_minima`]'s
/// `order`): about 0.27 s at 15 fps, EMAGE's time scale.
pub const ORDER: usize = 4;

/// Width of the Gaussian in [`beat_consistency`], in seconds (BEAT and EMAGE).
pub const SIGMA_S: f64 = 0.3;

/// Default speed mask of [`motion_beats_s`]: a speed minimum is a beat only if
/// the speed there exceeds this fraction of the trajectory's mean speed.
pub const SPEED_THRESHOLD: f64 = 0.3;

/// Indices `i` (ascending) that are strict local minima of `v`, with
/// `scipy.signal.argrelextrema(v, np.less, order=order)` semantics: `v[i] <
/// v[j]` for every `j` within `order` of `i`, indices past either end clipped
/// to the end sample. So the first and last samples are never minima, nor is
/// any sample of a plateau, nor a NaN or a sample next to a NaN within `order`.
///
/// `order == 0` (which scipy rejects) and `v` shorter than 3 give no minima.
pub fn local_minima(v: &[f64], order: usize) -> Vec<usize> {
    let n = v.len();
    if order == 0 || n < 3 {
        return Vec::new();
    }
    (1..n - 1)
        .filter(|&i| {
            (1..=order).all(|s| {
                let before = v[i.saturating_sub(s)];
                let after = v[(i + s).min(n - 1)];
                v[i] < before && v[i] < after
            })
        })
        .collect()
}

/// Speed of one point trajectory per frame (length-units per second), given
/// `positions` as `(frames, 3)` in any length unit sampled at `fps` frames per
/// second. The velocity follows `numpy.gradient(positions, 1 / fps, axis=0)`:
/// one-sided first differences at the first and last frame, central
/// differences `(p[t+1] − p[t−1]) · fps / 2` inside; the speed is its L2 norm.
///
/// Fewer than 2 frames, or an `fps` that is not finite and positive, gives all
/// zeros (one per frame).
pub fn speed(positions: &[[f64; 3]], fps: f64) -> Vec<f64> {
    let n = positions.len();
    if n < 2 || !(fps.is_finite() && fps > 0.0) {
        return vec![0.0; n];
    }
    let norm = |a: &[f64; 3], b: &[f64; 3], scale: f64| {
        let d: [f64; 3] = std::array::from_fn(|k| (a[k] - b[k]) * scale);
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    (0..n)
        .map(|t| match t {
            0 => norm(&positions[1], &positions[0], fps),
            t if t == n - 1 => norm(&positions[t], &positions[t - 1], fps),
            t => norm(&positions[t + 1], &positions[t - 1], fps / 2.0),
        })
        .collect()
}

/// BEAT's `GAHR` beat-consistency score, in `[0, 1]`: for every audio onset
/// `b`, `exp(−min_a (a − b)² / (2 σ²))` over the motion beats `a`, averaged
/// over the audio onsets. All times in seconds; neither list needs sorting.
///
/// `None` when the score is undefined: no (finite) audio onsets, or `sigma_s`
/// not finite and positive. No motion beats gives `Some(0.0)` (every onset's
/// nearest beat is infinitely far). Non-finite times are ignored on both sides.
pub fn beat_consistency(
    motion_beats_s: &[f64],
    audio_onsets_s: &[f64],
    sigma_s: f64,
) -> Option<f64> {
    if !(sigma_s.is_finite() && sigma_s > 0.0) {
        return None;
    }
    let mut beats: Vec<f64> = motion_beats_s
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    beats.sort_by(f64::total_cmp);
    let onsets: Vec<f64> = audio_onsets_s
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .collect();
    if onsets.is_empty() {
        return None;
    }
    let two_var = 2.0 * sigma_s * sigma_s;
    let total: f64 = onsets
        .iter()
        .map(|&b| {
            // The nearest beat is one of the two around b's insertion point.
            let i = beats.partition_point(|&a| a < b);
            let after = beats.get(i).map(|a| a - b);
            let before = i.checked_sub(1).map(|j| b - beats[j]);
            match (before, after) {
                (None, None) => 0.0,
                (d1, d2) => {
                    let d = d1.unwrap_or(f64::INFINITY).min(d2.unwrap_or(f64::INFINITY));
                    (-d * d / two_var).exp()
                }
            }
        })
        .sum();
    Some(total / onsets.len() as f64)
}

/// Motion beat frames of one point trajectory (`(frames, 3)`, any length
/// unit), ascending: the [`local_minima`] of order [`ORDER`] of its [`speed`],
/// kept only where that speed is above `threshold` × the trajectory's mean
/// speed (`threshold <= 0` or NaN keeps all minima; [`SPEED_THRESHOLD`] is the
/// default). No frame rate is needed: scaling the speed by a positive constant
/// moves neither its minima nor the relative mask.
///
/// Empty for fewer than 3 frames or a still point.
pub fn motion_beat_frames(positions: &[[f64; 3]], threshold: f64) -> Vec<usize> {
    let v = speed(positions, 1.0);
    let mut minima = local_minima(&v, ORDER);
    if threshold > 0.0 && !v.is_empty() {
        let floor = threshold * v.iter().sum::<f64>() / v.len() as f64;
        minima.retain(|&i| v[i] > floor);
    }
    minima
}

/// [`motion_beat_frames`] as times in seconds from the first frame
/// (`frame / fps`), ascending. Empty also when `fps` is not finite and positive.
pub fn motion_beats_s(positions: &[[f64; 3]], fps: f64, threshold: f64) -> Vec<f64> {
    if !(fps.is_finite() && fps > 0.0) {
        return Vec::new();
    }
    motion_beat_frames(positions, threshold)
        .into_iter()
        .map(|i| i as f64 / fps)
        .collect()
}

/// BC of a pair of wrist trajectories against audio onsets: the
/// [`beat_consistency`] (σ = [`SIGMA_S`]) of each wrist's [`motion_beats_s`]
/// with the onsets, averaged over the two wrists (EMAGE averages BC over
/// joints). `left` and `right` are `(frames, 3)` positions in any length unit
/// at `fps`; `audio_onsets_s` are in seconds from the clip's first frame;
/// `threshold` is the speed mask of [`motion_beats_s`].
///
/// `None` when there are no audio onsets (BC is undefined). A wrist without
/// motion beats scores 0.
pub fn bc_wrists(
    left: &[[f64; 3]],
    right: &[[f64; 3]],
    fps: f64,
    audio_onsets_s: &[f64],
    threshold: f64,
) -> Option<f64> {
    let l = beat_consistency(
        &motion_beats_s(left, fps, threshold),
        audio_onsets_s,
        SIGMA_S,
    )?;
    let r = beat_consistency(
        &motion_beats_s(right, fps, threshold),
        audio_onsets_s,
        SIGMA_S,
    )?;
    Some(0.5 * (l + r))
}

#[cfg(test)]
mod tests {
    use super::*;

    const V: [f64; 15] = [5., 3., 4., 2., 2., 6., 1., 7., 8., 0.5, 9., 3., 3.5, 3., 4.];

    #[test]
    fn argrelextrema_reference_vector() {
        // scipy.signal.argrelextrema(V, np.less, order=k)[0]
        assert_eq!(local_minima(&V, 1), vec![1, 6, 9, 11, 13]);
        assert_eq!(local_minima(&V, 2), vec![6, 9]);
    }

    #[test]
    fn argrelextrema_edges_plateaus_and_degenerate_orders() {
        // Ends are compared with themselves under clip mode, so never minima.
        assert!(local_minima(&[0.0, 1.0, 2.0, 1.0, 0.0], 1).is_empty());
        // A two-sample plateau is not a strict minimum (V[3] == V[4] == 2 above).
        assert!(!local_minima(&V, 1).contains(&3));
        // An order wider than the signal clips to the ends: 1 < 5 and 1 < 4.
        assert_eq!(local_minima(&[5.0, 1.0, 4.0], 10), vec![1]);
        assert!(local_minima(&V, 0).is_empty());
        assert!(local_minima(&[1.0, 0.0], 1).is_empty());
        assert!(local_minima(&[], 3).is_empty());
        // NaN compares false: neither it nor its neighbours are minima.
        assert_eq!(
            local_minima(&[3.0, 1.0, f64::NAN, 1.0, 3.0, 0.0, 3.0], 1),
            vec![5]
        );
    }

    #[test]
    fn gahr_reference_vector() {
        // Each onset's nearest beat: 0.12→0.1 (0.02), 0.8→0.5 (0.3), 1.25→1.2
        // (0.05), 2.6→2.0 (0.6); mean of exp(−d²/0.18) = 0.6814633262.
        let bc = beat_consistency(&[0.1, 0.5, 1.2, 2.0], &[0.12, 0.8, 1.25, 2.6], 0.3).unwrap();
        assert!((bc - 0.6814633262).abs() < 1e-9, "{bc}");
        // Order of the inputs does not matter.
        let bc2 = beat_consistency(&[2.0, 1.2, 0.1, 0.5], &[2.6, 0.12, 1.25, 0.8], 0.3).unwrap();
        assert!((bc - bc2).abs() < 1e-15);
    }

    #[test]
    fn gahr_edge_cases() {
        assert_eq!(beat_consistency(&[0.1], &[], 0.3), None);
        assert_eq!(beat_consistency(&[0.1], &[f64::NAN], 0.3), None);
        assert_eq!(beat_consistency(&[], &[0.5, 1.0], 0.3), Some(0.0));
        assert_eq!(beat_consistency(&[0.5], &[0.5], 0.0), None);
        assert_eq!(beat_consistency(&[0.5], &[0.5], f64::NAN), None);
        assert_eq!(beat_consistency(&[0.5, f64::NAN], &[0.5], 0.3), Some(1.0));
        // Onsets before the first and after the last beat use the one-sided neighbour.
        let bc = beat_consistency(&[1.0], &[0.7, 1.3], 0.3).unwrap();
        assert!((bc - (-0.5_f64).exp()).abs() < 1e-12);
    }

    #[test]
    fn gradient_matches_numpy_by_hand() {
        // x = t² per frame, z steps 0,0,3,3; fps 10 (dt 0.1).
        // np.gradient(x, 0.1) = [10, 20, 40, 50], np.gradient(z, 0.1) = [0, 15, 15, 0]
        // → speed [10, 25, √1825, 50].
        let p = [
            [0.0, 7.0, 0.0],
            [1.0, 7.0, 0.0],
            [4.0, 7.0, 3.0],
            [9.0, 7.0, 3.0],
        ];
        let s = speed(&p, 10.0);
        let expected = [10.0, 25.0, 1825.0_f64.sqrt(), 50.0];
        for (a, b) in s.iter().zip(expected) {
            assert!((a - b).abs() < 1e-12, "{s:?}");
        }
        // Two frames: both ends use the one difference.
        assert_eq!(speed(&p[..2], 10.0), vec![10.0, 10.0]);
        assert_eq!(speed(&p[..1], 10.0), vec![0.0]);
        assert!(speed(&[], 10.0).is_empty());
        assert_eq!(speed(&p, 0.0), vec![0.0; 4]);
        assert_eq!(speed(&p, f64::NAN), vec![0.0; 4]);
    }

    /// A point moving along x with speed 1 − 0.5 cos(2π(t − shift)): speed
    /// minima (0.5, above the 0.3 × mean mask) at t = shift + k seconds.
    fn pulsing(frames: usize, fps: f64, shift_s: f64) -> Vec<[f64; 3]> {
        let tau = 2.0 * std::f64::consts::PI;
        (0..frames)
            .map(|i| {
                let t = i as f64 / fps - shift_s;
                [t - 0.5 * (tau * t).sin() / tau, 0.0, 0.0]
            })
            .collect()
    }

    #[test]
    fn beats_sit_on_speed_minima() {
        let beats = motion_beats_s(&pulsing(150, 15.0, 0.0), 15.0, SPEED_THRESHOLD);
        let expected: Vec<f64> = (1..10).map(f64::from).collect();
        assert_eq!(beats.len(), expected.len(), "{beats:?}");
        for (a, b) in beats.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-9, "{beats:?}");
        }
    }

    #[test]
    fn beat_frames_ignore_the_frame_rate() {
        let p = pulsing(150, 15.0, 0.0);
        assert_eq!(
            motion_beat_frames(&p, SPEED_THRESHOLD),
            vec![15, 30, 45, 60, 75, 90, 105, 120, 135]
        );
        assert!(motion_beats_s(&p, 0.0, SPEED_THRESHOLD).is_empty());
        assert!(motion_beats_s(&p, f64::INFINITY, SPEED_THRESHOLD).is_empty());
        assert!(motion_beat_frames(&p[..2], 0.0).is_empty());
    }

    #[test]
    fn speed_mask_drops_near_still_minima() {
        // Speed 1 − cos: minima are ≈ 0, below 0.3 × mean (≈ 0.3).
        let tau = 2.0 * std::f64::consts::PI;
        let p: Vec<[f64; 3]> = (0..150)
            .map(|i| {
                let t = i as f64 / 15.0;
                [0.0, t - (tau * t).sin() / tau, 0.0]
            })
            .collect();
        assert_eq!(motion_beats_s(&p, 15.0, 0.0).len(), 9);
        assert!(motion_beats_s(&p, 15.0, SPEED_THRESHOLD).is_empty());
        assert!(motion_beats_s(&p, 15.0, f64::NAN).len() == 9);
    }

    #[test]
    fn aligned_motion_beats_shifted_motion() {
        // 30 fps so that 0.5 s is a whole number of frames (at 15 fps the
        // shifted minima would fall between two equal-speed frames).
        let onsets: Vec<f64> = (1..10).map(f64::from).collect();
        let aligned = pulsing(300, 30.0, 0.0);
        let shifted = pulsing(300, 30.0, 0.5);
        let good = bc_wrists(&aligned, &aligned, 30.0, &onsets, SPEED_THRESHOLD).unwrap();
        let bad = bc_wrists(&shifted, &shifted, 30.0, &onsets, SPEED_THRESHOLD).unwrap();
        // Aligned: every onset has a beat on it (BC 1). Shifted by 0.5 s: every
        // onset is 0.5 s from a beat, exp(−0.25 / 0.18) ≈ 0.249.
        assert!((good - 1.0).abs() < 1e-9, "{good}");
        assert!((bad - (-0.25_f64 / 0.18).exp()).abs() < 1e-9, "{bad}");
        assert!(good > bad);
        // Averaging over wrists: one aligned, one shifted.
        let mixed = bc_wrists(&aligned, &shifted, 30.0, &onsets, SPEED_THRESHOLD).unwrap();
        assert!((mixed - 0.5 * (good + bad)).abs() < 1e-12);
    }

    #[test]
    fn at_15_fps_beats_on_the_onsets_score_above_the_motion_half_a_second_late() {
        // 0.5 s is 7.5 frames at 15 fps, so the motion's beat times are
        // shifted rather than its frames.
        let onsets: Vec<f64> = (1..10).map(f64::from).collect();
        let beats = motion_beats_s(&pulsing(150, 15.0, 0.0), 15.0, SPEED_THRESHOLD);
        let late: Vec<f64> = beats.iter().map(|t| t + 0.5).collect();
        let good = beat_consistency(&beats, &onsets, SIGMA_S).unwrap();
        let bad = beat_consistency(&late, &onsets, SIGMA_S).unwrap();
        assert!((good - 1.0).abs() < 1e-9, "{good}");
        assert!((bad - (-0.25_f64 / 0.18).exp()).abs() < 1e-9, "{bad}");
    }

    #[test]
    fn bc_wrists_degenerate_inputs() {
        let aligned = pulsing(150, 15.0, 0.0);
        assert_eq!(
            bc_wrists(&aligned, &aligned, 15.0, &[], SPEED_THRESHOLD),
            None
        );
        let still = vec![[1.0, 2.0, 3.0]; 150];
        assert_eq!(
            bc_wrists(&still, &still, 15.0, &[1.0], SPEED_THRESHOLD),
            Some(0.0)
        );
        assert_eq!(bc_wrists(&[], &[], 15.0, &[1.0], 0.0), Some(0.0));
    }
}
