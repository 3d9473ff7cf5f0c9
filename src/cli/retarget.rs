//! `gestadapt retarget --robot NAME --urdf PATH --motion FILE --out DIR`:
//! puts a motion file on a robot and writes the joint trajectory and the
//! summary.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_formats::limits::limits;
use gestadapt_robots::profile::{RawProfile, DEMO_URDF};
use gestadapt_robots::{output, retarget, workspace, Options, Summary};

use super::{positive, print_json, UsageError};

#[derive(Args, Debug)]
pub struct RetargetArgs {
    /// Robot profile: a built-in name (g1, gr3, reachy2, demo) or a profile
    /// file (`*.toml`, see robots/).
    #[arg(long, value_name = "NAME")]
    robot: String,
    /// The robot's URDF (meshes are not needed). Optional for `demo`,
    /// whose model is built in.
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// The motion file to retarget (`gestadapt convert` or `sample` output).
    #[arg(long, value_name = "FILE", required_unless_present = "print_config")]
    motion: Option<PathBuf>,
    /// Wrist box lx,ux,ly,uy,lz,uz, normalised (units of 0.69 m,
    /// torso-centred, x left, y up, z forward); default: the motion
    /// file's box, if it has one.
    #[arg(long, value_name = "BOX", allow_hyphen_values = true)]
    workspace: Option<String>,
    /// Control rate of the trajectory, Hz (default: the motion's 15 Hz; at
    /// most the `max_control_rate` limit, 1000 Hz unless `--limit` raises it).
    #[arg(long, value_name = "HZ", value_parser = positive("rate"))]
    rate: Option<f64>,
    /// Print the summary as JSON on stdout.
    #[arg(long)]
    json: bool,
    /// Print the resolved profile (links, joints, limits, scale, settings)
    /// and exit.
    #[arg(long)]
    print_config: bool,
    /// Output directory: trajectory.parquet, trajectory.csv, summary.json.
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    out: Option<PathBuf>,
}

pub fn run(args: RetargetArgs) -> anyhow::Result<()> {
    let profile = resolve_profile(&args.robot, args.urdf.as_deref())?;
    if args.print_config {
        return print_json(&profile_json(&profile));
    }
    // Every argument is checked before the motion is read and anything is
    // computed: a rate beyond the cap would size the trajectory without
    // bound, and a box beyond reach overflows the distances.
    if let Some(rate) = args.rate {
        limits().check_control_rate("--rate", rate).map_err(usage)?;
    }
    let workspace = args
        .workspace
        .as_deref()
        .map(str::parse::<workspace::NormalisedBox>)
        .transpose()
        .map_err(usage)?;
    if let Some(b) = workspace {
        workspace::WorkspaceBox::checked(b, &profile)
            .map_err(|e| usage(format!("--workspace: {e}")))?;
    }
    let motion_path = args.motion.as_deref().expect("clap requires --motion");
    let motion = MotionFile::read(motion_path)?;
    let options = Options {
        rate_hz: args.rate,
        workspace,
    };
    let result = match retarget(&profile, &motion, motion_path, &options) {
        Err(gestadapt_robots::RetargetError::Workspace(e)) => return Err(usage(e)),
        other => other?,
    };
    let out = args.out.as_deref().expect("clap requires --out");
    // All or none: a failure here leaves no file of this run in `out`.
    output::write(out, &result).with_context(|| format!("writing {}", out.display()))?;
    if let Some(after) = &result.summary.ticks_outside_box {
        if *after > 0 {
            log::warn!(
                "{after} of {} ticks end with a wrist more than 1 mm outside the box \
                 (unreachable there, or held back by the hard limits)",
                result.summary.ticks
            );
        }
    }
    if args.json {
        print_json(&result.summary)?;
    } else {
        print_summary(&result.summary, out);
    }
    Ok(())
}

/// The profile `--robot NAME` names (a built-in name or a profile file),
/// resolved against `--urdf` (optional for `demo`, whose model is built in).
pub fn resolve_profile(
    robot: &str,
    urdf: Option<&Path>,
) -> anyhow::Result<gestadapt_robots::profile::Profile> {
    let (raw, profile_path) = RawProfile::find(robot).map_err(usage)?;
    let (urdf, text) = match (urdf, raw.name.as_str()) {
        (Some(path), _) => (path.to_path_buf(), None),
        (None, "demo") => (
            PathBuf::from("robots/demo/demo_humanoid.urdf"),
            Some(DEMO_URDF),
        ),
        (None, name) => {
            return Err(UsageError(format!(
                "--urdf is required for robot `{name}` (usually {})",
                raw.urdf_hint.as_deref().unwrap_or("the robot's URDF")
            ))
            .into())
        }
    };
    raw.resolve(&profile_path, &urdf, text).map_err(usage)
}

fn usage(err: impl std::fmt::Display) -> anyhow::Error {
    UsageError(err.to_string()).into()
}

fn print_summary(summary: &Summary, out: &Path) {
    println!(
        "{} ticks at {} Hz on {} ({} joints, scale {:.3})",
        summary.ticks,
        summary.rate_hz,
        summary.robot,
        summary.joints.len(),
        summary.scale
    );
    println!(
        "direction error  {:.2}° mean, {:.2}° max; palm {:.2}° mean",
        summary.direction_error_deg.mean,
        summary.direction_error_deg.max,
        summary.palm_error_deg.mean
    );
    if let (Some(before), Some(after)) = (
        &summary.workspace_violation_before_cm,
        &summary.workspace_violation_after_cm,
    ) {
        println!(
            "wrist box        {:.2} cm mean / {:.2} cm max outside without it, {:.2} / {:.2} with it",
            before.mean, before.max, after.mean, after.max
        );
    }
    println!(
        "hard limits      {} violations; closest capsules {}",
        summary.hard_limit_violations,
        summary
            .min_self_collision_margin_m
            .map_or("n/a".into(), |m| format!("{:.1} cm apart", m * 100.0))
    );
    println!(
        "QP               {} solves, {:.1} iterations, {:.1} µs mean, {:.0} ticks/s",
        summary.qp.solves,
        summary.qp.iterations_mean,
        summary.qp.solve_us_mean,
        summary.qp.ticks_per_s
    );
    println!("wrote            {}", out.display());
}

/// The resolved profile, for `--print-config`.
fn profile_json(profile: &gestadapt_robots::profile::Profile) -> serde_json::Value {
    let kin = &profile.kinematics;
    let joints: Vec<_> = kin
        .variables()
        .iter()
        .zip(&profile.velocity)
        .zip(&profile.neutral)
        .map(|((v, velocity), neutral)| {
            serde_json::json!({
                "name": v.name,
                "lower": v.lower,
                "upper": v.upper,
                "velocity_limit": velocity,
                "neutral": neutral,
            })
        })
        .collect();
    let arms: Vec<_> = profile
        .arms
        .iter()
        .map(|arm| {
            serde_json::json!({
                "upper_arm_m": arm.upper_m,
                "forearm_m": arm.fore_m,
                "palm_forward": arm.palm_forward.as_slice(),
                "palm_normal": arm.palm_normal.as_slice(),
            })
        })
        .collect();
    serde_json::json!({
        "robot": profile.name,
        "urdf": profile.urdf.display().to_string(),
        "joints": joints,
        "arms": arms,
        "scale": profile.scale,
        "workspace_origin_m": profile.workspace_origin_m.as_slice(),
        "capsules": profile.capsules.iter().map(|c| &c.name).collect::<Vec<_>>(),
        "collision_pairs": profile.collisions.len(),
        "settings": profile.settings,
    })
}
