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

pub use gestadapt_dataset::workspace::{NormalisedBox, WorkspaceError};

impl WorkspaceBox {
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
    use crate::profile::{RawProfile, DEMO_URDF};
    use std::path::Path;

    fn demo() -> Profile {
        let (raw, path) = RawProfile::find("demo").unwrap();
        raw.resolve(&path, Path::new("demo.urdf"), Some(DEMO_URDF))
            .unwrap()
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
