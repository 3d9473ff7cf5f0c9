//! The per-tick QP (paper §IV-D): GMR-style
//! differential IK over both arms with a soft wrist box and hard limits.
//!
//! Variables x = [Δq; s]: the joint step and, with a box, one slack per box
//! face and wrist (12). Objective, each task a least-squares residual with a
//! cost w (mink's convention: w² in the Hessian):
//! - upper-arm and forearm directions, position based: u = (p_b − p_a)/L,
//!   ∂u = (I − uuᵀ)(J_b − J_a)/L · Δq, residual target − u;
//! - palm forward and normal axes: ∂a = ω × a with ω = J_ω Δq;
//! - posture towards the neutral pose, damping λ‖Δq‖², and smoothness
//!   ‖(Δq taken this tick) − (previous tick's step)‖²;
//! - ½Λ‖s‖² + ρ·Σs on the slacks.
//!
//! Constraints: joint ranges, the per-tick velocity budget and a per-step
//! trust region as bounds on Δq (exact, the joints are the variables); the box faces J_w Δq − s ≤ b
//! with s ≥ 0; linearised capsule distances −n̂ᵀ(J_b − J_a)Δq ≤
//! γ·max(d − d_min, 0) for pairs closer than the detection distance. Δq = 0,
//! s large enough is always feasible, so the QP always has a solution: an
//! unreachable box shows up as slack.

use std::time::Instant;

use nalgebra::{Matrix3, Vector3};

use super::capsule;
use super::kinematics::{Kinematics, Pose};
use super::profile::{Arm, Profile};
use super::qp::{Qp, QpError, Solver};
use super::targets::{ArmTarget, FrameTarget};
use super::workspace::WorkspaceBox;

/// What one tick did and where it left the robot.
#[derive(Debug, Clone, PartialEq)]
pub struct TickReport {
    /// Angle between robot and target: L upper arm, L forearm, R upper arm,
    /// R forearm, radians.
    pub bone_error_rad: [f64; 4],
    /// Angle between robot and target palm axes: L forward, L normal, R
    /// forward, R normal, radians.
    pub palm_error_rad: [f64; 4],
    /// Wrist centres, base frame, metres.
    pub wrists_m: [Vector3<f64>; 2],
    /// Smallest capsule clearance over the profile's pairs, metres (∞
    /// without pairs).
    pub margin_m: f64,
    /// QPs solved and active-set iterations over them.
    pub solves: usize,
    pub iterations: usize,
    /// Wall time in the QP solver, seconds.
    pub solve_s: f64,
}

/// A retargeted trajectory: `q[tick * n + j]`.
#[derive(Debug, Clone)]
pub struct Run {
    pub variables: usize,
    pub q: Vec<f64>,
    pub ticks: Vec<TickReport>,
}

/// Where a followed trajectory stands: the joint values, the last tick's
/// step (for the smoothness term) and the ticks taken.
#[derive(Debug, Clone, PartialEq)]
pub struct Follow {
    pub q: Vec<f64>,
    previous: Vec<f64>,
    ticks: usize,
}

impl Follow {
    /// At the neutral pose, before the first tick.
    pub fn new(profile: &Profile) -> Follow {
        Follow {
            q: profile.neutral.clone(),
            previous: vec![0.0; profile.neutral.len()],
            ticks: 0,
        }
    }

    /// A tick on which the robot holds still (its target was late): the
    /// next tick starts from rest, within the velocity limits.
    pub fn hold(&mut self) {
        self.previous.fill(0.0);
        self.ticks = self.ticks.max(1);
    }
}

/// Per-tick QP assembly and solve, with buffers reused across ticks.
pub struct Retargeter<'p> {
    profile: &'p Profile,
    qp: Qp,
    solver: Solver,
    poses: Vec<Pose>,
    jac: [Vec<Vector3<f64>>; 4],
    /// A task's Jacobian rows (one column per variable), and one QP row.
    task: Vec<Vector3<f64>>,
    row: Vec<f64>,
}

/// The slack columns of the box faces: wrist `side`, axis `axis`, upper (0)
/// or lower (1) face.
fn slack(n: usize, side: usize, axis: usize, face: usize) -> usize {
    n + 6 * side + 2 * axis + face
}

