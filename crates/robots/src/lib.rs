//! Retargeting (paper §IV-D): puts a motion file's arm and palm directions
//! on a robot, one QP per control tick with a soft wrist box and hard joint,
//! velocity and self-collision limits, and measures how well it did.
//!
//! Flow: [`profile`] resolves a robot profile against its URDF
//! ([`kinematics`]); [`targets`] turns the motion into robot-frame
//! directions at the control rate; [`solve`] runs the QP ([`qp`]) tick by
//! tick, with the box of [`workspace`] and the capsules of [`capsule`];
//! [`retarget`] runs it with and without the box and summarises both;
//! [`output`] writes the trajectory and the summary.

pub mod capsule;
pub mod kinematics;
pub mod output;
pub mod profile;
pub mod qp;
pub mod settings;
pub mod solve;
pub mod targets;
pub mod workspace;

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::Serialize;

use gestadapt_dataset::motion_file::MotionFile;
use profile::Profile;
use solve::{Retargeter, Run};
use targets::TargetError;
use workspace::{NormalisedBox, WorkspaceBox, WorkspaceError};

/// Why a motion cannot be retargeted.
#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    #[error(transparent)]
    Target(#[from] TargetError),
    #[error(transparent)]
    Workspace(#[from] WorkspaceError),
    #[error("{path}: {source}")]
    Rate {
        path: PathBuf,
        source: gestadapt_formats::limits::LimitError,
    },
    #[error("{path}: the motion file's box: {source}")]
    Reach {
        path: PathBuf,
        source: workspace::ReachError,
    },
    #[error("{path}: the QP failed at tick {tick}: {source}")]
    Qp {
        path: PathBuf,
        tick: usize,
        source: qp::QpError,
    },
}

/// What to retarget beyond the motion itself.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Control rate; the motion's own frame rate when `None`.
    pub rate_hz: Option<f64>,
    /// Normalised wrist box; the motion file's box when `None` (if it has one).
    pub workspace: Option<NormalisedBox>,
}

/// A mean and a maximum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanMax {
    pub mean: f64,
    pub max: f64,
}

impl MeanMax {
    fn of(values: impl IntoIterator<Item = f64>) -> MeanMax {
        let (mut sum, mut count, mut max) = (0.0, 0usize, 0.0f64);
        for v in values {
            sum += v;
            count += 1;
            max = max.max(v);
        }
        MeanMax {
            mean: if count == 0 { 0.0 } else { sum / count as f64 },
            max,
        }
    }
}

/// The box in both coordinate systems.
#[derive(Debug, Clone, Serialize)]
pub struct WorkspaceSummary {
    /// lx, ux, ly, uy, lz, uz in units of 0.69 m, torso-centred, canonical axes.
    pub normalised: [f64; 6],
    /// Robot base frame, metres.
    pub lower_m: [f64; 3],
    pub upper_m: [f64; 3],
    /// `--workspace` or `motion file`.
    pub source: &'static str,
}

/// QP effort over the run with the box.
#[derive(Debug, Clone, Serialize)]
pub struct QpSummary {
    pub solves: usize,
    pub iterations_mean: f64,
    pub iterations_max: usize,
    pub solve_us_mean: f64,
    pub solve_us_p95: f64,
    pub solve_us_max: f64,
    /// Control ticks per second of wall time (one thread), whole loop.
    pub ticks_per_s: f64,
}

/// The summary `retarget` prints and writes (`summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub robot: String,
    pub urdf: String,
    pub motion: String,
    pub joints: Vec<String>,
    pub frames: usize,
    pub motion_fps: f64,
    pub rate_hz: f64,
    pub ticks: usize,
    /// Robot arm length / 0.69 m.
    pub scale: f64,
    pub workspace: Option<WorkspaceSummary>,
    /// Angle between robot and target upper arms and forearms, degrees.
    pub direction_error_deg: MeanMax,
    /// Angle between robot and target palm axes, degrees.
    pub palm_error_deg: MeanMax,
    /// Per tick, the farther wrist's distance outside the box, cm, for the
    /// same retargeting without the box.
    pub workspace_violation_before_cm: Option<MeanMax>,
    /// The same with the box.
    pub workspace_violation_after_cm: Option<MeanMax>,
    /// Ticks whose wrist ends more than 1 mm outside the box (unreachable
    /// there, or traded against the hard limits).
    pub ticks_outside_box: Option<usize>,
    /// Joint values outside their range plus steps faster than the
    /// velocity limit allows (tick × joint). Must be 0.
    pub hard_limit_violations: usize,
    pub range_violations: usize,
    pub velocity_violations: usize,
    /// Smallest capsule clearance over the run, metres (`None` without pairs).
    pub min_self_collision_margin_m: Option<f64>,
    pub qp: QpSummary,
}

