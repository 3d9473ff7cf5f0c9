//! Distance between capsules: the closest points of two segments (the
//! clamped parametric method of Ericson, *Real-Time Collision Detection*
//! §5.1.9), less the radii.

use nalgebra::Vector3;

/// The closest points of segments [a0, a1] and [b0, b1]: their parameters
/// (0 at the first end, 1 at the second) and positions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    pub s: f64,
    pub t: f64,
    pub on_a: Vector3<f64>,
    pub on_b: Vector3<f64>,
}

impl Closest {
    /// Distance between the two points, metres.
    pub fn distance(&self) -> f64 {
        (self.on_b - self.on_a).norm()
    }
}

/// Closest points of two segments; a degenerate segment (a point) is fine.
pub fn closest(
    a0: &Vector3<f64>,
    a1: &Vector3<f64>,
    b0: &Vector3<f64>,
    b1: &Vector3<f64>,
) -> Closest {
    // Segments shorter than this are treated as points.
    const POINT: f64 = 1e-18;
    let d1 = a1 - a0;
    let d2 = b1 - b0;
    let r = a0 - b0;
    let (aa, ee, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t) = if aa <= POINT && ee <= POINT {
        (0.0, 0.0)
    } else if aa <= POINT {
        (0.0, (f / ee).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if ee <= POINT {
            ((-c / aa).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = aa * ee - b * b;
            // Parallel segments: any s works; take 0 and let t follow.
            let mut s = if denom > 0.0 {
                ((b * f - c * ee) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / ee;
            if t < 0.0 {
                t = 0.0;
                s = (-c / aa).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / aa).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    Closest {
        s,
        t,
        on_a: a0 + d1 * s,
        on_b: b0 + d2 * t,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
        Vector3::new(x, y, z)
    }

    /// Brute force over a fine grid of both parameters.
    fn brute(a0: &Vector3<f64>, a1: &Vector3<f64>, b0: &Vector3<f64>, b1: &Vector3<f64>) -> f64 {
        let n = 400;
        let mut best = f64::INFINITY;
        for i in 0..=n {
            let p = a0 + (a1 - a0) * (i as f64 / n as f64);
            for j in 0..=n {
                let q = b0 + (b1 - b0) * (j as f64 / n as f64);
                best = best.min((p - q).norm());
            }
        }
        best
    }

    #[test]
    fn crossing_segments_meet_at_their_crossing() {
        // x-axis segment and a y-parallel one 0.5 above it, crossing at x = 0.3.
        let c = closest(
            &v(0., 0., 0.),
            &v(1., 0., 0.),
            &v(0.3, -1., 0.5),
            &v(0.3, 1., 0.5),
        );
        assert!((c.s - 0.3).abs() < 1e-12 && (c.t - 0.5).abs() < 1e-12);
        assert!((c.distance() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn parallel_and_end_cases_agree_with_brute_force() {
        let cases = [
            // parallel, overlapping
            (
                v(0., 0., 0.),
                v(1., 0., 0.),
                v(0.5, 0.2, 0.),
                v(1.5, 0.2, 0.),
            ),
            // parallel, disjoint: nearest ends 1 → 2 at distance √(1+0.04)
            (v(0., 0., 0.), v(1., 0., 0.), v(2., 0.2, 0.), v(3., 0.2, 0.)),
            // end to interior
            (
                v(0., 0., 0.),
                v(0., 0., 1.),
                v(-1., 0.3, 2.),
                v(1., 0.3, 2.),
            ),
            // a point against a segment
            (
                v(0.2, 0.4, 0.1),
                v(0.2, 0.4, 0.1),
                v(0., 0., 0.),
                v(1., 0., 0.),
            ),
            // skew
            (
                v(0.1, -0.3, 0.2),
                v(0.7, 0.5, -0.4),
                v(-0.2, 0.6, 0.9),
                v(0.4, -0.1, 0.3),
            ),
        ];
        for (a0, a1, b0, b1) in cases {
            let c = closest(&a0, &a1, &b0, &b1);
            // The grid's step is 1/400 of a segment of length ≤ 2.5, so brute
            // force overestimates by at most ~5e-3 · segment length.
            let reference = brute(&a0, &a1, &b0, &b1);
            assert!(
                c.distance() <= reference + 1e-12,
                "{a0:?}: {} > {reference}",
                c.distance()
            );
            assert!(
                reference - c.distance() < 5e-3,
                "{a0:?}: {} vs {reference}",
                c.distance()
            );
            assert!((c.on_a - (a0 + (a1 - a0) * c.s)).norm() < 1e-12);
        }
        let c = closest(
            &v(0., 0., 0.),
            &v(1., 0., 0.),
            &v(2., 0.2, 0.),
            &v(3., 0.2, 0.),
        );
        assert!((c.distance() - (1.0f64 + 0.04).sqrt()).abs() < 1e-12);
        assert_eq!((c.s, c.t), (1.0, 0.0));
    }
}
