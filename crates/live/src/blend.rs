//! Moves between two joint configurations within the velocity limits: the
//! way in from the neutral pose to the first gesture pose, and the way back.
//!
//! The path is the straight line in joint space (inside the joint ranges,
//! which are a box, when both ends are) timed by smoothstep s(u) = 3u² − 2u³,
//! which starts and ends at rest. Its steepest slope is 1.5, so n ticks
//! with 1.5·|Δq_j| ≤ n·v_j/rate keep every step within joint j's velocity
//! limit v_j; a chord of s is never steeper than its steepest tangent.

/// smoothstep on [0, 1].
fn smoothstep(u: f64) -> f64 {
    u * u * (3.0 - 2.0 * u)
}

/// Ticks a blend from `from` to `to` takes at `rate_hz`: at least
/// `min_s` seconds, and enough that no joint outruns `velocity`.
pub fn ticks(from: &[f64], to: &[f64], velocity: &[f64], rate_hz: f64, min_s: f64) -> usize {
    let slowest = from
        .iter()
        .zip(to)
        .zip(velocity)
        .map(|((a, b), v)| 1.5 * (b - a).abs() * rate_hz / v)
        .fold(0.0, f64::max);
    // The margin absorbs rounding in the products above.
    let by_speed = (slowest * (1.0 + 1e-9)).ceil();
    let by_time = (min_s * rate_hz).ceil();
    by_speed.max(by_time).max(1.0) as usize
}

/// Configuration `i` of `n` on the way from `from` to `to`: `from` at 0,
/// `to` at `n`.
pub fn at(from: &[f64], to: &[f64], i: usize, n: usize, out: &mut Vec<f64>) {
    let s = smoothstep(i as f64 / n as f64);
    out.clear();
    out.extend(from.iter().zip(to).map(|(a, b)| a + s * (b - a)));
    if i == n {
        // Exactly the end, not a rounding of it.
        out.copy_from_slice(to);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_blend_stays_within_the_velocity_limits_and_ends_exactly() {
        let from = [0.0, 1.0, -2.0];
        let to = [1.5, 1.0, 0.7];
        let velocity = [2.0, 1.0, 0.7];
        let rate = 50.0;
        let n = ticks(&from, &to, &velocity, rate, 0.2);
        // Joint 2 sets the pace: 1.5 · 2.7 rad · 50 Hz / (0.7 rad/s) = 289.3 ticks.
        assert_eq!(n, 290);
        let mut q = Vec::new();
        let mut last = from.to_vec();
        for i in 1..=n {
            at(&from, &to, i, n, &mut q);
            for j in 0..3 {
                assert!(
                    (q[j] - last[j]).abs() <= velocity[j] / rate,
                    "tick {i} joint {j}"
                );
            }
            last.clone_from(&q);
        }
        assert_eq!(last, to);
        at(&from, &to, 0, n, &mut q);
        assert_eq!(q, from);
    }

    #[test]
    fn a_short_way_still_takes_the_minimum_time() {
        assert_eq!(ticks(&[0.0], &[0.001], &[1.0], 50.0, 0.5), 25);
        assert_eq!(ticks(&[0.0], &[0.0], &[1.0], 50.0, 0.0), 1);
    }
}
