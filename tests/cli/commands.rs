//! The `gestadapt` binary: the acceptance commands, exit codes and the
//! motion file as other Parquet readers see it.

use std::path::Path;
use std::process::Command;

use gestadapt_dataset::features::decode;
use gestadapt_dataset::motion_file::MotionFile;

use crate::common::{gestadapt, json, python_has, shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

#[test]
fn inspect_beat_sample_json() {
    let Some(path) = shared("inspect_beat_sample_json", BEAT_SAMPLE) else {
        return;
    };
    let report = json(&gestadapt(&[
        "inspect",
        path.to_str().unwrap(),
        "--fps",
        "15",
        "--json",
    ]));
    assert_eq!(report["corpus"], "beat");
    assert_eq!(report["frames"], 957);
    assert_eq!(report["declared_frames"], 7669.0);
    assert_eq!(report["fps"]["effective"], 15.0);
    assert_eq!(report["fps"]["header"], 120.0);
    assert_eq!(report["duration_s"], 63.8);
    assert_eq!(report["joints_found"].as_array().unwrap().len(), 38);
    assert_eq!(report["joints_missing"].as_array().unwrap().len(), 0);
}

#[test]
fn check_representation_zeggs_sample_json() {
    let Some(path) = shared("check_representation_zeggs_sample_json", ZEGGS_SAMPLE) else {
        return;
    };
    let report = json(&gestadapt(&[
        "check-representation",
        path.to_str().unwrap(),
        "--corpus",
        "zeggs",
        "--json",
    ]));
    assert_eq!(report["frames"], 1033);
    assert_eq!(report["fps"], 30.0);
    let mean = report["palm_orientation_error_deg_mean"].as_f64().unwrap();
    let max = report["palm_orientation_error_deg_max"].as_f64().unwrap();
    assert!(mean > 0.0 && mean < 0.6 && max >= mean, "{report}");
    assert!(
        report["wrist_error_source_lengths_cm_max"]
            .as_f64()
            .unwrap()
            < 1e-3
    );
}

fn assert_motion_file_consistent(out: &Path, frames: usize) {
    let motion = MotionFile::read(out).unwrap();
    assert_eq!(motion.features.len(), frames);
    assert_eq!(motion.fps, 15.0);
    let (wrists, joints) = motion.decoded();
    let positions = decode(&motion.features[10].map(f64::from));
    assert!((f64::from(wrists[60]) - positions[6].x).abs() < 1e-6);
    assert_eq!(&joints[114 * 10 + 18..114 * 10 + 21], &wrists[60..63]);
}

#[test]
fn convert_zeggs_sample_reads_back_with_pyarrow() {
    let test = "convert_zeggs_sample";
    let Some(path) = shared(test, ZEGGS_SAMPLE) else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("take.parquet");
    let summary = json(&gestadapt(&[
        "convert",
        path.to_str().unwrap(),
        "--corpus",
        "zeggs",
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(summary["frames"], 1033);
    assert_motion_file_consistent(&out, 1033);
    // The same input gives the same bytes (metadata order included).
    let again = dir.path().join("again.parquet");
    let status = gestadapt(&[
        "convert",
        path.to_str().unwrap(),
        "--corpus",
        "zeggs",
        "--out",
        again.to_str().unwrap(),
    ])
    .status;
    assert!(status.success());
    assert_eq!(std::fs::read(&out).unwrap(), std::fs::read(&again).unwrap());
    std::fs::remove_file(&again).unwrap();
    // Nothing but the output is left in the directory (no temporary file).
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    if !python_has(test, &["pyarrow", "numpy"]) {
        return;
    }
    let script = r#"
import sys, numpy as np, pyarrow.parquet as pq
t = pq.read_table(sys.argv[1])
m = t.schema.metadata
assert m[b"gestadapt.schema"] == b"gestadapt.motion/1", m
assert m[b"corpus"] == b"zeggs" and m[b"fps"] == b"15", m
assert t.column_names == ["frame", "features", "wrists", "joints"], t.column_names
f = np.array(t["features"].to_pylist(), dtype=np.float64)
w = np.array(t["wrists"].to_pylist())
j = np.array(t["joints"].to_pylist())
assert f.shape == (1033, 123) and w.shape == (1033, 6) and j.shape == (1033, 114)
assert t["frame"].to_pylist() == list(range(1033))
# Body directions are unit vectors; the wrists are joints 6 and 7.
for k in range(7):
    assert np.allclose(np.linalg.norm(f[:, 3*k:3*k+3], axis=1), 1, atol=1e-6)
assert np.array_equal(w[:, :3], j[:, 18:21]) and np.array_equal(w[:, 3:], j[:, 21:24])
# Canonical arm: the wrist is at most 0.26 + 0.22 + 0.69 m from spine3.
assert np.linalg.norm(w[:, :3], axis=1).max() <= 1.17 + 1e-5
print("ok")
"#;
    let output = Command::new("python3")
        .args(["-c", script])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

#[test]
fn exit_codes_follow_the_design() {
    // Usage and configuration errors: 2.
    let unknown = gestadapt(&["inspect", "x.bvh", "--corpus", "nope"]);
    assert_eq!(unknown.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&unknown.stderr);
    assert!(
        stderr.contains(
            "unknown corpus `nope` (built in: beat, beat2, show, streamer, ted_expressive, trinity, zeggs"
        ),
        "{stderr}"
    );
    assert_eq!(
        gestadapt(&["inspect", "x.bvh", "--fps", "-3"])
            .status
            .code(),
        Some(2)
    );
    assert_eq!(gestadapt(&["frobnicate"]).status.code(), Some(2));
    // Other failures: 1, with the file named.
    let missing = gestadapt(&["inspect", "/nonexistent/take.bvh"]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent/take.bvh"));
    assert_eq!(gestadapt(&["--help"]).status.code(), Some(0));
    // A missing file of another format is a failure too; a file of an
    // extension no built-in corpus has is usage (pass --corpus, 2).
    assert_eq!(gestadapt(&["inspect", "clip.pkl"]).status.code(), Some(1));
    assert_eq!(
        gestadapt(&[
            "inspect",
            "x.bvh",
            "--corpus",
            "beat",
            "--smplx-model",
            "m.npz"
        ])
        .status
        .code(),
        Some(2)
    );
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("clip.pkl");
    std::fs::write(&clip, b"\x80\x02}q\x00.").unwrap();
    let notes = dir.path().join("notes.txt");
    std::fs::write(&notes, "not a recording").unwrap();
    let unfit = gestadapt(&["inspect", notes.to_str().unwrap()]);
    assert_eq!(unfit.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&unfit.stderr);
    assert!(
        stderr.contains("no built-in corpus fits this file; pass --corpus"),
        "{stderr}"
    );
    // A pickle that both SMPL-X pickle corpora refuse alike: that reason.
    let empty = gestadapt(&["inspect", clip.to_str().unwrap()]);
    assert_eq!(empty.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&empty.stderr);
    assert!(
        stderr.contains("clip.pkl") && stderr.contains("lacks the array `global_orient`"),
        "{stderr}"
    );
    // A missing SMPL-X model says how to get one, once.
    let output = gestadapt(&[
        "convert",
        clip.to_str().unwrap(),
        "--corpus",
        "show",
        "--smplx-model",
        "/nonexistent/m.npz",
        "--out",
        "o.parquet",
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("corpus `show` needs an SMPL-X model (pass --smplx-model PATH"),
        "{stderr}"
    );
    assert_eq!(stderr.matches("No such file").count(), 1, "{stderr}");
}

#[test]
fn failed_convert_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n").unwrap();
    let out = dir.path().join("out.parquet");
    let output = gestadapt(&[
        "convert",
        bad.to_str().unwrap(),
        "--corpus",
        "beat",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr)
        .contains("bad.bvh:3: file ends inside the hierarchy"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn synth_writes_the_model_and_corpora_that_convert() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("syn");
    let report = json(&gestadapt(&[
        "synth",
        "--out",
        out.to_str().unwrap(),
        "--seed",
        "3",
        "--minutes",
        "1",
        "--json",
    ]));
    assert!(Path::new(report["smplx_model"].as_str().unwrap()).is_file());
    let corpora = report["corpora"].as_array().unwrap();
    let names: Vec<&str> = corpora
        .iter()
        .map(|c| c["corpus"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "beat",
            "trinity",
            "zeggs",
            "show",
            "streamer",
            "beat2",
            "ted_expressive"
        ]
    );
    let model = report["smplx_model"].as_str().unwrap();
    for corpus in corpora {
        let name = corpus["corpus"].as_str().unwrap();
        let take = &corpus["takes"][0];
        let parquet = dir.path().join(format!("{name}.parquet"));
        let mut args = vec![
            "convert",
            take["motion"].as_str().unwrap(),
            "--corpus",
            name,
            "--out",
            parquet.to_str().unwrap(),
            "--json",
        ];
        if matches!(name, "show" | "streamer" | "beat2") {
            args.extend(["--smplx-model", model]);
        }
        let summary = json(&gestadapt(&args));
        // 15 Hz frames: every 1/15 s within the take (exactly ÷k at integer
        // ratios); a TED clip's missing frames may cost one or two more.
        let (fps, frames) = (
            take["fps"].as_f64().unwrap(),
            take["frames"].as_f64().unwrap(),
        );
        let expected = ((frames - 1.0) * 15.0 / fps + 1e-9).floor() + 1.0;
        let converted = summary["frames"].as_f64().unwrap();
        assert!(
            converted <= expected && converted >= expected - 6.0,
            "{name}: {converted} vs {expected}"
        );
        if name != "ted_expressive" {
            assert_eq!(converted, expected, "{name}");
        }
    }
    // The corrupt file is named, and converting it fails with its line.
    let corrupt = report["corrupt"][0]["path"].as_str().unwrap();
    let output = gestadapt(&["convert", corrupt, "--corpus", "beat", "--out", "x.parquet"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&output.stderr).contains("values, expected 228"));
    assert_eq!(
        gestadapt(&["synth", "--out", out.to_str().unwrap(), "--minutes", "0"])
            .status
            .code(),
        Some(2)
    );
}

#[test]
fn print_config_shows_the_resolved_spec() {
    let config = json(&gestadapt(&[
        "convert",
        "clip.pkl",
        "--corpus",
        "show",
        "--smplx-model",
        "my/model.npz",
        "--print-config",
    ]));
    assert_eq!(config["corpus"], "show");
    assert_eq!(config["format"], "smplx_pickle");
    assert_eq!(config["smplx_model"], "my/model.npz");
    assert_eq!(config["fps_corpus_default"], 30.0);
    // Camera frame: up is −y and forward −z.
    assert_eq!(
        config["source_to_canonical_rows"][1],
        serde_json::json!([0.0, -1.0, 0.0])
    );
    assert_eq!(config["joints"]["left_wrist"], "left_wrist");
}