impl<'p> Retargeter<'p> {
    pub fn new(profile: &'p Profile) -> Retargeter<'p> {
        let n = profile.kinematics.variables().len();
        Retargeter {
            profile,
            qp: Qp::new(n),
            solver: Solver::new(),
            poses: Vec::new(),
            jac: std::array::from_fn(|_| vec![Vector3::zeros(); n]),
            task: vec![Vector3::zeros(); n],
            row: Vec::new(),
        }
    }

    /// Follows `targets` at one tick per `period_s`, from the neutral pose;
    /// `workspace` adds the soft wrist box. A failed QP names its tick.
    pub fn run(
        &mut self,
        targets: &[FrameTarget],
        period_s: f64,
        workspace: Option<&WorkspaceBox>,
    ) -> Result<Run, (usize, QpError)> {
        let n = self.profile.kinematics.variables().len();
        let mut state = Follow::new(self.profile);
        let mut run = Run {
            variables: n,
            q: Vec::with_capacity(targets.len() * n),
            ticks: Vec::with_capacity(targets.len()),
        };
        for (tick, target) in targets.iter().enumerate() {
            let report = self
                .follow(&mut state, target, period_s, workspace)
                .map_err(|e| (tick, e))?;
            run.q.extend_from_slice(&state.q);
            run.ticks.push(report);
        }
        Ok(run)
    }

    /// One control tick of a trajectory followed tick by tick: moves
    /// `state` towards `target`. The first tick of a state reaches its
    /// target from the neutral pose without a velocity budget (as [`run`]
    /// does); every later one stays within the velocity limits over
    /// `period_s`.
    ///
    /// [`run`]: Retargeter::run
    pub fn follow(
        &mut self,
        state: &mut Follow,
        target: &FrameTarget,
        period_s: f64,
        workspace: Option<&WorkspaceBox>,
    ) -> Result<TickReport, QpError> {
        let settings = &self.profile.settings;
        let first = state.ticks == 0;
        let step = Step {
            iterations: if first {
                settings.initial_iterations
            } else {
                settings.iterations
            },
            budget_s: if first { f64::INFINITY } else { period_s },
            smooth: !first,
        };
        let mut report = self.tick(&mut state.q, &mut state.previous, target, &step, workspace)?;
        self.measure(&state.q, target, &mut report);
        state.ticks += 1;
        Ok(report)
    }

    /// One control tick: up to `step.iterations` Gauss–Newton QPs sharing the
    /// tick's velocity budget. Updates `q` and `previous` (the tick's step).
    fn tick(
        &mut self,
        q: &mut [f64],
        previous: &mut [f64],
        target: &FrameTarget,
        step: &Step,
        workspace: Option<&WorkspaceBox>,
    ) -> Result<TickReport, QpError> {
        let n = q.len();
        let mut taken = vec![0.0; n];
        let mut report = TickReport {
            bone_error_rad: [0.0; 4],
            palm_error_rad: [0.0; 4],
            wrists_m: [Vector3::zeros(); 2],
            margin_m: f64::INFINITY,
            solves: 0,
            iterations: 0,
            solve_s: 0.0,
        };
        for _ in 0..step.iterations {
            self.assemble(q, &taken, previous, target, step, workspace);
            let started = Instant::now();
            let stats = self.solver.solve(&self.qp)?;
            report.solve_s += started.elapsed().as_secs_f64();
            report.solves += 1;
            report.iterations += stats.iterations;
            let x = self.solver.x();
            let mut largest: f64 = 0.0;
            for j in 0..n {
                // Project onto the bounds: the solver meets them to its
                // tolerance, the trajectory meets them exactly.
                let (lower, upper) = (self.qp.lower()[j], self.qp.upper()[j]);
                let dq = x[j].clamp(lower, upper);
                q[j] += dq;
                taken[j] += dq;
                largest = largest.max(dq.abs());
            }
            if largest < 1e-7 {
                break;
            }
        }
        if step.smooth {
            previous.copy_from_slice(&taken);
        } else {
            // The first tick's step is the way from the neutral pose, not a
            // speed the next tick should keep.
            previous.fill(0.0);
        }
        Ok(report)
    }

    /// Fills the QP for one Gauss–Newton step at `q`.
    fn assemble(
        &mut self,
        q: &[f64],
        taken: &[f64],
        previous: &[f64],
        target: &FrameTarget,
        step: &Step,
        workspace: Option<&WorkspaceBox>,
    ) {
        let profile = self.profile;
        let kin = &profile.kinematics;
        let settings = &profile.settings;
        let n = q.len();
        let total = n + if workspace.is_some() { 12 } else { 0 };
        self.qp.reset(total);
        kin.forward(q, &mut self.poses);
        for (side, arm) in profile.arms.iter().enumerate() {
            self.arm_tasks(arm, &target[side], total);
        }
        let h = self.qp.h_mut();
        let posture = settings.posture_cost.powi(2);
        let smooth = if step.smooth {
            settings.smoothness_cost.powi(2)
        } else {
            0.0
        };
        for j in 0..n {
            h[j * total + j] += posture + settings.damping + smooth;
        }
        let c = self.qp.c_mut();
        for j in 0..n {
            c[j] += posture * (q[j] - profile.neutral[j]) + smooth * (taken[j] - previous[j]);
        }
        for (j, variable) in kin.variables().iter().enumerate() {
            let budget = profile.velocity[j] * step.budget_s;
            let trust = settings.trust_region_rad;
            let lower = (variable.lower - q[j])
                .max(-budget - taken[j])
                .max(-trust)
                .min(0.0);
            let upper = (variable.upper - q[j])
                .min(budget - taken[j])
                .min(trust)
                .max(0.0);
            self.qp.set_bounds(j, lower, upper);
        }
        if let Some(workspace) = workspace {
            self.box_rows(workspace, n, total);
        }
        self.collision_rows(n, total);
    }

    /// The four direction tasks of one arm.
    fn arm_tasks(&mut self, arm: &Arm, target: &ArmTarget, total: usize) {
        let kin = &self.profile.kinematics;
        let settings = &self.profile.settings;
        let n = kin.variables().len();
        let [js, je, jw, jr] = &mut self.jac;
        let ps = self.poses[arm.shoulder].translation;
        let pe = self.poses[arm.elbow].translation;
        let pw = self.poses[arm.wrist].translation;
        kin.point_jacobian(&self.poses, arm.shoulder, &ps, js);
        kin.point_jacobian(&self.poses, arm.elbow, &pe, je);
        kin.point_jacobian(&self.poses, arm.wrist, &pw, jw);
        let rows = &mut self.task;
        for (a, b, ja, jb, goal, cost) in [
            (ps, pe, &*js, &*je, target.upper, settings.upper_arm_cost),
            (pe, pw, &*je, &*jw, target.fore, settings.forearm_cost),
        ] {
            let d = b - a;
            let length = d.norm();
            let u = d / length;
            let project = (Matrix3::identity() - u * u.transpose()) / length;
            for j in 0..n {
                rows[j] = project * (jb[j] - ja[j]);
            }
            add_task(&mut self.qp, total, rows, &(goal - u), cost);
        }
        kin.angular_jacobian(&self.poses, arm.palm, jr);
        let rotation = self.poses[arm.palm].rotation;
        for (local, goal) in [
            (arm.palm_forward, target.palm_forward),
            (arm.palm_normal, target.palm_normal),
        ] {
            let axis = rotation * local;
            for j in 0..n {
                rows[j] = jr[j].cross(&axis);
            }
            add_task(
                &mut self.qp,
                total,
                rows,
                &(goal - axis),
                settings.palm_cost,
            );
        }
    }

    /// The wrist box: per wrist and axis, an upper and a lower face row.
    fn box_rows(&mut self, workspace: &WorkspaceBox, n: usize, total: usize) {
        let settings = &self.profile.settings;
        let row = &mut self.row;
        row.resize(total, 0.0);
        for (side, arm) in self.profile.arms.iter().enumerate() {
            let p = self.poses[arm.wrist].translation;
            let jw = &mut self.jac[2];
            self.profile
                .kinematics
                .point_jacobian(&self.poses, arm.wrist, &p, jw);
            for axis in 0..3 {
                for (face, sign, bound) in [
                    (0, 1.0, workspace.upper_m[axis] - p[axis]),
                    (1, -1.0, p[axis] - workspace.lower_m[axis]),
                ] {
                    row.fill(0.0);
                    for j in 0..n {
                        row[j] = sign * jw[j][axis];
                    }
                    let s = slack(n, side, axis, face);
                    row[s] = -1.0;
                    self.qp.push_row(row, bound);
                }
            }
        }
        let (h, c) = (settings.slack_weight, settings.slack_linear);
        for s in n..total {
            self.qp.h_mut()[s * total + s] = h;
            self.qp.c_mut()[s] = c;
            self.qp.set_bounds(s, 0.0, f64::INFINITY);
        }
    }

    /// Linearised distance rows for capsule pairs within detection range.
    fn collision_rows(&mut self, n: usize, total: usize) {
        let profile = self.profile;
        let settings = &profile.settings;
        let row = &mut self.row;
        row.resize(total, 0.0);
        for &(a, b) in &profile.collisions {
            let (ca, cb) = (&profile.capsules[a], &profile.capsules[b]);
            let ends = |p: &super::profile::Point| self.poses[p.frame].apply(&p.offset_m);
            let (a0, a1, b0, b1) = (ends(&ca.a), ends(&ca.b), ends(&cb.a), ends(&cb.b));
            let closest = capsule::closest(&a0, &a1, &b0, &b1);
            let centre = closest.distance();
            let clearance = centre - ca.radius_m - cb.radius_m;
            if clearance > settings.collision_detect_m || centre < 1e-9 {
                continue;
            }
            let normal = (closest.on_b - closest.on_a) / centre;
            // Jacobians of the witness points: blends of the end points'.
            let kin = &profile.kinematics;
            let [j0, j1, j2, j3] = &mut self.jac;
            kin.point_jacobian(&self.poses, ca.a.frame, &a0, j0);
            kin.point_jacobian(&self.poses, ca.b.frame, &a1, j1);
            kin.point_jacobian(&self.poses, cb.a.frame, &b0, j2);
            kin.point_jacobian(&self.poses, cb.b.frame, &b1, j3);
            row.fill(0.0);
            for j in 0..n {
                let on_a = j0[j] * (1.0 - closest.s) + j1[j] * closest.s;
                let on_b = j2[j] * (1.0 - closest.t) + j3[j] * closest.t;
                row[j] = -normal.dot(&(on_b - on_a));
            }
            let bound =
                settings.collision_gain * (clearance - settings.collision_margin_m).max(0.0);
            self.qp.push_row(row, bound);
        }
    }

    /// Fills the tick's errors, wrists and clearance at the final `q`.
    fn measure(&mut self, q: &[f64], target: &FrameTarget, report: &mut TickReport) {
        let profile = self.profile;
        profile.kinematics.forward(q, &mut self.poses);
        let at = |frame: usize| self.poses[frame].translation;
        for (side, arm) in profile.arms.iter().enumerate() {
            let goal = &target[side];
            let upper = at(arm.elbow) - at(arm.shoulder);
            let fore = at(arm.wrist) - at(arm.elbow);
            report.bone_error_rad[2 * side] = upper.angle(&goal.upper);
            report.bone_error_rad[2 * side + 1] = fore.angle(&goal.fore);
            let rotation = self.poses[arm.palm].rotation;
            report.palm_error_rad[2 * side] =
                (rotation * arm.palm_forward).angle(&goal.palm_forward);
            report.palm_error_rad[2 * side + 1] =
                (rotation * arm.palm_normal).angle(&goal.palm_normal);
            report.wrists_m[side] = at(arm.wrist);
        }
        report.margin_m = clearances(profile, &self.poses).fold(f64::INFINITY, f64::min);
    }
}

/// How a tick steps: its Gauss–Newton count, the time its velocity budget
/// covers, and whether the smoothness term applies.
struct Step {
    iterations: usize,
    budget_s: f64,
    smooth: bool,
}

/// Adds ½w²‖rows·Δq − residual‖² (rows: one Jacobian column per variable,
/// three rows) to the QP over its first `rows.len()` variables.
fn add_task(qp: &mut Qp, total: usize, rows: &[Vector3<f64>], residual: &Vector3<f64>, cost: f64) {
    let w = cost * cost;
    let n = rows.len();
    let h = qp.h_mut();
    for a in 0..n {
        if rows[a] == Vector3::zeros() {
            continue;
        }
        for b in a..n {
            let value = w * rows[a].dot(&rows[b]);
            h[a * total + b] += value;
            if a != b {
                h[b * total + a] += value;
            }
        }
    }
    let c = qp.c_mut();
    for a in 0..n {
        c[a] -= w * rows[a].dot(residual);
    }
}

/// Clearance of every collision pair at `poses`, metres.
pub fn clearances<'a>(profile: &'a Profile, poses: &'a [Pose]) -> impl Iterator<Item = f64> + 'a {
    profile.collisions.iter().map(move |&(a, b)| {
        let (ca, cb) = (&profile.capsules[a], &profile.capsules[b]);
        let ends = |p: &super::profile::Point| poses[p.frame].apply(&p.offset_m);
        let closest = capsule::closest(&ends(&ca.a), &ends(&ca.b), &ends(&cb.a), &ends(&cb.b));
        closest.distance() - ca.radius_m - cb.radius_m
    })
}

/// Forward kinematics helper for callers outside the loop.
pub fn poses(kinematics: &Kinematics, q: &[f64]) -> Vec<Pose> {
    let mut poses = Vec::new();
    kinematics.forward(q, &mut poses);
    poses
}
