//! `gestadapt train` on a build of the synthetic corpora: the reader's
//! shuffling and corpus filter, the tiny model overfitting a handful of
//! windows, checkpoints that round-trip, runs stopped or killed and resumed
//! ending bit-identical to uninterrupted ones, and bad input.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::manifest::BuildJson;
use gestadapt_dataset::shard::reader::Reader;
use gestadapt_learning::checkpoint;
use gestadapt_learning::model::config::Config;
use gestadapt_learning::model::data::to_representation;
use gestadapt_learning::model::data::Batch;
use gestadapt_learning::model::diffusion::Schedule;
use gestadapt_learning::model::network::Denoiser;
use gestadapt_learning::model::params::Params;
use gestadapt_learning::optimizer::AdamW;
use gestadapt_learning::train::{batch_loss, draw, measure_normaliser};

use crate::common::{build_args, gestadapt, json, prepare, s};

/// A build of one minute per synthetic corpus, made once per test run:
/// small shards and row groups so the reader has several of each.
pub fn fixture() -> &'static Path {
    static BUILD: OnceLock<PathBuf> = OnceLock::new();
    BUILD.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("train-fixture");
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (scans, split, model) = prepare(&dir, "1");
        let config = dir.join("build.toml");
        std::fs::write(&config, "shard_mb = 3.0\nrow_group_rows = 8\n").unwrap();
        let out = dir.join("build");
        let mut args = build_args(&scans, &split, &model, &out);
        args.extend(["--config", s(&config)]);
        let o = gestadapt(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        out
    })
}

fn tiny() -> Config {
    Config::preset("tiny").unwrap()
}

#[test]
fn the_reader_mixes_shards_restores_its_position_and_filters_corpora() {
    let build_dir = fixture();
    let build = BuildJson::read(build_dir).unwrap();
    let train_shards = build
        .shards
        .iter()
        .filter(|s| s.path.starts_with("train/"))
        .count();
    assert!(
        train_shards >= 2,
        "the fixture has {train_shards} train shards"
    );
    let total: u64 = build.corpora.values().map(|c| c.train_windows).sum();

    // Without a buffer to mix in, one epoch yields every window once.
    let mut plain = Reader::open(build_dir, &[], 1, 5).unwrap();
    assert_eq!(plain.windows(), total);
    let mut seen: Vec<_> = (0..total)
        .map(|_| plain.next_window().unwrap().id)
        .collect();
    seen.sort_unstable();
    seen.dedup();
    assert_eq!(seen.len() as u64, total);

    // With one, the first draws already come from several shards; a reader
    // restored from a position continues exactly as the original does.
    let mut mixed = Reader::open(build_dir, &[], 64, 5).unwrap();
    let first: Vec<_> = (0..16).map(|_| mixed.next_window().unwrap().id).collect();
    let shards: std::collections::BTreeSet<u32> = first.iter().map(|id| id.shard).collect();
    assert!(shards.len() >= 2, "first draws all from shard {shards:?}");
    let position = mixed.position();
    let mut restored = Reader::open(build_dir, &[], 64, 5).unwrap();
    restored.restore(&position).unwrap();
    for _ in 0..(total + 20) {
        assert_eq!(
            mixed.next_window().unwrap(),
            restored.next_window().unwrap()
        );
    }

    // A single-corpus expert sees exactly that corpus's train windows.
    let beat = Reader::open(build_dir, &["beat".to_string()], 8, 5).unwrap();
    assert_eq!(beat.windows(), build.corpora["beat"].train_windows);
    let err = Reader::open(build_dir, &["nope".to_string()], 8, 5)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("no train windows of corpus nope"), "{err}");
}

