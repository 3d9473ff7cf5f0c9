//! Evaluation end to end: FGD against scipy's sqrtm route, onsets against
//! librosa on the real BEAT speech, `train-fgd` and `eval` on the tiny
//! test model over the synthetic build (the table's rows and runs, reruns,
//! swapped boxes, divergence, bad input).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use gestadapt_dataset::rng::Rng;
use gestadapt_learning::eval::onsets;
use gestadapt_learning::fgd::{frechet_distance, Extractor};

use crate::common::{gestadapt, json, python_has, root, s, shared};

/// Two correlated 32-D Gaussian sets of 400 and 300 vectors: a shared
/// random mixing matrix, the second set shifted and stretched.
fn feature_sets() -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let mut rng = Rng::new(11);
    let mixing: Vec<f32> = rng.normals(32 * 32);
    let mut draw = |n: usize, shift: f64, stretch: f64| -> Vec<Vec<f64>> {
        (0..n)
            .map(|_| {
                let z = rng.normals(32);
                (0..32)
                    .map(|i| {
                        let mixed: f64 = (0..32)
                            .map(|j| mixing[32 * i + j] as f64 * z[j] as f64)
                            .sum();
                        stretch * mixed / 4.0 + shift * (i as f64 / 32.0)
                    })
                    .collect()
            })
            .collect()
    };
    let a = draw(400, 0.0, 1.0);
    let b = draw(300, 0.7, 1.3);
    (a, b)
}

#[test]
fn fgd_agrees_with_scipys_sqrtm_route() {
    let test = "fgd_agrees_with_scipys_sqrtm_route";
    if !python_has(test, &["numpy", "scipy"]) {
        return;
    }
    let (a, b) = feature_sets();
    let dir = tempfile::tempdir().unwrap();
    let sets = dir.path().join("sets.json");
    std::fs::write(&sets, serde_json::json!({"a": a, "b": b}).to_string()).unwrap();
    let o = Command::new("python3")
        .arg(root().join("scripts/oracle_fgd.py"))
        .arg(&sets)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let oracle: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let expected = oracle["fgd"].as_f64().unwrap();
    let ours = frechet_distance(&a, &b).unwrap();
    eprintln!(
        "FGD ours {ours:.12} scipy {expected:.12} (scipy {})",
        oracle["scipy"]
    );
    // Both are f64 with O(1e-13) relative round-off in the eigen route;
    // sqrtm's Schur iteration is good to ~1e-12 relative here.
    assert!(
        (ours - expected).abs() <= 1e-8 * expected.abs().max(1.0),
        "ours {ours}, scipy {expected} (scipy {})",
        oracle["scipy"]
    );
    assert!(expected > 1.0, "the sets should be far apart: {expected}");
}

