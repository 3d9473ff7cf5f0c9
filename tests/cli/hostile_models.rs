//! Issue 20 for the model commands (`train`, `train-fgd`, `sample`, `eval`,
//! `render`): hostile or broken input is refused with the file, the value
//! and the limit named, with exit code 2 for a bad argument and 1 for a bad
//! file, before anything is allocated for it, and leaves no partial output.

use std::path::{Path, PathBuf};
use std::process::Output;
use std::sync::OnceLock;

use gestadapt_learning::checkpoint;
use gestadapt_learning::model::params;

use crate::common::{gestadapt, s};

/// A tiny model trained for two updates on the train tests' build, once
/// per test run: a real checkpoint to damage.
fn model() -> &'static Path {
    static MODEL: OnceLock<PathBuf> = OnceLock::new();
    MODEL.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("hostile-model");
        let _ = std::fs::remove_dir_all(&dir);
        let o = gestadapt(&[
            "-q",
            "train",
            "--shards",
            s(crate::learning::train::fixture()),
            "--preset",
            "tiny",
            "--batch",
            "4",
            "--steps",
            "2",
            "--out",
            s(&dir),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        dir
    })
}

/// Checks the exit code and that stderr says every one of `parts`.
fn assert_refused(o: &Output, code: i32, parts: &[&str]) {
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{stderr}");
    for part in parts {
        assert!(stderr.contains(part), "`{part}` not in: {stderr}");
    }
}

/// The names in `dir`, sorted (none when it does not exist).
fn files_in(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut names: Vec<String> = entries
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

/// A copy of the model's run directory whose checkpoint has `value` at
/// element 3 of tensor `name`.
fn damaged(dir: &Path, name: &str, value: f32) -> PathBuf {
    let run = dir.join(format!("damaged-{}", name.replace('/', "-")));
    std::fs::create_dir_all(&run).unwrap();
    for file in files_in(model()) {
        if !file.starts_with('.') {
            std::fs::copy(model().join(&file), run.join(&file)).unwrap();
        }
    }
    let path = run.join(checkpoint::FILE);
    let (mut tensors, metadata) = params::load(&path).unwrap();
    let tensor = tensors
        .remove(name)
        .unwrap_or_else(|| panic!("no `{name}`"));
    let mut values = tensor.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    values[3] = value;
    let dims = tensor.dims().to_vec();
    let tensor = candle_core::Tensor::from_vec(values, dims, tensor.device()).unwrap();
    let mut all: Vec<(String, candle_core::Tensor)> = tensors.into_iter().collect();
    all.push((name.to_string(), tensor));
    all.sort_by(|a, b| a.0.cmp(&b.0));
    params::save(&path, &all, metadata).unwrap();
    run
}

/// A mono 16 kHz WAV of 32-bit float `samples`, written byte by byte (the
/// crate's writer refuses what a hostile file may hold).
fn float_wav(path: &Path, samples: &[f32]) {
    let data: Vec<u8> = samples.iter().flat_map(|v| v.to_le_bytes()).collect();
    let mut bytes = Vec::new();
    bytes.extend(b"RIFF");
    bytes.extend((36 + data.len() as u32).to_le_bytes());
    bytes.extend(b"WAVEfmt ");
    bytes.extend(16u32.to_le_bytes());
    bytes.extend(3u16.to_le_bytes()); // IEEE float
    bytes.extend(1u16.to_le_bytes()); // mono
    bytes.extend(16_000u32.to_le_bytes());
    bytes.extend((16_000u32 * 4).to_le_bytes());
    bytes.extend(4u16.to_le_bytes());
    bytes.extend(32u16.to_le_bytes());
    bytes.extend(b"data");
    bytes.extend((data.len() as u32).to_le_bytes());
    bytes.extend(data);
    std::fs::write(path, bytes).unwrap();
}

const BOX: &str = "--workspace=-0.3,0.3,-0.6,0.0,0.2,0.6";

/// `sample --checkpoint RUN --audio WAV --out OUT` with a box and `extra`.
fn sample(run: &Path, wav: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "sample",
        "--checkpoint",
        s(run),
        "--audio",
        s(wav),
        BOX,
        "--sampler",
        "ddim",
        "--steps",
        "2",
        "--divergence-bound",
        "1e30",
        "--out",
        s(out),
    ];
    args.extend(extra);
    gestadapt(&args)
}

/// What `sample` may leave in its --out when it fails: only its lock.
const LOCK_ONLY: [&str; 1] = [".gestadapt.lock"];

