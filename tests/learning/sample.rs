//! `gestadapt sample` end to end on a tiny model trained on the synthetic
//! build, with real BEAT speech: the outputs and their length, the BVH read
//! back by bvhio, guidance against none on the same seed, divergence,
//! per-window boxes and bad input.
//!
//! The test model is trained for 300 updates: enough for the guidance to
//! act, far too few for its clean estimates to stay in the data's range
//! (the default divergence bound reports it). Tests of the mechanics lift
//! the bound with `--divergence-bound`; the divergence test keeps it.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gestadapt_dataset::features::decode;
use gestadapt_dataset::motion_file::MotionFile;

use crate::common::{gestadapt, json, oracle_positions, python_has, s, shared};
use crate::dataset::bvh_export::worst_error_m;

const SPEECH: &str = "samples/beat/2_scott_0_1_1.wav";
const BOX: &str = "-0.3,0.3,-0.6,0.0,0.2,0.6";

/// A tiny model trained on the train tests' build, once per test run.
pub fn model() -> &'static Path {
    static MODEL: OnceLock<PathBuf> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("sample-model");
        let _ = std::fs::remove_dir_all(&dir);
        let shards = crate::learning::train::fixture();
        let o = gestadapt(&[
            "train",
            "--shards",
            s(shards),
            "--preset",
            "tiny",
            "--steps",
            "300",
            "--out",
            s(&dir),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        dir
    })
}

/// Runs `sample` on the model and `speech` with extra arguments.
fn sample(speech: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "sample",
        "--checkpoint",
        s(model()),
        "--audio",
        s(speech),
        "--out",
        s(out),
        "--json",
    ];
    args.extend(extra);
    gestadapt(&args)
}

#[test]
fn sample_writes_the_whole_audio_as_motion_and_bvh_that_bvhio_reads() {
    let test = "sample_writes_the_whole_audio_as_motion_and_bvh_that_bvhio_reads";
    let Some(speech) = shared(test, SPEECH) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let workspace = format!("--workspace={BOX}");
    let summary = json(&sample(
        &speech,
        &out,
        &[
            &workspace,
            "--duration",
            "5.3",
            "--sampler",
            "ddim",
            "--steps",
            "10",
            "--divergence-bound",
            "1e6",
        ],
    ));
    // 5.3 s at 16 kHz = 84,800 samples: ⌈15 · 84800 / 16000⌉ = 80 frames in
    // three windows (30 + 30 + 20).
    assert_eq!(summary["frames"], 80);
    assert_eq!(summary["windows"], 3);
    assert_eq!(summary["steps"], 10);
    let per_window = summary["per_window"].as_array().unwrap();
    assert_eq!(per_window[2]["frames"], 20);
    let motion = MotionFile::read(&out.join("motion.parquet")).unwrap();
    assert_eq!(motion.features.len(), 80);
    assert_eq!(motion.fps, 15.0);
    assert_eq!(motion.workspace, Some([-0.3, 0.3, -0.6, 0.0, 0.2, 0.6]));
    // The summary's mean violation is the mean of its windows'.
    let mean: f64 = per_window
        .iter()
        .map(|w| w["violation_cm"].as_f64().unwrap())
        .sum::<f64>()
        / 3.0;
    assert!((summary["violation_cm"].as_f64().unwrap() - mean).abs() < 1e-9);
    assert!(summary["jerk_cm_s3"].as_f64().unwrap() > 0.0);
    let on_disk: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(on_disk["violation_cm"], summary["violation_cm"]);

    if !python_has(test, &["numpy", "bvhio"]) {
        return;
    }
    let frames: Vec<_> = motion
        .features
        .iter()
        .map(|f| decode(&f.map(f64::from)))
        .collect();
    let (names, positions) = oracle_positions("bvhio", &out.join("motion.bvh"));
    assert_eq!(positions.len(), 80);
    // bvhio computes in f32: 1e-5 m is ~100 f32 ulps of a 1 m coordinate.
    let worst = worst_error_m(
        &frames,
        &names,
        |f, k| {
            [
                positions[f][3 * k],
                positions[f][3 * k + 1],
                positions[f][3 * k + 2],
            ]
        },
        1e-5,
    );
    eprintln!("{test}: bvhio FK vs the motion file's joints, worst {worst:.2e} m");
}

#[test]
fn guidance_lowers_the_violation_on_the_same_seed() {
    let test = "guidance_lowers_the_violation_on_the_same_seed";
    let Some(speech) = shared(test, SPEECH) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let workspace = format!("--workspace={BOX}");
    let run = |name: &str, g: &str| {
        let out = dir.path().join(name);
        json(&sample(
            &speech,
            &out,
            &[
                &workspace,
                "--duration",
                "8",
                "--guidance",
                g,
                "--divergence-bound",
                "1e6",
                "--seed",
                "5",
            ],
        ))
    };
    let (free, guided, again) = (run("g0", "0"), run("g96", "96"), run("g0-again", "0"));
    let v = |s: &serde_json::Value| s["violation_cm"].as_f64().unwrap();
    eprintln!(
        "{test}: mean violation {:.2} cm at G = 0, {:.2} cm at G = 96",
        v(&free),
        v(&guided)
    );
    assert_eq!(free["windows"], 4);
    assert!(
        v(&guided) < v(&free),
        "G = 96: {} cm, G = 0: {} cm",
        v(&guided),
        v(&free)
    );
    // The same seed and settings give the same motion, byte for byte.
    let bytes = |name: &str| std::fs::read(dir.path().join(name).join("motion.parquet")).unwrap();
    assert_eq!(bytes("g0"), bytes("g0-again"));
    assert_eq!(v(&free), v(&again));
}