/// librosa's `onset_detect` defaults on the real BEAT speech, through
/// `scripts/oracle_onsets.py`.
#[test]
fn onsets_agree_with_librosa_frame_for_frame_on_the_beat_speech() {
    let test = "onsets_agree_with_librosa_frame_for_frame_on_the_beat_speech";
    let wavs: Vec<PathBuf> = [
        "samples/beat/2_scott_0_1_1.wav",
        "samples/beat/2_scott_0_3_3.wav",
    ]
    .iter()
    .filter_map(|p| shared(test, p))
    .collect();
    if wavs.len() < 2 || !python_has(test, &["librosa"]) {
        return;
    }
    let mut args = vec![root().join("scripts/oracle_onsets.py")];
    args.extend(wavs.iter().cloned());
    let o = Command::new("python3").args(&args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let oracle: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (wav, expected) in wavs.iter().zip(oracle["files"].as_array().unwrap()) {
        let audio = gestadapt_dataset::audio::load_16k(wav).unwrap();
        assert_eq!(expected["sample_rate"], 16000);
        let frames = onsets::onset_frames(&audio.samples, 16_000);
        let want: Vec<usize> = expected["frames"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert!(want.len() > 50, "{}: {} onsets", wav.display(), want.len());
        assert_eq!(
            frames,
            want,
            "{} (librosa {})",
            wav.display(),
            oracle["librosa"]
        );
        let envelope = onsets::onset_strength(&audio.samples, 16_000);
        let librosa: Vec<f64> = expected["envelope"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(envelope.len(), librosa.len());
        let worst = envelope
            .iter()
            .zip(&librosa)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "{}: {} onsets, envelope within {worst:.1e}",
            wav.display(),
            want.len()
        );
        // librosa works in float32: its envelope values (O(1–30)) carry
        // ~1e-6 relative round-off.
        assert!(
            worst < 1e-3,
            "{}: envelope differs by {worst}",
            wav.display()
        );
    }
}

/// `train-fgd` briefly (60 updates of 16) on the train tests' build into `out`.
fn train_fgd_args(out: &Path) -> Vec<&str> {
    vec![
        "train-fgd",
        "--shards",
        s(crate::learning::train::fixture()),
        "--steps",
        "60",
        "--batch",
        "16",
        "--out",
        s(out),
    ]
}

/// An FGD extractor trained briefly on the train tests' build, once.
pub(crate) fn extractor() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("eval-fgd");
        let _ = std::fs::remove_dir_all(&dir);
        let mut args = train_fgd_args(&dir);
        args.push("--json");
        let outcome = json(&gestadapt(&args));
        let (first, last) = (
            outcome["first_loss"].as_f64().unwrap(),
            outcome["last_loss"].as_f64().unwrap(),
        );
        assert!(
            last < 0.8 * first,
            "the extractor did not learn: {first} → {last}"
        );
        assert!(outcome["held_out_loss"].as_f64().unwrap().is_finite());
        dir
    })
}

#[test]
fn train_fgd_is_deterministic_and_never_overwrites_an_extractor() {
    let dir = extractor();
    let again = tempfile::tempdir().unwrap();
    let out = again.path().join("fgd");
    let args = train_fgd_args(&out);
    let o = gestadapt(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let file = gestadapt_learning::fgd::train::FILE;
    assert_eq!(
        std::fs::read(dir.join(file)).unwrap(),
        std::fs::read(out.join(file)).unwrap(),
        "the same command gave another extractor"
    );
    // A second run into the same directory is a usage error.
    let o = gestadapt(&args);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("holds an FGD extractor"));

    // The frozen extractor: a set against itself is at distance 0, and a
    // motion set against the same motion frozen in its first frame is not.
    let extractor = Extractor::load(dir).unwrap();
    let split =
        gestadapt_dataset::shard::reader::Split::open(crate::learning::train::fixture(), "test")
            .unwrap();
    let ids: Vec<_> = split.entries.iter().map(|e| e.id).collect();
    let windows = split.read(&ids).unwrap();
    let motion: Vec<&[f32]> = windows.iter().map(|w| w.motion.as_slice()).collect();
    let real = extractor.features(&motion).unwrap();
    let zero = frechet_distance(&real, &real).unwrap();
    eprintln!("windows {} FGD(real, real) {zero:e}", real.len());
    assert!(zero.abs() < 1e-9, "{zero}");
    let frozen: Vec<Vec<f32>> = windows.iter().map(|w| w.motion[..123].repeat(34)).collect();
    let frozen: Vec<&[f32]> = frozen.iter().map(|w| w.as_slice()).collect();
    let still = extractor.features(&frozen).unwrap();
    assert!(frechet_distance(&real, &still).unwrap() > 0.01);
}

/// Runs `eval` on the test model with the brief extractor.
fn eval(extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "eval",
        "--checkpoint",
        s(crate::learning::sample::model()),
        "--fgd",
        s(extractor()),
        "--shards",
        s(crate::learning::train::fixture()),
        "--sampler",
        "ddim",
        "--steps",
        "4",
        "--windows",
        "12",
    ];
    args.extend(extra);
    gestadapt(&args)
}

