//! `cargo bench --bench retarget [-- REPEATS]`: frames per second of the
//! retargeting QP loop, both arms, one thread, on Unitree G1, Fourier GR3
//! and Reachy2 with the BEAT sample (converted at 15 Hz), without and with
//! a wrist box half the motion's envelope; side by side in the same run
//! with GMR's approach (mink + daqp, `scripts/bench_retarget_peer.py`) on
//! the same robot (its URDF, compiled by MuJoCo) and the same targets.
//!
//! The peer gets the targets our QP follows, turned into what GMR tracks:
//! elbow and wrist positions (shoulder at the neutral pose plus the robot's
//! segment lengths along the target directions) and the palm orientation.
//! Needs `../shared` (or `$GESTADAPT_SHARED`) and, for the peer, python3
//! with mujoco, mink and daqp.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::skeleton::ARM_LENGTH_M;
use gestadapt_dataset::source::load_segments;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_robots::profile::{Profile, RawProfile};
use gestadapt_robots::solve::{poses, Retargeter};
use gestadapt_robots::targets::{self, FrameTarget};
use gestadapt_robots::workspace::{NormalisedBox, WorkspaceBox};
use nalgebra::Matrix3;

const ROBOTS: [(&str, &str); 3] = [
    ("g1", "robots/unitree_g1/g1_29dof_rev_1_0.urdf"),
    ("gr3", "robots/fourier_gr3/gr3v2_1_1_dummy_hand.urdf"),
    ("reachy2", "robots/reachy2/reachy2.urdf"),
];
const BEAT: &str = "samples/beat/2_scott_0_1_1.bvh_rot_vis_15fps.bvh";

fn main() {
    let repeats: usize = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with('-'))
        .map_or(5, |a| a.parse().expect("REPEATS is a count"));
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let shared = std::env::var_os("GESTADAPT_SHARED")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared"));
    if !shared.join(BEAT).exists() {
        eprintln!(
            "retarget bench: {} is absent; nothing to measure",
            shared.join(BEAT).display()
        );
        return;
    }
    let motion = beat_motion(&shared.join(BEAT));
    let frames = targets::from_motion(&motion, Path::new(BEAT)).expect("the BEAT sample converts");
    let envelope = half_envelope(&motion);
    println!(
        "retarget bench: BEAT sample, {} frames at 15 Hz, {} repeats, 1 thread ({})",
        frames.len(),
        repeats,
        env!("CARGO_PKG_VERSION")
    );
    println!(
        "{:<8} {:>9} {:>11} {:>11} {:>9} {:>11} {:>11} {:>8}",
        "robot", "box", "µs/frame", "frames/s", "QPs/fr", "peer ms/fr", "peer fr/s", "ratio"
    );
    let dir = tempfile::tempdir().expect("a temporary directory");
    for (name, urdf) in ROBOTS {
        let urdf = shared.join(urdf);
        let (raw, path) = RawProfile::find(name).expect("built-in profile");
        let profile = raw.resolve(&path, &urdf, None).expect("the robot resolves");
        let peer = peer(&root, &profile, &raw, &urdf, &frames, dir.path(), repeats);
        for boxed in [false, true] {
            let workspace = boxed.then(|| {
                WorkspaceBox::new(NormalisedBox::new(envelope).expect("a valid box"), &profile)
            });
            let (us, qps) = ours(&profile, &frames, workspace.as_ref(), repeats);
            let (peer_ms, peer_fps, ratio) = match &peer {
                Some(ms) => (
                    format!("{ms:.3}"),
                    format!("{:.0}", 1e3 / ms),
                    format!("{:.0}×", ms * 1e3 / us),
                ),
                None => ("n/a".into(), "n/a".into(), "n/a".into()),
            };
            println!(
                "{:<8} {:>9} {:>11.1} {:>11.0} {:>9.2} {:>11} {:>11} {:>8}",
                name,
                if boxed { "half env" } else { "none" },
                us,
                1e6 / us,
                qps,
                peer_ms,
                peer_fps,
                ratio
            );
        }
    }
    println!("ratio = peer mean ms per frame / ours; the peer (GMR) has no wrist box, so both rows compare with its one run");
}

/// The BEAT sample at 15 Hz (it is BEAT's 15 fps cache under a 120 fps header).
fn beat_motion(path: &Path) -> MotionFile {
    let spec = CorpusSpec::find("beat").expect("the beat spec");
    let takes = load_segments(path, &spec, Some(15.0)).expect("the BEAT sample loads");
    let features = takes[0].features().expect("the BEAT sample encodes");
    MotionFile {
        fps: 15.0,
        corpus: "beat".into(),
        source_file: "beat".into(),
        segment: None,
        workspace: None,
        window_workspaces: None,
        features: features.iter().map(|f| f.map(|v| v as f32)).collect(),
    }
}

/// The motion's normalised wrist envelope, halved about its centre.
fn half_envelope(motion: &MotionFile) -> [f64; 6] {
    let (wrists, _) = motion.decoded();
    let mut out = [0.0; 6];
    for axis in 0..3 {
        let values = wrists.chunks(3).map(|w| w[axis] as f64 / ARM_LENGTH_M);
        let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (centre, half) = ((lo + hi) / 2.0, (hi - lo) / 4.0);
        out[2 * axis] = centre - half;
        out[2 * axis + 1] = centre + half;
    }
    out
}

