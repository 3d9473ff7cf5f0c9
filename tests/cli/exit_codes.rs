//! The README's table of exit codes, held by every command: each run once
//! with a bad argument (exit 2) and once with a bad file (exit 1), and each
//! message naming what was wrong. No command panics on either.

use std::fs;
use std::path::Path;

use crate::common::{gestadapt, s};

/// Runs `args` and checks the exit code and a part of the message.
#[track_caller]
fn expect(args: &[&str], code: i32, needle: &str) {
    let o = gestadapt(args);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {stderr}");
    assert!(
        stderr.contains(needle),
        "{args:?}: expected `{needle}` in {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
}

/// Bad files of each kind a command reads: text where a BVH, a Parquet
/// motion file, a CSV table, a WAV, a build or a checkpoint should be.
struct Bad<'a> {
    dir: &'a Path,
}

impl Bad<'_> {
    fn file(&self, name: &str) -> String {
        let path = self.dir.join(name);
        fs::write(&path, "garbage\n").unwrap();
        s(&path).to_string()
    }

    /// A directory whose `build.json` (or other `file`) is not JSON.
    fn dir_with(&self, name: &str, file: &str) -> String {
        let path = self.dir.join(name);
        fs::create_dir_all(&path).unwrap();
        fs::write(path.join(file), "{").unwrap();
        s(&path).to_string()
    }
}