#[test]
fn a_checkpoint_holding_nan_or_inf_is_refused_by_sample_and_by_resume() {
    let dir = tempfile::tempdir().unwrap();
    let wav = dir.path().join("speech.wav");
    float_wav(&wav, &vec![0.1; 16_000]);
    // The undamaged model samples (so the refusals below are the damage's).
    let good = dir.path().join("good");
    let o = sample(model(), &wav, &good, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    // A NaN weight: sample (and eval, which loads the same way) refuse it.
    let weights = checkpoint::load(model()).unwrap();
    let weight = weights.weights.keys().min().unwrap().clone();
    let run = damaged(dir.path(), &format!("model/{weight}"), f32::NAN);
    let out = dir.path().join("out");
    let o = sample(&run, &wav, &out, &[]);
    let file = run.join(checkpoint::FILE);
    let tensor = format!("tensor `model/{weight}` holds NaN at element 3");
    assert_refused(&o, 1, &[s(&file), &tensor, "finite numbers only"]);
    assert_eq!(files_in(&out), LOCK_ONLY);

    // An infinite optimiser moment: resuming refuses it, and leaves the run
    // as it was (it used to resume with exit 0 and write NaN weights).
    let moment = format!("adam_v/{weight}");
    let run = damaged(dir.path(), &moment, f32::INFINITY);
    let before: Vec<(String, Vec<u8>)> = files_in(&run)
        .into_iter()
        .map(|f| (f.clone(), std::fs::read(run.join(&f)).unwrap()))
        .collect();
    let o = gestadapt(&[
        "train",
        "--shards",
        s(crate::learning::train::fixture()),
        "--resume",
        "--steps",
        "4",
        "--out",
        s(&run),
    ]);
    let file = run.join(checkpoint::FILE);
    let tensor = format!("tensor `{moment}` holds inf at element 3");
    assert_refused(&o, 1, &[s(&file), &tensor]);
    for (name, bytes) in before {
        assert!(
            std::fs::read(run.join(&name)).unwrap() == bytes,
            "{name} changed"
        );
    }
}

#[test]
fn an_empty_wav_and_a_wav_holding_nan_are_bad_files_named_with_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.wav");
    float_wav(&empty, &[]);
    let out = dir.path().join("empty-out");
    let o = sample(model(), &empty, &out, &[]);
    assert_refused(&o, 1, &[s(&empty), "no audio samples"]);
    assert_eq!(files_in(&out), LOCK_ONLY);

    let nan = dir.path().join("nan.wav");
    let mut samples = vec![0.1f32; 16_000];
    samples[123] = f32::NAN;
    float_wav(&nan, &samples);
    let out = dir.path().join("nan-out");
    let o = sample(model(), &nan, &out, &[]);
    assert_refused(&o, 1, &[s(&nan), "NaN"]);
    assert_eq!(files_in(&out), LOCK_ONLY);

    // A --duration that keeps no sample of a good file is a bad argument.
    let good = dir.path().join("good.wav");
    float_wav(&good, &vec![0.1; 16_000]);
    let out = dir.path().join("short-out");
    let o = sample(model(), &good, &out, &["--duration", "1e-9"]);
    assert_refused(
        &o,
        2,
        &["--duration 0.000000001", "keeps no audio sample", s(&good)],
    );
    assert_eq!(files_in(&out), LOCK_ONLY);
}

#[test]
fn sizes_that_would_allocate_without_bound_are_usage_errors_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let nowhere = dir.path().join("nowhere");
    let (build, run, absent) = (s(crate::learning::train::fixture()), s(&out), s(&nowhere));
    let batch = "--batch is 100000000 windows, above the limit max_batch = 4096 \
                 (raise it with --limit max_batch=VALUE)";
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        // It allocated until killed.
        (
            vec![
                "train",
                "--shards",
                build,
                "--preset",
                "tiny",
                "--batch",
                "100000000",
                "--out",
                run,
            ],
            vec![batch],
        ),
        (
            vec![
                "train-fgd",
                "--shards",
                build,
                "--batch",
                "100000000",
                "--out",
                run,
            ],
            vec![batch],
        ),
        // A stop before the first update: no checkpoint to print or resume.
        (
            vec![
                "train",
                "--shards",
                build,
                "--preset",
                "tiny",
                "--stop-after",
                "0",
                "--out",
                run,
            ],
            vec!["--stop-after", "0 is not in 1.."],
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                absent,
                "--fgd",
                absent,
                "--shards",
                absent,
                "--batch",
                "100000000",
                "--out",
                run,
            ],
            vec![batch],
        ),
        (
            vec![
                "eval",
                "--checkpoint",
                absent,
                "--fgd",
                absent,
                "--shards",
                absent,
                "--runs",
                "1000000000",
                "--out",
                run,
            ],
            vec!["--runs 1000000000 is above the most an evaluation takes, 1000"],
        ),
        (
            vec![
                "sample",
                "--checkpoint",
                absent,
                "--audio",
                absent,
                BOX,
                "--duration",
                "1e9",
                "--out",
                run,
            ],
            vec!["--duration is 1000000000 s, above the limit max_duration_s = 21600"],
        ),
        // It exited 1 from the renderer, unlike every other bad argument.
        (
            vec!["render", absent, "--size", "0", "--out", run],
            vec!["--size", "0 is not in 32..=4096"],
        ),
        (
            vec!["render", absent, "--size", "100000", "--out", run],
            vec!["--size", "100000 is not in 32..=4096"],
        ),
    ];
    for (args, parts) in cases {
        let o = gestadapt(&args);
        assert_refused(&o, 2, &parts);
        assert!(!out.exists(), "{args:?} created {}", out.display());
    }
    // A configuration file whose buffers would hold the whole corpus many
    // times over is refused too, naming the key.
    let config = dir.path().join("huge.toml");
    let mut tiny = gestadapt_learning::model::config::Config::preset("tiny").unwrap();
    tiny.train.shuffle_buffer = 1 << 30;
    std::fs::write(&config, tiny.to_toml()).unwrap();
    let o = gestadapt(&[
        "train",
        "--shards",
        build,
        "--config",
        s(&config),
        "--out",
        run,
    ]);
    assert_refused(
        &o,
        2,
        &["train.shuffle_buffer is 1073741824 windows", "65536"],
    );
    assert!(!out.exists());
}