/// The fields of a report that do not depend on timing.
fn numbers(report: &serde_json::Value) -> Vec<serde_json::Value> {
    report["rows"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|row| row["runs"].as_array().unwrap().iter())
        .map(|run| {
            serde_json::json!([
                run["seed"],
                run["fgd"],
                run["bc"],
                run["jerk_cm_s3"],
                run["violation_cm"]
            ])
        })
        .collect()
}

#[test]
fn eval_reports_rows_and_runs_reruns_identically_and_swaps_boxes() {
    // The 300-update test model leaves the data's range (see sample.rs):
    // the bound is lifted for the mechanics.
    let common = [
        "--runs",
        "2",
        "--guidance",
        "0",
        "96",
        "--divergence-bound",
        "1000",
    ];
    let mut args = common.to_vec();
    args.push("--json");
    let report = json(&eval(&args));
    assert_eq!(report["schema"], "gestadapt.eval/1");
    assert_eq!(report["windows"], 12);
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    assert_eq!(
        (rows[0]["guidance"].as_f64(), rows[1]["guidance"].as_f64()),
        (Some(0.0), Some(96.0))
    );
    for row in rows {
        let runs = row["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2);
        assert_eq!(
            (runs[0]["seed"].as_u64(), runs[1]["seed"].as_u64()),
            (Some(0), Some(1))
        );
        for run in runs {
            assert_eq!(run["diverged_windows"], 0);
            let fgd = run["fgd"].as_f64().unwrap();
            assert!(fgd.is_finite() && fgd > 0.0, "{fgd}");
            let bc = run["bc"].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&bc), "{bc}");
            assert!(run["violation_cm"].as_f64().unwrap() >= 0.0);
            assert!(run["jerk_cm_s3"].as_f64().unwrap() > 0.0);
        }
        // Two seeds, two samples.
        assert_ne!(runs[0]["fgd"], runs[1]["fgd"]);
        let summary = &row["summary"]["fgd"];
        let (a, b) = (
            runs[0]["fgd"].as_f64().unwrap(),
            runs[1]["fgd"].as_f64().unwrap(),
        );
        assert!((summary["mean"].as_f64().unwrap() - (a + b) / 2.0).abs() < 1e-12);
        assert!((summary["std"].as_f64().unwrap() - (a - b).abs() / 2f64.sqrt()).abs() < 1e-12);
    }
    // The real windows lie inside their own envelopes (the envelope is
    // their wrists' box over the target frames): zero, up to the f32 of
    // the stored box.
    let reference = &report["reference"];
    assert!(
        reference["violation_cm"].as_f64().unwrap() < 1e-3,
        "{reference}"
    );
    assert!(reference["jerk_cm_s3"].as_f64().unwrap() > 0.0);
    assert!(report["windows_with_onsets"].as_u64().unwrap() > 0);

    // The same command again: the same numbers.
    let again = json(&eval(&args));
    assert_eq!(numbers(&again), numbers(&report));

    // Swapped boxes: the real motion now leaves them.
    let mut swap = args.clone();
    swap.extend(["--boxes", "swap"]);
    let swapped = json(&eval(&swap));
    assert!(
        swapped["reference"]["violation_cm"].as_f64().unwrap() > 0.1,
        "{}",
        swapped["reference"]
    );

    // Swapped audio: the real motion and its onsets stay (the reference
    // row is unchanged), the generated motion is another one.
    let mut heard = args.clone();
    heard.extend(["--audio", "swap"]);
    let heard = json(&eval(&heard));
    assert_eq!(
        (&report["audio"], &heard["audio"]),
        (&"own".into(), &"swap".into())
    );
    assert_eq!(heard["reference"], report["reference"]);
    let error = |r: &serde_json::Value| r["rows"][0]["runs"][0]["wrist_error_cm"].as_f64().unwrap();
    assert_ne!(error(&heard), error(&report));

    // The Markdown table: a reference row and one row per G, grouped.
    let dir = tempfile::tempdir().unwrap();
    let mut md = common.to_vec();
    md.extend(["--out", s(dir.path())]);
    let o = eval(&md);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(table.contains("| Method | FGD ↓ | BC ↑ | Jerk ↓ (cm/s³) | Violation ↓ (cm) |"));
    assert!(table.contains("| Reference motion | — |"));
    assert!(table.contains(", G = 96 |"), "{table}");
    assert_eq!(
        std::fs::read_to_string(dir.path().join("eval.md")).unwrap(),
        table
    );
    let written: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("eval.json")).unwrap()).unwrap();
    assert_eq!(numbers(&written), numbers(&report));
}