#[test]
fn every_command_exits_2_on_a_bad_argument_and_1_on_a_bad_file() {
    let dir = tempfile::tempdir().unwrap();
    let bad = Bad { dir: dir.path() };
    let out = |name: &str| s(&dir.path().join(name)).to_string();
    let (bvh, parquet, csv, wav) = (
        bad.file("take.bvh"),
        bad.file("motion.parquet"),
        bad.file("table.csv"),
        bad.file("speech.wav"),
    );
    // A release manifest whose .toml is garbage (its table beside it).
    let toml = bad.file("manifest.toml");
    bad.file("manifest.csv");
    let toml_stem = toml.trim_end_matches(".toml").to_string();
    let build = bad.dir_with("build", "build.json");
    let checkpoint = bad.dir_with("checkpoint", "meta.json");
    let workspace = "-0.5,0.5,-0.5,0.5,0,0.6";

    // Bad arguments: out of range, or beyond a limit. Nothing may be
    // written, but every output names a scratch path all the same.
    let x = out("x");
    let x = x.as_str();
    let two: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["inspect", &bvh, "--fps", "0"],
            "not a positive frame rate",
        ),
        (
            vec![
                "convert", &bvh, "--corpus", "zeggs", "--fps", "5000", "--out", x,
            ],
            "above the limit max_fps = 1000",
        ),
        (
            vec!["check-representation", &bvh, "--fps", "0"],
            "not a positive frame rate",
        ),
        (
            vec!["synth", "--out", x, "--limit", "max_fps=0"],
            "is not a positive number",
        ),
        (
            vec![
                "scan",
                "--corpus",
                "zeggs",
                "--root",
                ".",
                "--out",
                x,
                "--duration-tolerance",
                "0",
            ],
            "not a positive tolerance",
        ),
        (
            vec!["audit", "--scan", &csv, "--out", x, "--limit", "no_such=1"],
            "is no limit",
        ),
        (
            vec![
                "split",
                "--scan",
                &csv,
                "--out",
                x,
                "--test-fraction",
                "1.5",
            ],
            "not a fraction",
        ),
        (
            vec!["estimate", "--manifest", "no_such_corpus"],
            "unknown manifest `no_such_corpus`",
        ),
        (
            vec![
                "build", "--scan", &csv, "--split", &csv, "--out", x, "--part", "3/2",
            ],
            "is not I/N",
        ),
        (vec!["merge", "--out", x], "required"),
        (vec!["stats", "--shards", &build], "required"),
        (vec!["compare", &build], "required"),
        (
            vec![
                "retarget", "--motion", &parquet, "--robot", "demo", "--out", x, "--rate", "1e9",
            ],
            "max_control_rate",
        ),
        (
            vec![
                "train",
                "--shards",
                &build,
                "--out",
                x,
                "--preset",
                "tiny",
                "--batch",
                "100000000",
            ],
            "max_batch",
        ),
        (
            vec![
                "sample",
                "--checkpoint",
                &checkpoint,
                "--audio",
                &wav,
                "--out",
                x,
                "--workspace",
                "1,2,3",
            ],
            "needs 6 values",
        ),
        (
            vec![
                "train-fgd",
                "--shards",
                &build,
                "--out",
                x,
                "--batch",
                "100000000",
            ],
            "max_batch",
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                &checkpoint,
                "--fgd",
                &checkpoint,
                "--shards",
                &build,
                "--runs",
                "0",
            ],
            "must be positive",
        ),
        (
            vec![
                "live",
                "--checkpoint",
                &checkpoint,
                "--robot",
                "demo",
                "--audio",
                &wav,
                "--workspace",
                workspace,
                "--lookahead",
                "-1",
                "--out",
                x,
            ],
            "--lookahead -1: needs seconds",
        ),
        (vec!["render", &parquet, "--out", x, "--size", "0"], "size"),
        (vec!["demo", "--limit", "max_batch"], "expected NAME=VALUE"),
        (vec!["demo", "--threads", "0", "--out", x], "--threads"),
    ];
    for (args, needle) in &two {
        expect(args, 2, needle);
    }

    // Bad files: each command's input is not what it should be.
    let outs: Vec<String> = "abcdefghijk".chars().map(|c| out(&c.to_string())).collect();
    let [o1, o2, o3, o4, o5, o6, o7, o8, o9, o10, o11] = &outs[..] else {
        unreachable!()
    };
    let o11 = format!("{o11}.gif");
    let one: Vec<(Vec<&str>, String)> = vec![
        (
            vec!["inspect", &bvh, "--corpus", "zeggs"],
            format!("{bvh}:1: expected `HIERARCHY`"),
        ),
        (
            vec!["convert", &bvh, "--corpus", "zeggs", "--out", o1],
            format!("{bvh}:1:"),
        ),
        (
            vec!["check-representation", &bvh, "--corpus", "zeggs"],
            format!("{bvh}:1:"),
        ),
        (
            vec!["audit", "--scan", &csv, "--out", o2],
            format!("{csv}: not a gestadapt table"),
        ),
        (
            vec!["split", "--scan", &csv, "--out", o3],
            format!("{csv}: not a gestadapt table"),
        ),
        (
            vec!["estimate", "--manifest", &toml],
            format!("{toml_stem}.toml: "),
        ),
        (
            vec!["build", "--scan", &csv, "--split", &csv, "--out", o4],
            format!("{csv}: not a gestadapt table"),
        ),
        (
            vec!["merge", &build, "--out", o5],
            format!("{build}/part.json"),
        ),
        (
            vec!["stats", "--shards", &build, "--out", o6],
            format!("{build}/build.json"),
        ),
        (
            vec!["compare", &build, &build],
            format!("{build}/build.json"),
        ),
        (
            vec![
                "retarget", "--motion", &parquet, "--robot", "demo", "--out", o7,
            ],
            parquet.clone(),
        ),
        (
            vec!["train", "--shards", &build, "--out", o8, "--preset", "tiny"],
            format!("{build}/build.json"),
        ),
        (
            vec![
                "sample",
                "--checkpoint",
                &checkpoint,
                "--audio",
                &wav,
                "--out",
                o9,
                "--workspace",
                workspace,
            ],
            checkpoint.clone(),
        ),
        (
            vec!["train-fgd", "--shards", &build, "--out", o10],
            format!("{build}/build.json"),
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                &checkpoint,
                "--fgd",
                &checkpoint,
                "--shards",
                &build,
            ],
            checkpoint.clone(),
        ),
        (
            vec![
                "live",
                "--checkpoint",
                &checkpoint,
                "--robot",
                "demo",
                "--audio",
                &wav,
                "--workspace",
                workspace,
                "--out",
                "-",
            ],
            checkpoint.clone(),
        ),
        (vec!["render", &parquet, "--out", &o11], parquet.clone()),
        (vec!["synth", "--out", &bvh], bvh.clone()),
    ];
    for (args, needle) in &one {
        expect(args, 1, needle);
    }
}