/// The tiny model on four fixed windows: the loss on a fixed set of
/// diffusion steps and noise falls at least 10× within 600 updates
/// (measured 16×).
#[test]
fn the_tiny_model_overfits_a_handful_of_windows() {
    let build_dir = fixture();
    let mut config = tiny();
    config.train.warmup_steps = 20;
    config.train.steps = 600;
    config.train.lr = 3e-3;
    let mut reader = Reader::open(build_dir, &[], 16, 1).unwrap();
    let normaliser = measure_normaliser(&reader, &config).unwrap();
    let mut batch = Batch::new(123);
    for _ in 0..4 {
        let w = reader.next_window().unwrap();
        let mut frames = to_representation(&w.motion, config.model.representation);
        normaliser.normalise(&mut frames);
        batch.push(&frames, &w.audio, &w.envelope);
    }
    let schedule = Schedule::new(&config.diffusion);
    let mut params = Params::fresh(
        Rng::new(2),
        candle_core::DType::F32,
        &candle_core::Device::Cpu,
    );
    let model = Denoiser::new(&mut params, &config.model).unwrap();
    let mut adam = AdamW::new(params.vars(), &config.train);
    // The held-out measure: 8 fixed draws of steps and noise.
    let mut eval_rng = Rng::new(77);
    let probes: Vec<_> = (0..8)
        .map(|_| draw(&mut eval_rng, &schedule, &batch))
        .collect();
    let measure = |model: &Denoiser| -> f64 {
        probes
            .iter()
            .map(|(k, e)| {
                batch_loss(model, &schedule, &batch, k, e, config.train.velocity_weight)
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap() as f64
            })
            .sum::<f64>()
            / probes.len() as f64
    };
    let before = measure(&model);
    let mut rng = Rng::new(3);
    for step in 1..=config.train.steps {
        let (k, e) = draw(&mut rng, &schedule, &batch);
        let loss = batch_loss(
            &model,
            &schedule,
            &batch,
            &k,
            &e,
            config.train.velocity_weight,
        )
        .unwrap();
        let grads = loss.backward().unwrap();
        let lr = gestadapt_learning::optimizer::learning_rate(&config.train, step);
        adam.update(params.vars(), &grads, lr).unwrap();
    }
    let after = measure(&model);
    eprintln!(
        "overfit: loss {before:.4} → {after:.4} ({:.1}×)",
        before / after
    );
    assert!(
        before > 0.5,
        "an untrained model's loss is near 1, got {before}"
    );
    assert!(after * 10.0 <= before, "loss {before:.4} → {after:.4}");
}

/// Issue 18's regression test, end to end through the CLI: `tiny` trained
/// on 8 windows until its loss has levelled off, then made to generate
/// those windows again from their own history, speech and box. A model
/// that learned them puts the wrists near the real ones with the real
/// motion's smoothness; the noise the samplers once gave back (wrists
/// 42 cm apart from one frame to the next, Jerk ~95× the data's) fails both.
#[test]
fn tiny_trained_on_eight_windows_generates_them_back_smoothly() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let trained = json(&gestadapt(&[
        "-q",
        "train",
        "--shards",
        s(fixture()),
        "--preset",
        "tiny",
        "--windows",
        "8",
        "--batch",
        "8",
        "--steps",
        OVERFIT_STEPS,
        "--json",
        "--out",
        s(&run),
    ]));
    assert_eq!(trained["windows"], 8, "{trained}");
    let (first, last) = (
        trained["first_loss"].as_f64().unwrap(),
        trained["last_loss"].as_f64().unwrap(),
    );
    for (sampler, steps) in [("ddpm", "500"), ("ddim", "20")] {
        let report = json(&gestadapt(&[
            "eval",
            "--checkpoint",
            s(&run),
            "--fgd",
            s(crate::learning::eval::extractor()),
            "--shards",
            s(fixture()),
            "--split",
            "train",
            "--windows",
            "8",
            "--runs",
            "1",
            "--guidance",
            "0",
            "--sampler",
            sampler,
            "--steps",
            steps,
            "--json",
        ]));
        let real_jerk = report["reference"]["jerk_cm_s3"].as_f64().unwrap();
        let metrics = &report["rows"][0]["runs"][0];
        let jerk = metrics["jerk_cm_s3"].as_f64().unwrap();
        let error = metrics["wrist_error_cm"].as_f64().unwrap();
        eprintln!(
            "overfit {sampler}: loss {first:.3} → {last:.3}; wrists {error:.2} cm from the real ones; Jerk {jerk:.0} against {real_jerk:.0} cm/s³ ({:.2}×)",
            jerk / real_jerk
        );
        assert_eq!(metrics["diverged_windows"], 0, "{sampler}: {metrics}");
        assert!(
            error < OVERFIT_WRIST_CM,
            "{sampler}: wrists {error:.2} cm off"
        );
        assert!(
            jerk < 2.0 * real_jerk,
            "{sampler}: Jerk {jerk:.0} against the real {real_jerk:.0} cm/s³"
        );
    }
}

