//! The retargeting QP's weights and limits, with documented defaults; a
//! profile's `[settings]` table overrides any of them for one robot.
//!
//! Costs follow mink's convention: a task with cost w adds ½‖w·r‖² to the
//! objective, so weights enter the Hessian squared. Direction residuals are
//! differences of unit vectors (≈ radians for small errors), wrist slacks
//! are metres.

use serde::{Deserialize, Serialize};

/// Weights, gains and limits of the per-frame QP.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Cost of the upper-arm (shoulder→elbow) direction task.
    pub upper_arm_cost: f64,
    /// Cost of the forearm (elbow→wrist) direction task.
    pub forearm_cost: f64,
    /// Cost of each palm axis task (forward and normal): lower than the
    /// bones, so that a wrist at its range gives way before the arm does.
    pub palm_cost: f64,
    /// Cost pulling every joint towards the neutral pose: resolves the
    /// redundancy (elbow swivel, twist) without fighting the tasks.
    pub posture_cost: f64,
    /// Levenberg–Marquardt damping λ on Δq (rad⁻²): keeps H positive
    /// definite near singularities.
    pub damping: f64,
    /// Cost on the change of the per-frame step (Δq − Δq of the previous
    /// frame): GMR has no temporal term and jitters (GMR issue #39).
    pub smoothness_cost: f64,
    /// Λ, the quadratic penalty on wrist-box slack (per m²). Large enough
    /// that a reachable box holds to well under a millimetre.
    pub slack_weight: f64,
    /// Linear penalty on wrist-box slack (per m): an exact penalty, so small
    /// violations are not nearly free as under Λ alone.
    pub slack_linear: f64,
    /// Fraction of the distance above `collision_margin_m` that one step
    /// may close (mink's CollisionAvoidanceLimit gain, as a displacement).
    pub collision_gain: f64,
    /// Capsule pairs are kept at least this far apart, metres.
    pub collision_margin_m: f64,
    /// Pairs farther apart than this get no constraint row, metres.
    pub collision_detect_m: f64,
    /// Gauss–Newton steps per control tick (each one QP); the velocity
    /// budget of a tick is shared by its steps.
    pub iterations: usize,
    /// Steps for the first tick, which starts from the neutral pose without
    /// a velocity limit.
    pub initial_iterations: usize,
    /// Largest change of any joint in one Gauss–Newton step, radians: a
    /// trust region, so that a far target (the first tick, an unreachable
    /// box) is approached in steps the linearisation holds for instead of
    /// one leap into a poor local optimum.
    pub trust_region_rad: f64,
}

impl Default for Settings {
    fn default() -> Settings {
        Settings {
            upper_arm_cost: 1.0,
            forearm_cost: 1.0,
            palm_cost: 0.5,
            posture_cost: 0.05,
            damping: 1e-4,
            smoothness_cost: 0.2,
            slack_weight: 1e6,
            slack_linear: 10.0,
            collision_gain: 0.5,
            collision_margin_m: 0.01,
            collision_detect_m: 0.5,
            iterations: 2,
            initial_iterations: 30,
            trust_region_rad: 0.25,
        }
    }
}

impl Settings {
    /// Rejects a negative or non-finite value, naming it.
    pub fn check(&self) -> Result<(), String> {
        let values = [
            ("upper_arm_cost", self.upper_arm_cost),
            ("forearm_cost", self.forearm_cost),
            ("palm_cost", self.palm_cost),
            ("posture_cost", self.posture_cost),
            ("damping", self.damping),
            ("smoothness_cost", self.smoothness_cost),
            ("slack_weight", self.slack_weight),
            ("slack_linear", self.slack_linear),
            ("collision_gain", self.collision_gain),
            ("collision_margin_m", self.collision_margin_m),
            ("collision_detect_m", self.collision_detect_m),
            ("trust_region_rad", self.trust_region_rad),
        ];
        for (name, value) in values {
            if !(value.is_finite() && value >= 0.0) {
                return Err(format!("settings.{name} = {value} must be finite and ≥ 0"));
            }
        }
        if self.damping + self.posture_cost * self.posture_cost <= 0.0 {
            return Err("settings.damping and settings.posture_cost are both 0: \
                        the QP needs one of them to stay strictly convex"
                .into());
        }
        if self.trust_region_rad <= 0.0 {
            return Err("settings.trust_region_rad must be > 0".into());
        }
        if self.slack_weight <= 0.0 {
            return Err("settings.slack_weight must be > 0".into());
        }
        if self.iterations == 0 || self.initial_iterations == 0 {
            return Err("settings.iterations and initial_iterations must be ≥ 1".into());
        }
        Ok(())
    }
}