/// A retargeted motion: the trajectory and its summary.
#[derive(Debug, Clone)]
pub struct Retargeted {
    pub summary: Summary,
    /// Time of each tick, seconds from the first frame.
    pub times_s: Vec<f64>,
    /// Joint values, `run.q[tick * n + j]`.
    pub run: Run,
    /// The same retargeting without the box (when there is one).
    pub before: Option<Run>,
    /// The box, in the robot base frame.
    pub workspace: Option<WorkspaceBox>,
}

/// Retargets `motion` (read from `path`) onto `profile`'s robot.
pub fn retarget(
    profile: &Profile,
    motion: &MotionFile,
    path: &Path,
    options: &Options,
) -> Result<Retargeted, RetargetError> {
    let frames = targets::from_motion(motion, path)?;
    let rate_hz = options.rate_hz.unwrap_or(motion.fps);
    // The trajectory holds duration × rate ticks: a rate beyond the cap
    // would size it without bound.
    gestadapt_formats::limits::limits()
        .check_control_rate("the control rate", rate_hz)
        .map_err(|source| RetargetError::Rate {
            path: path.to_path_buf(),
            source,
        })?;
    let ticks = targets::resample(&frames, motion.fps, rate_hz);
    let period_s = 1.0 / rate_hz;
    let (normalised, source) = match (options.workspace, motion.workspace) {
        (Some(b), _) => (Some(b), "--workspace"),
        (None, Some(b)) => (Some(NormalisedBox::new(b.map(f64::from))?), "motion file"),
        (None, None) => (None, ""),
    };
    // A `--workspace` box is checked by the caller too, as a usage error;
    // here a motion file's own box is, naming the file.
    let workspace = normalised
        .map(|b| WorkspaceBox::checked(b, profile))
        .transpose()
        .map_err(|source| RetargetError::Reach {
            path: path.to_path_buf(),
            source,
        })?;
    let qp_error = |(tick, source)| RetargetError::Qp {
        path: path.to_path_buf(),
        tick,
        source,
    };
    let mut retargeter = Retargeter::new(profile);
    let started = Instant::now();
    let run = retargeter
        .run(&ticks, period_s, workspace.as_ref())
        .map_err(qp_error)?;
    let wall_s = started.elapsed().as_secs_f64();
    let before = match &workspace {
        Some(_) => Some(retargeter.run(&ticks, period_s, None).map_err(qp_error)?),
        None => None,
    };
    let summary = summarise(
        profile,
        motion,
        path,
        rate_hz,
        workspace.as_ref().map(|w| (w, source)),
        &run,
        before.as_ref(),
        wall_s,
    );
    let times_s = (0..run.ticks.len()).map(|k| k as f64 * period_s).collect();
    Ok(Retargeted {
        summary,
        times_s,
        run,
        before,
        workspace,
    })
}

/// Joint values may exceed their range or speed by this much (radians) and
/// still count as within: the projection in `solve` is exact, this only
/// absorbs rounding in q + Δq.
const LIMIT_TOLERANCE: f64 = 1e-9;

