//! `gestadapt retarget` and the retargeting library: Jacobians against
//! finite differences and FK against MuJoCo on the three real robots, hard
//! limits over the real BEAT and ZEGGS samples with and without a shrunk
//! box, continuity at the control rate, the output files, and bad input.

use std::path::{Path, PathBuf};
use std::process::Command;

use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_robots::kinematics::Pose;
use gestadapt_robots::profile::{Profile, RawProfile, DEMO_URDF};
use gestadapt_robots::solve::poses;
use nalgebra::{Matrix3, Vector3};

use crate::common::{gestadapt, json, python_has, root, shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

/// The real robots: profile name and URDF under `../shared`.
pub const ROBOTS: [(&str, &str); 3] = [
    ("g1", "robots/unitree_g1/g1_29dof_rev_1_0.urdf"),
    ("gr3", "robots/fourier_gr3/gr3v2_1_1_dummy_hand.urdf"),
    ("reachy2", "robots/reachy2/reachy2.urdf"),
];

/// The MJCF MuJoCo replays each real robot on.
const MJCF: [&str; 3] = [
    "robots/unitree_g1/g1_29dof_rev_1_0.xml",
    "robots/fourier_gr3/gr3v2_1_1_dummy_hand.xml",
    "robots/reachy2/reachy2.xml",
];

fn demo_profile() -> Profile {
    Profile::demo()
}

/// The real robots' profiles, or `None` after a loud skip.
fn real_profiles(test: &str) -> Option<Vec<(Profile, PathBuf)>> {
    ROBOTS
        .iter()
        .map(|(name, urdf)| {
            let urdf = shared(test, urdf)?;
            let (raw, path) = RawProfile::find(name).unwrap();
            Some((raw.resolve(&path, &urdf, None).unwrap(), urdf))
        })
        .collect()
}

/// A seeded generator of configurations inside the joint ranges.
struct Configurations(u64);

impl Configurations {
    fn next_unit(&mut self) -> f64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn next(&mut self, profile: &Profile) -> Vec<f64> {
        profile
            .kinematics
            .variables()
            .iter()
            .map(|v| {
                let (lo, hi) = (v.lower.max(-3.0), v.upper.min(3.0));
                lo + (hi - lo) * self.next_unit()
            })
            .collect()
    }
}

/// The frames a retargeting reads: every arm link of the profile.
fn arm_frames(profile: &Profile) -> Vec<usize> {
    profile
        .arms
        .iter()
        .flat_map(|a| [a.shoulder, a.elbow, a.wrist, a.palm])
        .collect()
}

/// Angular velocity ω with Ṙ = [ω]× R, from R(q + h) and R(q − h).
fn angular_difference(plus: &Matrix3<f64>, minus: &Matrix3<f64>, h: f64) -> Vector3<f64> {
    let m = plus * minus.transpose();
    let skew = (m - m.transpose()) / 2.0;
    Vector3::new(skew[(2, 1)], skew[(0, 2)], skew[(1, 0)]) / (2.0 * h)
}

#[test]
fn jacobians_match_finite_differences_on_every_robot() {
    let mut profiles = vec![demo_profile()];
    match real_profiles("jacobians_match_finite_differences_on_every_robot") {
        Some(real) => profiles.extend(real.into_iter().map(|(p, _)| p)),
        None => return,
    }
    let mut configurations = Configurations(7);
    // Central differences with h = 1e-6 rad: truncation ~h² · |∂³p| ≈ 1e-12 m,
    // rounding ~1e-16 / h ≈ 1e-10; 1e-7 leaves room and still catches a
    // wrong axis or anchor (errors of order the link lengths).
    let h = 1e-6;
    for profile in &profiles {
        let kin = &profile.kinematics;
        let n = kin.variables().len();
        for _ in 0..5 {
            let q = configurations.next(profile);
            let at = poses(kin, &q);
            for frame in arm_frames(profile) {
                let point = at[frame].translation;
                let mut linear = vec![Vector3::zeros(); n];
                let mut angular = vec![Vector3::zeros(); n];
                kin.point_jacobian(&at, frame, &point, &mut linear);
                kin.angular_jacobian(&at, frame, &mut angular);
                for j in 0..n {
                    let moved = |delta: f64| -> Pose {
                        let mut q = q.clone();
                        q[j] += delta;
                        poses(kin, &q)[frame]
                    };
                    let (plus, minus) = (moved(h), moved(-h));
                    let dp = (plus.translation - minus.translation) / (2.0 * h);
                    let dw = angular_difference(&plus.rotation, &minus.rotation, h);
                    assert!(
                        (dp - linear[j]).norm() < 1e-7,
                        "{}: frame {frame}, joint {}: {dp:?} vs {:?}",
                        profile.name,
                        kin.variables()[j].name,
                        linear[j]
                    );
                    assert!(
                        (dw - angular[j]).norm() < 1e-7,
                        "{}: frame {frame}, joint {}: ω {dw:?} vs {:?}",
                        profile.name,
                        kin.variables()[j].name,
                        angular[j]
                    );
                }
            }
        }
    }
}

/// The samples converted into motion files in `dir`: (name, path).
fn sample_motions(test: &str, dir: &Path) -> Option<Vec<(&'static str, PathBuf)>> {
    // The BEAT sample is BEAT's 15 fps training cache under a 120 fps header
    // (samples/README.md), hence --fps 15.
    let beat = shared(test, BEAT_SAMPLE)?;
    let zeggs = shared(test, ZEGGS_SAMPLE)?;
    let mut out = Vec::new();
    for (name, file, fps) in [("beat", beat, Some("15")), ("zeggs", zeggs, None)] {
        let motion = dir.join(format!("{name}.parquet"));
        let mut args = vec!["convert", "-q", "--corpus", name];
        if let Some(fps) = fps {
            args.extend(["--fps", fps]);
        }
        let (file, target) = (file.to_str().unwrap(), motion.to_str().unwrap());
        args.extend([file, "--out", target]);
        let output = gestadapt(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        out.push((name, motion));
    }
    Some(out)
}

/// The normalised wrist envelope of a motion file, shrunk about its centre
/// to `share` of its size on every axis.
fn shrunk_envelope(motion: &Path, share: f64) -> String {
    let (wrists, _) = MotionFile::read(motion).unwrap().decoded();
    let mut bounds = [f64::INFINITY, f64::NEG_INFINITY].repeat(3);
    for w in wrists.chunks(3) {
        for axis in 0..3 {
            let v = w[axis] as f64 / 0.69;
            bounds[2 * axis] = bounds[2 * axis].min(v);
            bounds[2 * axis + 1] = bounds[2 * axis + 1].max(v);
        }
    }
    let mut out = Vec::new();
    for axis in 0..3 {
        let (lo, hi) = (bounds[2 * axis], bounds[2 * axis + 1]);
        let (centre, half) = ((lo + hi) / 2.0, (hi - lo) / 2.0 * share);
        out.push(format!("{:.4}", centre - half));
        out.push(format!("{:.4}", centre + half));
    }
    out.join(",")
}

/// Runs `retarget --json` and returns the summary.
fn retarget(
    robot: &str,
    urdf: Option<&Path>,
    motion: &Path,
    out: &Path,
    extra: &[&str],
) -> serde_json::Value {
    let mut args = vec!["retarget", "--robot", robot, "--json"];
    let urdf_text;
    if let Some(urdf) = urdf {
        urdf_text = urdf.to_str().unwrap().to_string();
        args.extend(["--urdf", &urdf_text]);
    }
    args.extend([
        "--motion",
        motion.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    args.extend(extra);
    json(&gestadapt(&args))
}

/// Joint table (time_s, then joints) from a trajectory CSV.
fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let header = reader.headers().unwrap().iter().map(String::from).collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap().iter().map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// Checks a trajectory file against the resolved profile on its own: every
/// value within range, every step within the velocity limit at `rate_hz`.
fn assert_within_limits(label: &str, profile: &Profile, csv: &Path, rate_hz: f64) {
    let (header, rows) = read_csv(csv);
    let variables = profile.kinematics.variables();
    assert_eq!(header.len(), variables.len() + 1, "{label}");
    for (j, v) in variables.iter().enumerate() {
        assert_eq!(header[j + 1], v.name, "{label}");
        for (k, row) in rows.iter().enumerate() {
            let q = row[j + 1];
            assert!(
                q >= v.lower - 1e-9 && q <= v.upper + 1e-9,
                "{label}: {} = {q} at tick {k}",
                v.name
            );
            if k > 0 {
                let step = (q - rows[k - 1][j + 1]).abs();
                let limit = profile.velocity[j] / rate_hz;
                assert!(
                    step <= limit + 1e-9,
                    "{label}: {} moves {step} > {limit} at tick {k}",
                    v.name
                );
            }
        }
    }
}

#[test]
fn samples_keep_hard_limits_and_a_shrunk_box_lowers_the_violation() {
    let test = "samples_keep_hard_limits_and_a_shrunk_box_lowers_the_violation";
    let dir = tempfile::tempdir().unwrap();
    let Some(motions) = sample_motions(test, dir.path()) else {
        return;
    };
    let Some(profiles) = real_profiles(test) else {
        return;
    };
    for (profile, urdf) in &profiles {
        for (name, motion) in &motions {
            let workspace = format!("--workspace={}", shrunk_envelope(motion, 0.5));
            let free = dir.path().join(format!("{}-{name}-free", profile.name));
            let boxed = dir.path().join(format!("{}-{name}-box", profile.name));
            let without = retarget(&profile.name, Some(urdf), motion, &free, &[]);
            let with = retarget(&profile.name, Some(urdf), motion, &boxed, &[&workspace]);
            let label = format!("{} on {name}", profile.name);
            for (summary, out) in [(&without, &free), (&with, &boxed)] {
                assert_eq!(summary["hard_limit_violations"], 0, "{label}: {summary}");
                assert_within_limits(&label, profile, &out.join("trajectory.csv"), 15.0);
                let margin = summary["min_self_collision_margin_m"].as_f64().unwrap();
                assert!(margin > 0.0, "{label}: capsules {margin} m apart");
            }
            // Unconstrained, the wrists follow the human's directions and
            // leave a box half the envelope's size by centimetres.
            let before = with["workspace_violation_before_cm"]["mean"]
                .as_f64()
                .unwrap();
            let after = with["workspace_violation_after_cm"]["mean"]
                .as_f64()
                .unwrap();
            assert!(before > 2.0, "{label}: {before} cm before");
            // With it, the box holds wherever the velocity limit lets the
            // wrist get there in time (a few fast ticks stay outside).
            assert!(
                after < 0.05 * before && after < 0.1,
                "{label}: {before} → {after} cm"
            );
            let outside = with["ticks_outside_box"].as_u64().unwrap() as f64;
            assert!(
                outside < 0.05 * with["ticks"].as_f64().unwrap(),
                "{label}: {outside} ticks outside"
            );
            // Without a box the directions track closely (BEAT moves
            // smoothly; ZEGGS has fast swings the velocity cap lags behind).
            let error = without["direction_error_deg"]["mean"].as_f64().unwrap();
            assert!(error < 8.0, "{label}: {error}° mean direction error");
            assert!(without["workspace_violation_before_cm"].is_null());
        }
    }
}

/// A two-second arm swing (30 frames at 15 Hz), written as a motion file:
/// upper arms pitch forward and back by ±0.6 rad, forearms bend a little
/// more, palms follow the forearms with their backs facing out.
fn swing_motion(path: &Path) -> MotionFile {
    let unit = |v: Vector3<f64>| v.normalize();
    let features = (0..30)
        .map(|k| {
            let a = 0.6 * (2.0 * std::f64::consts::PI * k as f64 / 30.0).sin();
            let mut f = [0f32; FEATURE_DIM];
            let mut put = |offset: usize, v: Vector3<f64>| {
                for i in 0..3 {
                    f[offset + i] = v[i] as f32;
                }
            };
            // Canonical axes: x left, y up, z forward.
            put(0, Vector3::y());
            put(3, unit(Vector3::new(1.0, -0.1, 0.0)));
            put(6, unit(Vector3::new(-1.0, -0.1, 0.0)));
            for (side, sign) in [(0usize, 1.0), (1, -1.0)] {
                let upper = unit(Vector3::new(0.1 * sign, -a.cos(), a.sin()));
                let fore = unit(Vector3::new(0.05 * sign, -(a + 0.5).cos(), (a + 0.5).sin()));
                put(9 + 6 * side, upper);
                put(12 + 6 * side, fore);
                let out = Vector3::new(sign, 0.0, 0.0);
                let normal = unit(out - fore * out.dot(&fore));
                put(21 + 6 * side, fore);
                put(24 + 6 * side, normal);
                for finger in 0..15 {
                    put(33 + 45 * side + 3 * finger, Vector3::x());
                }
            }
            f
        })
        .collect();
    let motion = MotionFile {
        fps: 15.0,
        corpus: "synthetic".into(),
        source_file: "swing".into(),
        segment: None,
        workspace: None,
        window_workspaces: None,
        features,
    };
    motion.write(path).unwrap();
    motion
}

#[test]
fn a_control_rate_resamples_and_keeps_the_velocity_limit_per_tick() {
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("swing.parquet");
    swing_motion(&motion);
    let out = dir.path().join("out");
    let summary = retarget("demo", None, &motion, &out, &["--rate", "60"]);
    // 29 frame intervals at 15 Hz = 1.9333 s; at 60 Hz that is 116 ticks
    // after the first.
    assert_eq!(summary["ticks"], 117);
    assert_eq!(summary["rate_hz"], 60.0);
    assert_eq!(summary["hard_limit_violations"], 0);
    let (header, rows) = read_csv(&out.join("trajectory.csv"));
    assert_eq!(header[0], "time_s");
    assert_eq!(rows.len(), 117);
    assert!((rows[116][0] - 116.0 / 60.0).abs() < 1e-12);
    assert_within_limits(
        "demo at 60 Hz",
        &demo_profile(),
        &out.join("trajectory.csv"),
        60.0,
    );
    let error = summary["direction_error_deg"]["mean"].as_f64().unwrap();
    assert!(
        error < 2.0,
        "{error}° on a slow swing the demo robot can follow"
    );
}

#[test]
fn the_parquet_trajectory_holds_the_csv_values_and_metadata() {
    use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("swing.parquet");
    swing_motion(&motion);
    let out = dir.path().join("out");
    retarget("demo", None, &motion, &out, &[]);
    let (header, rows) = read_csv(&out.join("trajectory.csv"));
    let file = std::fs::File::open(out.join("trajectory.parquet")).unwrap();
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).unwrap();
    let metadata = builder.schema().metadata().clone();
    assert_eq!(metadata["gestadapt.schema"], "gestadapt.trajectory/1");
    assert_eq!(metadata["robot"], "demo");
    let batch = builder.build().unwrap().next().unwrap().unwrap();
    assert_eq!(batch.num_rows(), rows.len());
    for (c, name) in header.iter().enumerate() {
        let column = batch
            .column_by_name(name)
            .unwrap()
            .as_any()
            .downcast_ref::<arrow::array::Float64Array>()
            .unwrap();
        for (k, row) in rows.iter().enumerate() {
            // CSV holds the shortest round-trip text of each f64.
            assert_eq!(column.value(k), row[c], "{name} at {k}");
        }
    }
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        summary["joints"].as_array().unwrap().len(),
        header.len() - 1
    );
    // The wrist figures are PNGs.
    for figure in ["wrists_front.png", "wrists_side.png"] {
        let bytes = std::fs::read(out.join(figure)).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n") && bytes.len() > 10_000,
            "{figure}"
        );
    }
    // The same motion gives the same bytes (the summary alone holds timings).
    let again = dir.path().join("again");
    retarget("demo", None, &motion, &again, &[]);
    for file in ["trajectory.csv", "trajectory.parquet"] {
        let (a, b) = (
            std::fs::read(out.join(file)),
            std::fs::read(again.join(file)),
        );
        assert_eq!(a.unwrap(), b.unwrap(), "{file}");
    }
}

/// Runs `retarget --motion MOTION --out OUT` with `args` and checks the exit
/// code and that stderr holds `message`.
fn assert_fails(motion: &Path, out: &Path, args: &[&str], code: i32, message: &str) {
    let mut all = vec![
        "retarget",
        "--motion",
        motion.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    all.extend(args);
    let output = gestadapt(&all);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(code), "{args:?}: {stderr}");
    assert!(stderr.contains(message), "{args:?}: {stderr}");
}

#[test]
fn bad_input_gets_a_clear_error_and_an_unreachable_box_still_a_trajectory() {
    let dir = tempfile::tempdir().unwrap();
    let motion_path = dir.path().join("swing.parquet");
    let mut motion = swing_motion(&motion_path);
    let out = dir.path().join("out");
    let demo = ["--robot", "demo"];

    // NaN in the motion: exit 1, naming the file, frame and dimension.
    motion.features[5][10] = f32::NAN;
    let nan_path = dir.path().join("nan.parquet");
    motion.write(&nan_path).unwrap();
    assert_fails(
        &nan_path,
        &out,
        &demo,
        1,
        "nan.parquet: frame 5: feature 10 is NaN",
    );

    // Bad boxes: exit 2, naming the bounds.
    let empty = [&demo[..], &["--workspace=0.5,0.1,-1,1,-1,1"]].concat();
    assert_fails(
        &motion_path,
        &out,
        &empty,
        2,
        "workspace is empty: lx 0.5 > ux 0.1",
    );
    let short = [&demo[..], &["--workspace=1,2,3"]].concat();
    assert_fails(
        &motion_path,
        &out,
        &short,
        2,
        "needs 6 values lx,ux,ly,uy,lz,uz, found 3",
    );

    // A box far to the left: unreachable, still a trajectory, the violation
    // reported and the hard limits kept.
    let summary = retarget(
        "demo",
        None,
        &motion_path,
        &out,
        &["--workspace=3,4,-0.2,0.2,0,0.5"],
    );
    assert_eq!(summary["ticks_outside_box"], summary["ticks"]);
    let after = summary["workspace_violation_after_cm"]["mean"]
        .as_f64()
        .unwrap();
    let before = summary["workspace_violation_before_cm"]["mean"]
        .as_f64()
        .unwrap();
    // The box starts 3 × 0.69 × 0.826 m = 1.71 m left of the spine, beyond
    // any reach: the wrists stay over a metre away, but strain towards it.
    assert!(after > 100.0 && after < before, "{before} → {after} cm");
    assert_eq!(summary["hard_limit_violations"], 0);
    assert!(out.join("trajectory.csv").exists());

    // A URDF without a link the profile names: exit 2, naming both.
    let urdf = dir.path().join("renamed.urdf");
    std::fs::write(&urdf, DEMO_URDF.replace("\"left_palm\"", "\"left_hand\"")).unwrap();
    let renamed = [&demo[..], &["--urdf", urdf.to_str().unwrap()]].concat();
    let message = "renamed.urdf: no link `left_palm` (the profile names it as the left palm)";
    assert_fails(&motion_path, &out, &renamed, 2, message);

    // Not a URDF at all, an unknown robot, a real robot without --urdf.
    let not_urdf = [&demo[..], &["--urdf", motion_path.to_str().unwrap()]].concat();
    assert_fails(
        &motion_path,
        &out,
        &not_urdf,
        2,
        "swing.parquet: cannot read the URDF",
    );
    let message = "no robot profile `atlas` (built in: demo, g1, gr3, reachy2)";
    assert_fails(&motion_path, &out, &["--robot", "atlas"], 2, message);
    assert_fails(
        &motion_path,
        &out,
        &["--robot", "g1"],
        2,
        "--urdf is required for robot `g1`",
    );
}

/// The files in `dir` (none when it does not exist).
fn files_in(dir: &Path) -> Vec<String> {
    match std::fs::read_dir(dir) {
        Ok(entries) => {
            let mut names: Vec<String> = entries
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            names.sort();
            names
        }
        Err(_) => Vec::new(),
    }
}

/// Issue 20: hostile URDFs, rates and boxes are refused with the file, the
/// value and the limit named, and a failed run leaves no output file.
#[test]
fn hostile_urdfs_rates_and_boxes_are_refused_and_leave_no_output() {
    let dir = tempfile::tempdir().unwrap();
    let motion_path = dir.path().join("swing.parquet");
    let mut motion = swing_motion(&motion_path);
    let out = dir.path().join("out");
    let with_urdf = |name: &str, text: String| {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        [
            "--robot".to_string(),
            "demo".into(),
            "--urdf".into(),
            path.to_str().unwrap().into(),
        ]
    };
    let check = |args: &[String], code: i32, message: &str| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_fails(&motion_path, &out, &args, code, message);
        assert_eq!(files_in(&out), Vec::<String>::new(), "{args:?} left output");
    };
    let closing = "</robot>";
    assert!(DEMO_URDF.contains(closing));

    // A loop of joints (head → torso closes torso → head): it used to
    // retarget with exit 0, the loop being off the arms' paths.
    let looped = DEMO_URDF.replace(
        closing,
        r#"<joint name="demo_loop" type="fixed"><parent link="head"/><child link="torso"/></joint></robot>"#,
    );
    check(
        &with_urdf("loop.urdf", looped),
        2,
        "loop.urdf: joint `neck_fixed` closes a loop of joints (neck_fixed → demo_loop) \
         through link `head`; a URDF's joints must form a tree",
    );
    // A joint naming a link the URDF does not define.
    let ghost = DEMO_URDF.replace(
        closing,
        r#"<link name="hat"/><joint name="extra" type="fixed"><parent link="ghost"/><child link="hat"/></joint></robot>"#,
    );
    check(
        &with_urdf("ghost.urdf", ghost),
        2,
        "ghost.urdf: joint `extra` names parent link `ghost`, which the URDF does not define",
    );
    // A NaN origin: once reported as `robots/demo.toml: scale NaN`.
    let elbow = r#"<origin xyz="0 0 -0.30" rpy="0 0 0"/>"#;
    assert!(DEMO_URDF.contains(elbow));
    let nan = DEMO_URDF.replacen(elbow, r#"<origin xyz="0 0 NaN" rpy="0 0 0"/>"#, 1);
    check(
        &with_urdf("nan.urdf", nan),
        2,
        "nan.urdf: joint `left_elbow_joint`: origin xyz [0.0, 0.0, NaN] is not finite",
    );

    // A control rate beyond the cap (it aborted on a 755 GB allocation).
    let demo = |extra: &[&str]| -> Vec<String> {
        ["--robot", "demo"]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    check(
        &demo(&["--rate", "1e9"]),
        2,
        "--rate is 1000000000 Hz, above the limit max_control_rate = 1000 \
         (raise it with --limit max_control_rate=VALUE)",
    );
    // Boxes beyond reach: refused before any work (they overflowed, and
    // left trajectory.* and summary.json behind).
    for (box_, bound) in [
        ("--workspace=-1e300,1e300,-1,1,-1,1", "lx = -1e300"),
        ("--workspace=-0.5,0.5,-0.5,0.5,0,300", "uz = 300"),
    ] {
        check(
            &demo(&[box_]),
            2,
            &format!("--workspace: workspace bound {bound} puts a face"),
        );
    }
    assert_fails(
        &motion_path,
        &out,
        &["--robot", "demo", "--workspace=-0.5,0.5,-0.5,0.5,0,300"],
        2,
        "beyond the limit of ±100 m",
    );
    // The motion file's own box: bad data, exit 1, naming the file.
    motion.workspace = Some([-0.5, 0.5, -0.5, 0.5, 0.0, 1e6]);
    let far = dir.path().join("far.parquet");
    motion.write(&far).unwrap();
    assert_fails(
        &far,
        &out,
        &["--robot", "demo"],
        1,
        "far.parquet: the motion file's box: workspace bound uz = 1000000 puts a face",
    );
    assert_eq!(files_in(&out), Vec::<String>::new());

    // An output that cannot be written (a directory where a figure goes):
    // none of the run's files stay, an earlier run's other files do.
    std::fs::create_dir_all(out.join("wrists_side.png").join("x")).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    assert_fails(
        &motion_path,
        &out,
        &["--robot", "demo"],
        1,
        "wrists_side.png",
    );
    assert_eq!(files_in(&out), ["notes.txt", "wrists_side.png"]);
}

/// Writes configurations as a trajectory CSV (time_s, then joints).
fn write_trajectory(path: &Path, profile: &Profile, configurations: &[Vec<f64>]) {
    let mut writer = csv::Writer::from_path(path).unwrap();
    let mut header = vec!["time_s".to_string()];
    header.extend(
        profile
            .kinematics
            .variables()
            .iter()
            .map(|v| v.name.clone()),
    );
    writer.write_record(&header).unwrap();
    for (k, q) in configurations.iter().enumerate() {
        let mut record = vec![(k as f64 / 15.0).to_string()];
        record.extend(q.iter().map(f64::to_string));
        writer.write_record(&record).unwrap();
    }
    writer.flush().unwrap();
}

/// `scripts/replay_mujoco.py` on `model`: its JSON output.
fn replay(
    model: &Path,
    trajectory: &Path,
    base: &str,
    bodies: &[String],
    out: &Path,
) -> serde_json::Value {
    let output = Command::new("python3")
        .arg(root().join("scripts/replay_mujoco.py"))
        .arg("--model")
        .arg(model)
        .arg("--trajectory")
        .arg(trajectory)
        .args([
            "--base",
            base,
            "--bodies",
            &bodies.join(","),
            "--jacobians",
            "--out",
        ])
        .arg(out)
        .output()
        .expect("python3 runs");
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap()
}

fn vector(value: &serde_json::Value) -> Vector3<f64> {
    Vector3::from_fn(|i, _| value[i].as_f64().unwrap())
}

/// Compares our FK and Jacobians with MuJoCo's on `models` (each with the
/// links to compare) at 12 seeded configurations.
fn assert_matches_mujoco(
    profile: &Profile,
    raw: &RawProfile,
    models: &[(PathBuf, Vec<String>)],
    dir: &Path,
    seed: u64,
) {
    let mut configurations = Configurations(seed);
    let qs: Vec<Vec<f64>> = (0..12).map(|_| configurations.next(profile)).collect();
    let trajectory = dir.join(format!("{}.csv", profile.name));
    write_trajectory(&trajectory, profile, &qs);
    let n = profile.kinematics.variables().len();
    for (m, (model, names)) in models.iter().enumerate() {
        let out = dir.join(format!("{}-{m}.json", profile.name));
        let reference = replay(model, &trajectory, &raw.base, names, &out);
        assert_eq!(
            reference["limit_violations"]
                .as_object()
                .map_or(0, |v| v.len()),
            0
        );
        for (k, q) in qs.iter().enumerate() {
            let at = poses(&profile.kinematics, q);
            let frame = &reference["frames"][k];
            for name in names {
                let label = format!("{} {} {name} at config {k}", profile.name, model.display());
                let id = profile.kinematics.frame(name).unwrap();
                let body = &frame["bodies"][name.as_str()];
                // 1e-4 m: the MJCF files round the URDF's numbers (they agree
                // with each other to ~6e-7 m).
                let error = (vector(&body["position"]) - at[id].translation).norm();
                assert!(error < 1e-4, "{label}: {error} m");
                let rotation = Matrix3::from_fn(|r, c| body["rotation"][r][c].as_f64().unwrap());
                let angle = (rotation.transpose() * at[id].rotation - Matrix3::identity()).norm();
                assert!(angle < 1e-4, "{label}: rotation off by {angle}");
                // Jacobians of the body origin, one column per variable.
                let jacobian = &frame["jacobians"][name.as_str()];
                let mut linear = vec![Vector3::zeros(); n];
                let mut angular = vec![Vector3::zeros(); n];
                profile
                    .kinematics
                    .point_jacobian(&at, id, &at[id].translation, &mut linear);
                profile.kinematics.angular_jacobian(&at, id, &mut angular);
                for j in 0..n {
                    let column =
                        |key: &str| Vector3::from_fn(|r, _| jacobian[key][r][j].as_f64().unwrap());
                    let (dl, da) = (
                        (column("linear") - linear[j]).norm(),
                        (column("angular") - angular[j]).norm(),
                    );
                    assert!(dl < 1e-4 && da < 1e-4, "{label}, joint {j}: {dl}, {da}");
                }
            }
        }
    }
}

/// The arm links a profile names: shoulder, elbow, wrist, palm per arm.
fn link_names(raw: &RawProfile) -> Vec<String> {
    [&raw.left, &raw.right]
        .iter()
        .flat_map(|a| {
            [
                a.shoulder.clone(),
                a.elbow.clone(),
                a.wrist.clone(),
                a.palm.clone(),
            ]
        })
        .collect()
}

#[test]
fn fk_and_jacobians_match_mujoco_on_every_robot() {
    let test = "fk_and_jacobians_match_mujoco_on_every_robot";
    if !python_has(test, &["mujoco", "numpy"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    // Our own demo robot, which MuJoCo compiles from its URDF.
    let urdf = dir.path().join("demo_humanoid.urdf");
    std::fs::write(&urdf, DEMO_URDF).unwrap();
    let (raw, _) = RawProfile::find("demo").unwrap();
    assert_matches_mujoco(
        &demo_profile(),
        &raw,
        &[(urdf, link_names(&raw))],
        dir.path(),
        3,
    );
    let Some(profiles) = real_profiles(test) else {
        return;
    };
    for (i, ((profile, urdf), mjcf)) in profiles.iter().zip(MJCF).enumerate() {
        let Some(mjcf) = shared(test, mjcf) else {
            return;
        };
        let (raw, _) = RawProfile::find(&profile.name).unwrap();
        let names = link_names(&raw);
        // The MJCF merges fixed links into their parents (G1's rubber hands),
        // so it is compared on the moving links; MuJoCo's own URDF import
        // (static bodies kept) covers the palms too.
        let moving: Vec<String> = names
            .iter()
            .filter(|l| **l != raw.left.palm && **l != raw.right.palm)
            .cloned()
            .collect();
        let models = [(mjcf, moving), (urdf.clone(), names)];
        assert_matches_mujoco(profile, &raw, &models, dir.path(), 11 + i as u64);
    }
}

#[test]
fn the_replay_and_peer_scripts_pass_their_own_tests() {
    let test = "the_replay_and_peer_scripts_pass_their_own_tests";
    if !python_has(test, &["mujoco", "mink", "daqp", "numpy", "pyarrow"]) {
        return;
    }
    let run = Command::new("python3")
        .arg(root().join("scripts/test_replay_mujoco.py"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "{}\n{stderr}",
        String::from_utf8_lossy(&run.stdout)
    );
    assert!(stderr.contains("OK"), "{stderr}");
}

#[test]
fn mujoco_finds_no_limit_violation_in_a_retargeted_sample() {
    let test = "mujoco_finds_no_limit_violation_in_a_retargeted_sample";
    if !python_has(test, &["mujoco", "numpy", "pyarrow"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let Some(motions) = sample_motions(test, dir.path()) else {
        return;
    };
    let Some(profiles) = real_profiles(test) else {
        return;
    };
    let Some(mjcf) = shared(test, MJCF[1]) else {
        return;
    };
    let (profile, urdf) = &profiles[1];
    let out = dir.path().join("gr3");
    let summary = retarget(
        &profile.name,
        Some(urdf),
        &motions[0].1,
        &out,
        &["--rate", "50"],
    );
    let (raw, _) = RawProfile::find("gr3").unwrap();
    let bodies = vec![raw.left.wrist.clone(), raw.right.wrist.clone()];
    let replayed = replay(
        &mjcf,
        &out.join("trajectory.parquet"),
        &raw.base,
        &bodies,
        &dir.path().join("replay.json"),
    );
    // MuJoCo's own joint ranges (from the MJCF, not our URDF reading).
    let violations = replayed["limit_violations"]
        .as_object()
        .map_or(0, |m| m.len());
    assert_eq!(violations, 0, "{}", replayed["limit_violations"]);
    let frames = replayed["frames"].as_array().unwrap();
    assert_eq!(frames.len() as u64, summary["ticks"].as_u64().unwrap());
}

#[test]
fn a_motion_file_pyarrow_rewrote_with_its_default_snappy_retargets_the_same() {
    let test = "a_motion_file_pyarrow_rewrote_with_its_default_snappy_retargets_the_same";
    if !python_has(test, &["pyarrow"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("swing.parquet");
    swing_motion(&motion);
    let snappy = dir.path().join("snappy.parquet");
    // pyarrow's default codec is snappy; the schema metadata travels along.
    let code = "import sys, pyarrow.parquet as pq; pq.write_table(pq.read_table(sys.argv[1]), sys.argv[2])";
    let status = Command::new("python3")
        .args(["-c", code])
        .arg(&motion)
        .arg(&snappy)
        .status()
        .unwrap();
    assert!(status.success());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    retarget("demo", None, &motion, &a, &[]);
    retarget("demo", None, &snappy, &b, &[]);
    let csv = |d: &Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert_eq!(csv(&a), csv(&b));
}