/// Updates of the overfit test: its loss has levelled off by then.
const OVERFIT_STEPS: &str = "800";

/// "Within a few cm" of the real wrists, on average.
const OVERFIT_WRIST_CM: f64 = 3.0;

fn tiny_run(out: &Path, steps: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "-q",
        "train",
        "--shards",
        s(fixture()),
        "--preset",
        "tiny",
        "--batch",
        "4",
        "--steps",
        steps,
        "--json",
        "--out",
        s(out),
    ];
    args.extend(extra);
    json(&gestadapt(&args))
}

/// The loss log without its timings.
fn losses(dir: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(dir.join("loss.jsonl"))
        .unwrap()
        .lines()
        .map(|l| {
            let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
            v.as_object_mut().unwrap().remove("seconds");
            v
        })
        .collect()
}

/// The products, the fused kernels and the optimiser split their work over
/// threads without changing a bit: one thread and two train the same
/// checkpoint, byte for byte.
#[test]
fn one_thread_and_two_train_the_same_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let checkpoint_at = |threads: &str| {
        let out = dir.path().join(format!("threads-{threads}"));
        let outcome = tiny_run(&out, "4", &["--threads", threads]);
        assert_eq!(outcome["step"], 4);
        (
            std::fs::read(out.join(checkpoint::FILE)).unwrap(),
            losses(&out),
        )
    };
    let (one, one_losses) = checkpoint_at("1");
    let (two, two_losses) = checkpoint_at("2");
    assert_eq!(
        one_losses, two_losses,
        "the losses depend on the thread count"
    );
    assert!(one == two, "the checkpoint depends on the thread count");
}

#[test]
fn a_run_stopped_or_killed_and_resumed_ends_bit_identical_to_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole");
    let outcome = tiny_run(&whole, "12", &[]);
    assert_eq!(outcome["step"], 12);
    let reference = std::fs::read(whole.join(checkpoint::FILE)).unwrap();
    assert_eq!(losses(&whole).len(), 12);

    // Stopped at update 5 (with a checkpoint), then resumed.
    let stopped = dir.path().join("stopped");
    assert_eq!(tiny_run(&stopped, "12", &["--stop-after", "5"])["step"], 5);
    // The same command line with --resume added continues it.
    assert_eq!(tiny_run(&stopped, "12", &["--resume"])["step"], 12);
    assert!(
        std::fs::read(stopped.join(checkpoint::FILE)).unwrap() == reference,
        "resumed checkpoint differs"
    );
    assert_eq!(losses(&stopped), losses(&whole));

    // Killed (SIGKILL) after its first periodic checkpoint, then resumed.
    let killed = dir.path().join("killed");
    let config = dir.path().join("every3.toml");
    let mut every3 = tiny();
    every3.train.checkpoint_every = 3;
    every3.train.batch = 4;
    every3.train.steps = 12;
    std::fs::write(&config, every3.to_toml()).unwrap();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gestadapt"))
        .args([
            "-q",
            "train",
            "--shards",
            s(fixture()),
            "--config",
            s(&config),
            "--out",
            s(&killed),
        ])
        .spawn()
        .unwrap();
    let path = killed.join(checkpoint::FILE);
    while !path.exists() {
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let at = checkpoint::load(&killed).unwrap().meta.step;
    eprintln!("killed with its checkpoint at update {at}");
    assert!(at < 12, "the run finished before it could be killed");
    // --resume alone keeps the checkpoint's configuration.
    let resume = [
        "-q",
        "train",
        "--shards",
        s(fixture()),
        "--resume",
        "--out",
        s(&killed),
    ];
    assert!(gestadapt(&resume).status.success());
    let resumed = checkpoint::load(&killed).unwrap();
    let original = checkpoint::load(&whole).unwrap();
    // The config differs in checkpoint_every only; the weights must not.
    assert_eq!(resumed.meta.step, 12);
    for (name, w) in &original.weights {
        let a = w.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let b = resumed.weights[name]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "`{name}` differs after kill and resume at {at}"
        );
    }
    // Its probes follow its own checkpoint_every (3), the whole run's 50;
    // every update's loss, rate and gradient norm must agree.
    let without_probes = |dir: &Path| -> Vec<serde_json::Value> {
        let mut lines = losses(dir);
        for line in &mut lines {
            line.as_object_mut().unwrap().remove("probe");
        }
        lines
    };
    assert_eq!(without_probes(&killed), without_probes(&whole));
}