/// Median µs per frame over `repeats` whole runs, and QPs per frame.
fn ours(
    profile: &Profile,
    frames: &[FrameTarget],
    workspace: Option<&WorkspaceBox>,
    repeats: usize,
) -> (f64, f64) {
    let mut retargeter = Retargeter::new(profile);
    let mut times = Vec::new();
    let mut qps = 0.0;
    for _ in 0..repeats.max(1) + 1 {
        let started = Instant::now();
        let run = retargeter
            .run(frames, 1.0 / 15.0, workspace)
            .expect("the QP solves");
        times.push(started.elapsed().as_secs_f64() * 1e6 / frames.len() as f64);
        qps = run.ticks.iter().map(|t| t.solves).sum::<usize>() as f64 / frames.len() as f64;
    }
    times.remove(0); // the first run warms caches
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], qps)
}

/// Runs the peer on the same targets: its mean ms per frame, or `None`
/// (with the reason on stderr) when it cannot run.
fn peer(
    root: &Path,
    profile: &Profile,
    raw: &RawProfile,
    urdf: &Path,
    frames: &[FrameTarget],
    dir: &Path,
    repeats: usize,
) -> Option<f64> {
    let targets = dir.join(format!("{}.json", profile.name));
    std::fs::write(
        &targets,
        peer_targets(profile, raw, urdf, frames).to_string(),
    )
    .expect("targets written");
    let output = Command::new("python3")
        .arg(root.join("scripts/bench_retarget_peer.py"))
        .arg("--targets")
        .arg(&targets)
        .args(["--repeat", &repeats.to_string(), "--json"])
        .output();
    match output {
        Ok(out) if out.status.success() => {
            let summary: serde_json::Value =
                serde_json::from_slice(&out.stdout).expect("peer JSON");
            eprintln!(
                "peer {} on {}: median {:.3} ms, {:.2} QPs/frame, wrist error {:.2} mm mean",
                summary["peer"].as_str().unwrap_or("?"),
                profile.name,
                summary["per_frame_ms"]["median"]
                    .as_f64()
                    .unwrap_or(f64::NAN),
                summary["qp_per_frame"].as_f64().unwrap_or(f64::NAN),
                summary["position_error_m"]["mean"]
                    .as_f64()
                    .unwrap_or(f64::NAN)
                    * 1e3
            );
            summary["per_frame_ms"]["mean"].as_f64()
        }
        Ok(out) => {
            eprintln!(
                "peer failed on {}: {}",
                profile.name,
                String::from_utf8_lossy(&out.stderr)
            );
            None
        }
        Err(e) => {
            eprintln!("peer: cannot run python3: {e}");
            None
        }
    }
}

/// The peer's targets file: what GMR would track for our direction targets.
fn peer_targets(
    profile: &Profile,
    raw: &RawProfile,
    urdf: &Path,
    frames: &[FrameTarget],
) -> serde_json::Value {
    let neutral = poses(&profile.kinematics, &profile.neutral);
    let names = [&raw.left, &raw.right];
    let frames: Vec<_> = frames
        .iter()
        .map(|frame| {
            let mut sides = serde_json::Map::new();
            for (side, arm) in profile.arms.iter().enumerate() {
                let target = &frame[side];
                let elbow = neutral[arm.shoulder].translation + target.upper * arm.upper_m;
                let wrist = elbow + target.fore * arm.fore_m;
                // R maps the palm link's axes onto the target axes.
                let local = Matrix3::from_columns(&[
                    arm.palm_forward,
                    arm.palm_normal,
                    arm.palm_forward.cross(&arm.palm_normal),
                ]);
                let goal = Matrix3::from_columns(&[
                    target.palm_forward,
                    target.palm_normal,
                    target.palm_forward.cross(&target.palm_normal),
                ]);
                let palm = goal * local.transpose();
                let rows: Vec<Vec<f64>> = (0..3)
                    .map(|r| (0..3).map(|c| palm[(r, c)]).collect())
                    .collect();
                sides.insert(
                    ["left", "right"][side].into(),
                    serde_json::json!({
                        "elbow": elbow.as_slice(),
                        "wrist": wrist.as_slice(),
                        "palm": rows,
                    }),
                );
            }
            serde_json::Value::Object(sides)
        })
        .collect();
    let variables = profile.kinematics.variables();
    let velocity: serde_json::Map<_, _> = variables
        .iter()
        .zip(&profile.velocity)
        .map(|(v, limit)| (v.name.clone(), serde_json::json!(limit)))
        .collect();
    let arm = |a: &gestadapt_robots::profile::RawArm| serde_json::json!({"elbow": a.elbow, "wrist": a.wrist, "palm": a.palm});
    serde_json::json!({
        "robot": profile.name,
        "model": urdf,
        "base": raw.base,
        "fps": 15.0,
        "joints": variables.iter().map(|v| &v.name).collect::<Vec<_>>(),
        "velocity_limits": velocity,
        "arms": {"left": arm(names[0]), "right": arm(names[1])},
        "frames": frames,
    })
}