#[allow(clippy::too_many_arguments)]
fn summarise(
    profile: &Profile,
    motion: &MotionFile,
    path: &Path,
    rate_hz: f64,
    workspace: Option<(&WorkspaceBox, &'static str)>,
    run: &Run,
    before: Option<&Run>,
    wall_s: f64,
) -> Summary {
    let variables = profile.kinematics.variables();
    let (range_violations, velocity_violations) = limit_violations(profile, run, rate_hz);
    let violation = |run: &Run, box_: &WorkspaceBox| -> Vec<f64> {
        run.ticks
            .iter()
            .map(|t| {
                t.wrists_m
                    .iter()
                    .map(|w| box_.distance_m(w) * 100.0)
                    .fold(0.0, f64::max)
            })
            .collect()
    };
    let after_cm = workspace.map(|(b, _)| violation(run, b));
    let before_cm = workspace.zip(before).map(|((b, _), run)| violation(run, b));
    let mut solve_us: Vec<f64> = run
        .ticks
        .iter()
        .map(|t| t.solve_s * 1e6 / t.solves.max(1) as f64)
        .collect();
    solve_us.sort_by(f64::total_cmp);
    let solves: usize = run.ticks.iter().map(|t| t.solves).sum();
    let iterations: usize = run.ticks.iter().map(|t| t.iterations).sum();
    let margin = run
        .ticks
        .iter()
        .map(|t| t.margin_m)
        .fold(f64::INFINITY, f64::min);
    let degrees = |r: f64| r.to_degrees();
    Summary {
        robot: profile.name.clone(),
        urdf: profile.urdf.display().to_string(),
        motion: path.display().to_string(),
        joints: variables.iter().map(|v| v.name.clone()).collect(),
        frames: motion.features.len(),
        motion_fps: motion.fps,
        rate_hz,
        ticks: run.ticks.len(),
        scale: profile.scale,
        workspace: workspace.map(|(b, source)| WorkspaceSummary {
            normalised: b.normalised,
            lower_m: b.lower_m.into(),
            upper_m: b.upper_m.into(),
            source,
        }),
        direction_error_deg: MeanMax::of(
            run.ticks.iter().flat_map(|t| t.bone_error_rad.map(degrees)),
        ),
        palm_error_deg: MeanMax::of(run.ticks.iter().flat_map(|t| t.palm_error_rad.map(degrees))),
        workspace_violation_before_cm: before_cm.as_ref().map(|v| MeanMax::of(v.iter().copied())),
        workspace_violation_after_cm: after_cm.as_ref().map(|v| MeanMax::of(v.iter().copied())),
        ticks_outside_box: after_cm
            .as_ref()
            .map(|v| v.iter().filter(|&&cm| cm > 0.1).count()),
        hard_limit_violations: range_violations + velocity_violations,
        range_violations,
        velocity_violations,
        min_self_collision_margin_m: margin.is_finite().then_some(margin),
        qp: QpSummary {
            solves,
            iterations_mean: iterations as f64 / solves.max(1) as f64,
            iterations_max: run.ticks.iter().map(|t| t.iterations).max().unwrap_or(0),
            solve_us_mean: solve_us.iter().sum::<f64>() / solve_us.len().max(1) as f64,
            solve_us_p95: percentile(&solve_us, 0.95),
            solve_us_max: solve_us.last().copied().unwrap_or(0.0),
            ticks_per_s: run.ticks.len() as f64 / wall_s.max(1e-12),
        },
    }
}

/// Counts (tick, joint) pairs outside the joint's range and steps between
/// ticks faster than its velocity limit.
pub fn limit_violations(profile: &Profile, run: &Run, rate_hz: f64) -> (usize, usize) {
    let variables = profile.kinematics.variables();
    let n = variables.len();
    let mut range = 0;
    let mut velocity = 0;
    for (tick, q) in run.q.chunks(n).enumerate() {
        for (j, v) in variables.iter().enumerate() {
            if q[j] < v.lower - LIMIT_TOLERANCE || q[j] > v.upper + LIMIT_TOLERANCE {
                range += 1;
            }
            if tick > 0 {
                let step = (q[j] - run.q[(tick - 1) * n + j]).abs();
                if step > profile.velocity[j] / rate_hz + LIMIT_TOLERANCE {
                    velocity += 1;
                }
            }
        }
    }
    (range, velocity)
}

/// Linear-interpolated percentile of sorted values.
fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let at = p * (sorted.len() - 1) as f64;
    let (i, w) = (at.floor() as usize, at - at.floor());
    let next = sorted[(i + 1).min(sorted.len() - 1)];
    sorted[i] * (1.0 - w) + next * w
}