#[test]
fn a_divergence_is_reported_and_writes_no_motion() {
    let test = "a_divergence_is_reported_and_writes_no_motion";
    let Some(speech) = shared(test, SPEECH) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A stale motion from an earlier run must not survive.
    std::fs::write(out.join("motion.parquet"), b"stale").unwrap();
    let workspace = format!("--workspace={BOX}");
    let o = sample(
        &speech,
        &out,
        &[
            &workspace,
            "--duration",
            "2",
            "--sampler",
            "ddim",
            // A bound inside the features' own range: the first clean
            // estimate checked reaches past it. (A huge G no longer
            // diverges reliably: the x0-predicting `tiny` answers near the
            // data whatever state the guidance pushes it to.)
            "--divergence-bound",
            "0.5",
        ],
    );
    assert_eq!(o.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("diverged"), "{stderr}");
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        summary["diverged"]
            .as_str()
            .unwrap()
            .contains("beyond ±0.5"),
        "{summary}"
    );
    assert!(summary["violation_cm"].is_null());
    assert!(!out.join("motion.parquet").exists());
    assert!(!out.join("motion.bvh").exists());
    assert!(out.join("summary.json").exists());
}

#[test]
fn per_window_boxes_reach_the_windows_and_the_motion_file() {
    let test = "per_window_boxes_reach_the_windows_and_the_motion_file";
    let Some(speech) = shared(test, SPEECH) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let boxes = dir.path().join("boxes.txt");
    std::fs::write(
        &boxes,
        "# one per window\n-0.3,0.3,-0.6,0,0.2,0.6\n-0.5,0.5,-0.7,0.1,0.1,0.7\n",
    )
    .unwrap();
    // Three seconds (two windows) with the fast sampler, the bound lifted.
    let short = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "--workspaces",
            s(&boxes),
            "--duration",
            "3",
            "--sampler",
            "ddim",
        ];
        args.extend(["--steps", "5", "--divergence-bound", "1e6"]);
        args.extend(extra);
        json(&sample(&speech, out, &args))
    };
    let out = dir.path().join("out");
    let summary = short(&out, &[]);
    assert_eq!(
        summary["per_window"][1]["workspace"],
        serde_json::json!([-0.5, 0.5, -0.7, 0.1, 0.1, 0.7])
    );
    let motion = MotionFile::read(&out.join("motion.parquet")).unwrap();
    assert_eq!(motion.workspace, None);
    assert_eq!(
        motion.window_workspaces,
        Some(vec![
            [-0.3, 0.3, -0.6, 0.0, 0.2, 0.6],
            [-0.5, 0.5, -0.7, 0.1, 0.1, 0.7]
        ])
    );
    // The history is used: starting from the first run's last frames
    // changes the first window.
    let history_out = dir.path().join("from-history");
    let first_motion = out.join("motion.parquet");
    short(&history_out, &["--history", s(&first_motion)]);
    let continued = MotionFile::read(&history_out.join("motion.parquet")).unwrap();
    assert_ne!(continued.features[0], motion.features[0]);

    // Too few boxes, a bad box, or a DDPM with fewer steps: usage errors.
    std::fs::write(&boxes, "-0.3,0.3,-0.6,0,0.2,0.6\n").unwrap();
    let o = sample(
        &speech,
        &out,
        &["--workspaces", s(&boxes), "--duration", "3"],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr)
        .contains("1 workspace boxes given, the audio needs 2 windows"));
    std::fs::write(&boxes, "-0.3,0.3,0.6,0,0.2,0.6\n").unwrap();
    let o = sample(&speech, &out, &["--workspaces", s(&boxes)]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("boxes.txt:1"));
    let workspace = format!("--workspace={BOX}");
    let o = sample(&speech, &out, &[&workspace, "--steps", "20"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sampler ddim"));
}

#[test]
fn a_holistic_model_without_workspace_tokens_samples_unit_features() {
    let test = "a_holistic_model_without_workspace_tokens_samples_unit_features";
    let Some(speech) = shared(test, SPEECH) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = gestadapt(&[
        "train",
        "--shards",
        s(crate::learning::train::fixture()),
        "--preset",
        "tiny",
        "--steps",
        "20",
        "--holistic",
        "--no-workspace",
        "--out",
        s(&run),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.path().join("out");
    let workspace = format!("--workspace={BOX}");
    let o = gestadapt(&[
        "sample",
        "--checkpoint",
        s(&run),
        "--audio",
        s(&speech),
        &workspace,
        "--duration",
        "2",
        "--sampler",
        "ddim",
        "--steps",
        "5",
        "--divergence-bound",
        "1e6",
        "--out",
        s(&out),
        "--json",
    ]);
    let summary = json(&o);
    assert_eq!(summary["frames"], 30);
    // 111-D bone directions come back as valid 123-D features: unit body
    // directions and palm axes.
    let motion = MotionFile::read(&out.join("motion.parquet")).unwrap();
    assert_eq!(motion.features.len(), 30);
    for frame in &motion.features {
        for v in frame[..33].chunks(3) {
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((norm - 1.0).abs() < 1e-5, "{norm}");
        }
    }
}
