//! The motion metrics of `docs/data-contract.md`, defined once: Violation (how far the
//! wrists leave a workspace box) and Jerk (the third difference of the wrist
//! trajectories). `sample` reports them, `eval` reuses them, and `retarget`
//! measures robot wrists with the same box distance.
//!
//! Wrist trajectories are frames × 6 (left xyz, right xyz) in metres, in
//! the frame the box is given in; boxes are (lx, ux, ly, uy, lz, uz) in
//! arm lengths (0.69 m), torso-centred, as on the command line.

use crate::skeleton::ARM_LENGTH_M;

/// Motion frames per second everywhere after `unify`.
pub const FPS: f64 = 15.0;

/// Euclidean distance from `point` to the box [lower, upper] (0 inside):
/// ‖max(lower − p, 0) + max(p − upper, 0)‖.
pub fn box_distance(point: [f64; 3], lower: [f64; 3], upper: [f64; 3]) -> f64 {
    (0..3)
        .map(|a| (lower[a] - point[a]).max(point[a] - upper[a]).max(0.0))
        .map(|d| d * d)
        .sum::<f64>()
        .sqrt()
}

/// A normalised box's (lower, upper) corners in metres; the bounds are taken
/// as they are (a window's envelope is a box by construction).
pub fn box_corners_m(workspace: &[f64; 6]) -> ([f64; 3], [f64; 3]) {
    let corner = |offset: usize| std::array::from_fn(|a| workspace[2 * a + offset] * ARM_LENGTH_M);
    (corner(0), corner(1))
}

/// The Violation of a window: the largest distance of either wrist from
/// `workspace` over the frames of `wrists_m`, in cm.
pub fn violation_cm(wrists_m: &[f64], workspace: &[f64; 6]) -> f64 {
    let (lower, upper) = box_corners_m(workspace);
    wrists_m
        .chunks_exact(3)
        .map(|p| box_distance([p[0], p[1], p[2]], lower, upper))
        .fold(0.0, f64::max)
        * 100.0
}

/// The Jerk of a wrist trajectory: the mean over frames t ≥ `from`
/// (and t ≥ 3) and both wrists of ‖p[t] − 3p[t−1] + 3p[t−2] − p[t−3]‖ · 15³,
/// in cm/s³. Backward differences let a window's target frames (from = 4)
/// use its history frames, so a seam between windows counts. `None` when
/// no frame qualifies.
pub fn jerk_cm_s3(wrists_m: &[f64], from: usize) -> Option<f64> {
    let frames = wrists_m.len() / 6;
    let first = from.max(3);
    if first >= frames {
        return None;
    }
    let at = |t: usize, i: usize| wrists_m[6 * t + i];
    let mut sum = 0.0;
    for t in first..frames {
        for wrist in 0..2 {
            let third: f64 = (0..3)
                .map(|a| {
                    let i = 3 * wrist + a;
                    at(t, i) - 3.0 * at(t - 1, i) + 3.0 * at(t - 2, i) - at(t - 3, i)
                })
                .map(|d| d * d)
                .sum();
            sum += third.sqrt();
        }
    }
    Some(sum / (2 * (frames - first)) as f64 * FPS.powi(3) * 100.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trajectory(frames: usize, wrist: impl Fn(f64) -> [f64; 6]) -> Vec<f64> {
        (0..frames).flat_map(|t| wrist(t as f64)).collect()
    }

    #[test]
    fn violation_is_the_largest_distance_outside_the_box() {
        // Box ±0.5 arm lengths on every axis: ±0.345 m.
        let workspace = [-0.5, 0.5, -0.5, 0.5, -0.5, 0.5];
        let inside = trajectory(30, |t| [0.1, 0.0, 0.3, -0.2, 0.01 * t, 0.0]);
        assert_eq!(violation_cm(&inside, &workspace), 0.0);
        // The right wrist leaves by 3 cm in x and 4 cm in z at frame 10
        // only: a 5 cm violation, whatever the other frames do.
        let out = trajectory(30, |t| {
            let (x, z) = if t == 10.0 {
                (0.375, 0.385)
            } else {
                (0.0, 0.0)
            };
            [0.0, 0.0, 0.0, x, 0.0, z]
        });
        assert!((violation_cm(&out, &workspace) - 5.0).abs() < 1e-9);
        // Below the lower bound counts the same way.
        let low = trajectory(3, |_| [0.0, -0.345 - 0.02, 0.0, 0.0, 0.0, 0.0]);
        assert!((violation_cm(&low, &workspace) - 2.0).abs() < 1e-9);
    }

    #[test]
    fn jerk_of_a_cubic_is_its_constant_third_difference() {
        // p(t) = c t³ (t in frames): Δ³p = 6c per frame³, so ‖j‖ = 6c·15³ m/s³.
        let c = 1e-4;
        let cubic = trajectory(34, |t| [c * t * t * t, 0.0, 0.0, 0.0, 0.0, 0.0]);
        // The left wrist has jerk 6c·3375·100 cm/s³, the still right wrist 0.
        let expected = 6.0 * c * 3375.0 * 100.0 / 2.0;
        let jerk = jerk_cm_s3(&cubic, 4).unwrap();
        assert!((jerk - expected).abs() < 1e-9 * expected, "{jerk}");
        // A quadratic (constant acceleration) has no jerk.
        let quadratic = trajectory(34, |t| [0.0, 0.01 * t * t, 0.0, 0.02 * t, 0.0, 0.0]);
        assert!(jerk_cm_s3(&quadratic, 4).unwrap() < 1e-9);
    }

    #[test]
    fn jerk_counts_a_seam_through_the_backward_difference() {
        // Still, then a 1 cm step of the right wrist's y at frame 5. For
        // s[t] = H(t − 5), s[t] − 3s[t−1] + 3s[t−2] − s[t−3] is 1 at t = 5,
        // −2 at 6, 1 at 7 and 0 elsewhere: 4 cm in all over frames 4..12
        // (8 frames × 2 wrists).
        let step = trajectory(12, |t| {
            [0.0, 0.0, 0.0, 0.0, if t >= 5.0 { 0.01 } else { 0.0 }, 0.0]
        });
        let jerk = jerk_cm_s3(&step, 4).unwrap();
        let expected = 4.0 * 3375.0 / (2.0 * 8.0);
        assert!((jerk - expected).abs() < 1e-9, "{jerk} vs {expected}");
        assert!(jerk_cm_s3(&step, 12).is_none());
    }

    #[test]
    fn box_distance_is_zero_on_the_boundary() {
        let d = box_distance([1.0, 0.0, 0.0], [-1.0; 3], [1.0; 3]);
        assert_eq!(d, 0.0);
        let d = box_distance([2.0, -3.0, 0.0], [-1.0; 3], [1.0; 3]);
        assert!((d - 5f64.sqrt()).abs() < 1e-12);
    }
}