#[test]
fn eval_marks_diverged_rows_and_refuses_bad_input() {
    let o = eval(&["--runs", "1", "--guidance", "10000000"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8(o.stdout).unwrap();
    assert!(
        table.contains("| Diverged | Diverged | Diverged | Diverged |"),
        "{table}"
    );
    assert!(table.contains("Diverged: "));

    for (args, message) in [
        (vec!["--runs", "0"], "must be positive"),
        (vec!["--guidance", "-1"], "needs a finite G"),
        (vec!["--label", "a", "b"], "2 labels for 1 checkpoints"),
        (vec!["--split", "nonexistent"], "needs at least 2"),
    ] {
        let o = eval(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(stderr.contains(message), "{args:?}: {stderr}");
    }
}

/// A motion file of one test window of the fixture's build.
fn window_motion(index: usize, path: &Path) {
    let split =
        gestadapt_dataset::shard::reader::Split::open(crate::learning::train::fixture(), "test")
            .unwrap();
    let window = &split.read(&[split.entries[index].id]).unwrap()[0];
    let motion = gestadapt_dataset::motion_file::MotionFile {
        fps: 15.0,
        corpus: "beat".into(),
        source_file: format!("window{index}"),
        segment: None,
        workspace: Some(window.envelope),
        window_workspaces: None,
        features: window
            .motion
            .chunks_exact(123)
            .map(|f| f.try_into().unwrap())
            .collect(),
    };
    motion.write(path).unwrap();
}

#[test]
fn render_draws_motions_side_by_side_as_a_gif_with_anonymised_labels() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.parquet"), dir.path().join("b.parquet"));
    window_motion(0, &a);
    window_motion(5, &b);
    let gif = dir.path().join("stimulus.gif");
    let summary = json(&gestadapt(&[
        "render",
        s(&a),
        s(&b),
        "--anonymise",
        "--seed",
        "3",
        "--json",
        "--out",
        s(&gif),
    ]));
    assert_eq!(summary["frames"], 34);
    // The key says which letter is which file.
    let key: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("stimulus.gif.key.json")).unwrap())
            .unwrap();
    let mut files: Vec<&str> = ["A", "B"]
        .iter()
        .map(|l| key[l].as_str().unwrap())
        .collect();
    files.sort_unstable();
    assert_eq!(files, [s(&a), s(&b)]);
    // Any GIF decoder reads it: 34 frames of the reported size, two columns.
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::RGBA);
    let mut decoder = options
        .read_info(std::fs::File::open(&gif).unwrap())
        .unwrap();
    let (w, h) = (decoder.width() as u64, decoder.height() as u64);
    assert_eq!(
        (w, h),
        (
            summary["width"].as_u64().unwrap(),
            summary["height"].as_u64().unwrap()
        )
    );
    let layout = gestadapt_pictures::render::Layout::default();
    assert_eq!(w, 2 * layout.column_px() as u64);
    let mut frames = 0;
    while decoder.read_next_frame().unwrap().is_some() {
        frames += 1;
    }
    assert_eq!(frames, 34);

    // PNG frames, cut to one second.
    let pngs = dir.path().join("frames");
    let o = gestadapt(&["render", s(&a), "--duration", "1", "--out", s(&pngs)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_dir(&pngs).unwrap().count(), 15);

    // Bad input: a label count that does not fit, a file that is not there.
    let o = gestadapt(&["render", s(&a), s(&b), "--label", "x", "--out", s(&gif)]);
    assert_eq!(o.status.code(), Some(2));
    let missing = dir.path().join("missing.parquet");
    let o = gestadapt(&["render", s(&missing), "--out", s(&gif)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("missing.parquet"));
}
