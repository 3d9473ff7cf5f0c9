//! The wrist box on the robot: a normalised, torso-centred box (units of
//! the 0.69 m human arm, canonical axes x left, y up, z forward) registered
//! once in the robot's base frame and scaled to its arm, and the distance
//! of a wrist from it.

use nalgebra::Vector3;

use gestadapt_dataset::skeleton::ARM_LENGTH_M;

use super::profile::Profile;

/// A box in the robot base frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorkspaceBox {
    /// The normalised box it came from: lx, ux, ly, uy, lz, uz.
    pub normalised: [f64; 6],
    pub lower_m: Vector3<f64>,
    pub upper_m: Vector3<f64>,
}

pub use gestadapt_dataset::workspace::{NormalisedBox, WorkspaceError, BOUND_NAMES};

/// Farthest a box face may lie from the robot's base origin, metres. No
/// robot reaches a tenth of it; a bound beyond it is a typo or hostile
/// (±1e300 overflows the distances), and is refused before any work.
pub const MAX_REACH_M: f64 = 100.0;

/// A box that lies beyond [`MAX_REACH_M`] once placed on the robot.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "workspace bound {name} = {} puts a face {} m from the robot's base \
     ({unit_m:.3} m per unit), beyond the limit of ±{MAX_REACH_M} m",
    number_text(*.value),
    metres_text(*.metres)
)]
pub struct ReachError {
    /// The bound's name (`lx` … `uz`).
    pub name: &'static str,
    /// The bound, normalised.
    pub value: f64,
    /// Where its face lands on the robot, metres from the base origin.
    pub metres: f64,
    /// Metres per normalised unit on this robot.
    pub unit_m: f64,
}

/// A bound as people write it: `3.5`, or `1e300` when huge or tiny.
fn number_text(value: f64) -> String {
    if value == 0.0 || (1e-4..1e15).contains(&value.abs()) {
        value.to_string()
    } else {
        format!("{value:e}")
    }
}

/// Metres as people read them: `114.0`, or `5.700e299` when huge.
fn metres_text(metres: f64) -> String {
    if metres.abs() < 1e6 {
        format!("{metres:.1}")
    } else {
        format!("{metres:.3e}")
    }
}

impl WorkspaceBox {
    /// [`WorkspaceBox::new`], refusing a box with a face beyond
    /// [`MAX_REACH_M`] of the base origin (the error names the bound).
    pub fn checked(
        normalised: NormalisedBox,
        profile: &Profile,
    ) -> Result<WorkspaceBox, ReachError> {
        let placed = WorkspaceBox::new(normalised, profile);
        let bounds = normalised.bounds();
        // Stored order lx, ux, ly, uy, lz, uz; robot axes: x ← z, y ← x, z ← y.
        let robot_axis = [1, 1, 2, 2, 0, 0];
        for (i, &name) in BOUND_NAMES.iter().enumerate() {
            let axis = robot_axis[i];
            let metres = if i % 2 == 0 {
                placed.lower_m[axis]
            } else {
                placed.upper_m[axis]
            };
            if !(metres.is_finite() && metres.abs() <= MAX_REACH_M) {
                return Err(ReachError {
                    name,
                    value: bounds[i],
                    metres,
                    unit_m: profile.scale * ARM_LENGTH_M,
                });
            }
        }
        Ok(placed)
    }

    /// Registers a normalised box on `profile`'s robot: canonical x (left)
    /// → robot y, y (up) → z, z (forward) → x, scaled by the robot's arm
    /// length and placed at its workspace origin.
    pub fn new(normalised: NormalisedBox, profile: &Profile) -> WorkspaceBox {
        let metres = profile.scale * ARM_LENGTH_M;
        let [lx, ux, ly, uy, lz, uz] = normalised.bounds();
        let origin = profile.workspace_origin_m;
        WorkspaceBox {
            normalised: normalised.bounds(),
            lower_m: origin + Vector3::new(lz, lx, ly) * metres,
            upper_m: origin + Vector3::new(uz, ux, uy) * metres,
        }
    }

