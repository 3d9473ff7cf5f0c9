//! Helpers shared by the integration tests: where `../shared` is, loud
//! skipping, and the Python oracle.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const BEAT_SAMPLE: &str = "samples/beat/2_scott_0_1_1.bvh_rot_vis_15fps.bvh";
pub const ZEGGS_SAMPLE: &str = "samples/zeggs/067_Speech_2_x_1_0.unifiedgesture_tposed_30fps.bvh";
pub const TRINITY_SKELETON: &str = "samples/trinity/skeleton_genea2020_trinity.json";

pub use gestadapt_testkit::{python_has, root, shared};

/// An f64 array of `shape` holding `values`, as npy files and pickles carry.
pub fn f64_array(shape: Vec<usize>, values: Vec<f64>) -> gestadapt_formats::array::Array {
    gestadapt_formats::array::Array {
        shape,
        data: gestadapt_formats::array::ArrayData::F64(values),
    }
}

/// Runs the `gestadapt` binary.
pub fn gestadapt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args(args)
        .output()
        .unwrap()
}

/// The JSON a successful command printed on stdout.
pub fn json(output: &Output) -> serde_json::Value {
    assert!(
        output.status.success(),
        "stderr: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

/// World positions from `scripts/bvh_fk_oracle.py`: joint names, and per
/// frame 3 values per joint, in the file's units.
pub fn oracle_positions(implementation: &str, bvh: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let out = tempfile::NamedTempFile::new().unwrap();
    let status = Command::new("python3")
        .arg(root().join("scripts/bvh_fk_oracle.py"))
        .args(["--impl", implementation])
        .arg(bvh)
        .arg(out.path())
        .status()
        .expect("python3 runs");
    assert!(
        status.success(),
        "oracle {implementation} failed on {}",
        bvh.display()
    );
    let text = std::fs::read_to_string(out.path()).unwrap();
    let mut lines = text.lines();
    let names = lines.next().unwrap().split(' ').map(String::from).collect();
    let frames = lines
        .map(|l| l.split(' ').map(|v| v.parse().unwrap()).collect())
        .collect();
    (names, frames)
}

/// A path as the `&str` an argument list wants.
pub fn s(path: &Path) -> &str {
    path.to_str().unwrap()
}

/// Synthetic corpora of `minutes`, scanned and split (30 % test) under `dir`.
pub fn prepare(dir: &Path, minutes: &str) -> (Vec<PathBuf>, PathBuf, PathBuf) {
    let corpora = dir.join("corpora");
    json(&gestadapt(&[
        "synth",
        "--out",
        s(&corpora),
        "--minutes",
        minutes,
        "--json",
    ]));
    let mut scans = Vec::new();
    for corpus in gestadapt_dataset::spec::builtin_names() {
        let table = dir.join(format!("{corpus}.csv"));
        let o = gestadapt(&[
            "-q",
            "scan",
            "--corpus",
            corpus,
            "--root",
            s(&corpora.join(corpus)),
            "--out",
            s(&table),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        scans.push(table);
    }
    let split = dir.join("split.csv");
    let mut args = vec![
        "-q",
        "split",
        "--out",
        s(&split),
        "--test-fraction",
        "0.3",
        "--scan",
    ];
    args.extend(scans.iter().map(|p| s(p)));
    assert!(gestadapt(&args).status.success());
    (
        scans,
        split,
        corpora.join("models/smplx/SMPLX_SYNTHETIC.npz"),
    )
}

pub fn build_args<'a>(
    scans: &'a [PathBuf],
    split: &'a Path,
    model: &'a Path,
    out: &'a Path,
) -> Vec<&'a str> {
    let mut args = vec![
        "-q",
        "build",
        "--split",
        s(split),
        "--out",
        s(out),
        "--smplx-model",
        s(model),
        "--scan",
    ];
    args.extend(scans.iter().map(|p| s(p)));
    args
}