#[test]
fn a_checkpoint_round_trips_and_a_single_corpus_expert_records_its_corpus() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("beat");
    let outcome = tiny_run(&out, "2", &["--corpus", "beat"]);
    assert_eq!(outcome["step"], 2);
    let loaded = checkpoint::load(&out).unwrap();
    assert_eq!(loaded.meta.corpora, ["beat"]);
    assert_eq!(loaded.meta.config.train.batch, 4);
    let (params, _model) = loaded
        .model(candle_core::DType::F32, &candle_core::Device::Cpu)
        .unwrap();
    assert_eq!(
        params.count() as u64,
        outcome["parameters"].as_u64().unwrap()
    );
    let adam = loaded.optimiser(&params).unwrap();
    assert_eq!(adam.step, 2);
    // Written again from what was read, the file is the same bytes.
    let again = dir.path().join("again");
    std::fs::create_dir_all(&again).unwrap();
    checkpoint::save(
        &again,
        &checkpoint::State {
            meta: &loaded.meta,
            params: &params,
            optimiser: &adam,
            normaliser: &loaded.normaliser,
        },
    )
    .unwrap();
    assert!(
        std::fs::read(again.join(checkpoint::FILE)).unwrap()
            == std::fs::read(out.join(checkpoint::FILE)).unwrap()
    );
    let toml = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert_eq!(
        Config::parse(&toml, "config.toml").unwrap(),
        loaded.meta.config
    );
}

/// Runs `gestadapt train ARGS` and checks its exit code and that stderr
/// says `message`.
fn refused(args: &[&str], code: i32, message: &str) {
    let o = gestadapt(&[&["train"], args].concat());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(code), "{args:?}: {stderr}");
    assert!(stderr.contains(message), "{args:?}: {stderr}");
}

#[test]
fn bad_train_input_gets_a_clear_error_and_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let other = dir.path().join("x");
    let (build, run) = (s(fixture()), s(&out));
    let tiny = ["--preset", "tiny"];
    refused(
        &[&["--shards", s(dir.path()), "--out", run], &tiny[..]].concat(),
        1,
        "not a build directory",
    );
    refused(
        &["--shards", build, "--resume", "--out", run],
        1,
        "checkpoint.safetensors",
    );
    tiny_run(&out, "1", &[]);
    refused(
        &[&["--shards", build, "--out", run], &tiny[..]].concat(),
        2,
        "--resume",
    );
    let batch3 = ["--shards", build, "--batch", "3", "--resume", "--out", run];
    refused(
        &[&batch3[..], &tiny[..]].concat(),
        2,
        "differs from the one the run",
    );
    let nope = ["--shards", build, "--corpus", "nope", "--out", s(&other)];
    refused(
        &[&nope[..], &tiny[..]].concat(),
        2,
        "no train windows of corpus nope",
    );
    refused(
        &["--preset", "huge", "--print-config"],
        2,
        "no preset `huge`",
    );
}