    /// Distance from `point` to the box (0 inside), metres.
    pub fn distance_m(&self, point: &Vector3<f64>) -> f64 {
        gestadapt_dataset::metrics::box_distance(
            (*point).into(),
            self.lower_m.into(),
            self.upper_m.into(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo() -> Profile {
        Profile::demo()
    }

    #[test]
    fn a_normalised_box_lands_on_the_robot_axes_scaled_by_its_arm() {
        let profile = demo();
        // The demo arm is 0.30 + 0.27 m: the unit is 0.57 m on the robot.
        assert!((profile.scale * ARM_LENGTH_M - 0.57).abs() < 1e-12);
        let b = WorkspaceBox::new(
            NormalisedBox::new([-0.1, 0.2, -0.3, 0.4, 0.5, 0.6]).unwrap(),
            &profile,
        );
        let o = profile.workspace_origin_m;
        // Canonical z (forward) → robot x, x (left) → y, y (up) → z.
        let lower = o + Vector3::new(0.5, -0.1, -0.3) * 0.57;
        let upper = o + Vector3::new(0.6, 0.2, 0.4) * 0.57;
        assert!((b.lower_m - lower).norm() < 1e-12 && (b.upper_m - upper).norm() < 1e-12);
        // The origin stands for spine3: the shoulder midpoint (0, 0, 0.42)
        // lowered by 0.26 × scale.
        assert!((o - Vector3::new(0.0, 0.0, 0.42 - 0.26 * 0.57 / 0.69)).norm() < 1e-12);
        // Inside: 0; outside one face: the gap; past a corner: Euclidean.
        assert_eq!(b.distance_m(&((lower + upper) / 2.0)), 0.0);
        let beyond = Vector3::new(upper.x + 0.03, (lower.y + upper.y) / 2.0, lower.z - 0.04);
        assert!((b.distance_m(&beyond) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn a_box_beyond_the_reach_limit_is_refused_naming_the_bound() {
        let profile = demo();
        let far = NormalisedBox::new([-0.1, 0.2, -0.3, 0.4, 0.5, 1e300]).unwrap();
        let e = WorkspaceBox::checked(far, &profile).unwrap_err();
        assert_eq!((e.name, e.value), ("uz", 1e300));
        let text = e.to_string();
        assert!(
            text.starts_with("workspace bound uz = 1e300 puts a face 5.700e299 m")
                && text.ends_with("beyond the limit of ±100 m"),
            "{text}"
        );
        let left = NormalisedBox::new([-1e6, 0.2, -0.3, 0.4, 0.5, 0.6]).unwrap();
        assert_eq!(
            WorkspaceBox::checked(left, &profile).unwrap_err().name,
            "lx"
        );
        // Every real box passes, and is the unchecked one.
        let b = NormalisedBox::new([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0]).unwrap();
        assert_eq!(
            WorkspaceBox::checked(b, &profile).unwrap(),
            WorkspaceBox::new(b, &profile)
        );
    }

    #[test]
    fn bad_boxes_are_errors_naming_the_bound() {
        let empty = NormalisedBox::new([0.0, 1.0, 0.5, -0.5, 0.0, 1.0]).unwrap_err();
        assert_eq!(empty.to_string(), "workspace is empty: ly 0.5 > uy -0.5");
        let nan = NormalisedBox::new([0.0, 1.0, 0.0, 1.0, f64::NAN, 1.0]).unwrap_err();
        assert_eq!(nan.to_string(), "workspace bound lz is NaN (not finite)");
        assert_eq!(
            " -0.5, 0.5,0,1,0,1"
                .parse::<NormalisedBox>()
                .unwrap()
                .bounds(),
            [-0.5, 0.5, 0.0, 1.0, 0.0, 1.0]
        );
        assert_eq!(
            "0,1,x,1,0,1"
                .parse::<NormalisedBox>()
                .unwrap_err()
                .to_string(),
            "workspace `0,1,x,1,0,1`: `x` is not a number"
        );
        // A flat box is allowed (a plane the wrists must keep to).
        assert!(NormalisedBox::new([0.0, 0.0, 0.0, 1.0, 0.0, 1.0]).is_ok());
    }
}
