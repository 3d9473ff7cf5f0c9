//! `gestadapt demo [--out DIR]`: the whole pipeline on synthetic corpora,
//! stage by stage (synth → scan → split → build → stats, then retarget of
//! one synthetic take onto the demo robot, a short `tiny` training run on
//! the shards, an 8-s clip sampled in a wrist box with and without
//! guidance, a brief FGD extractor, the evaluation of the demo model on the
//! test windows with the fast sampler, and the clip rendered as a GIF),
//! printing where each output went. A stage whose output exists and is newer than its inputs is reused,
//! so a rerun over the same DIR only redoes what is missing or stale.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use anyhow::Context;
use clap::Args;
use gestadapt_dataset::build::BuildOptions;
use gestadapt_dataset::scan::{ScanConfig, Status};
use gestadapt_dataset::shard::config::BuildConfig;
use gestadapt_dataset::shard::manifest::BuildJson;
use gestadapt_dataset::smplx::write_synthetic_model;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_dataset::split::SplitConfig;
use gestadapt_synth::{synthesise_bvh_corpora, synthesise_smplx_corpora, SynthConfig};

use super::lock::OutputLock;
use super::synth::SYNTHETIC_MODEL;

/// The demo corpora hold one to four recordings each: at the paper's 5 %
/// no corpus would have a test side, so the demo holds out 30 %.
const DEMO_TEST_FRACTION: f64 = 0.3;

/// Updates of the demo's `tiny` training run (5 to 7 minutes on 2 cores,
/// release, at the 0.073–0.099 s an update measured here). After 2,000 its motion on the
/// test windows already has 2.5× the real motion's Jerk (DDIM 20), but on
/// real speech it has 3.6–5.4×; after 4,000, 2.2× on the test windows and
/// 1.8–2.5× on 20 s of each of two real BEAT speech files (docs/learning.md).
const DEMO_TRAIN_STEPS: u64 = 4000;

/// The demo's sampling box (lx, ux, ly, uy, lz, uz in arm lengths): about
/// half the demo windows' median wrist envelope, so that the model's
/// gestures have to change to stay inside it.
const DEMO_BOX: &str = "-0.3,0.3,-0.6,0.0,0.2,0.6";

/// Seconds of speech the demo samples gestures for (the paper's study clips).
const DEMO_CLIP_S: f64 = 8.0;

/// The demo's FGD extractor: a brief run (the shipped configuration trains
/// 20,000 updates of 128 windows).
const DEMO_FGD_STEPS: u64 = 300;
const DEMO_FGD_BATCH: usize = 32;

/// Runs of the demo's evaluation (the paper reports 5).
const DEMO_EVAL_RUNS: usize = 2;

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Where everything goes (created if needed).
    #[arg(long, value_name = "DIR", default_value = "gestadapt-demo")]
    out: PathBuf,
    /// Redo every stage, even where its output is up to date.
    #[arg(long)]
    fresh: bool,
    /// Updates of the demo's training run (fewer train faster; the clip
    /// sampled after it diverges below about 1,000).
    #[arg(long, value_name = "N", default_value_t = DEMO_TRAIN_STEPS)]
    train_steps: u64,
    /// Seed of the train/test split (the synthetic corpora are always the
    /// same), e.g. to compare two demo builds with `gestadapt compare`.
    #[arg(long, value_name = "S", default_value_t = SplitConfig::default().seed)]
    seed: u64,
}

/// What a stage did.
enum Done {
    Made,
    Reused,
}

impl Done {
    fn word(&self) -> &'static str {
        match self {
            Done::Made => "made  ",
            Done::Reused => "reused",
        }
    }
}

fn modified(path: &Path) -> Option<SystemTime> {
    std::fs::metadata(path).and_then(|m| m.modified()).ok()
}

/// True when `output` exists and is no older than any of `inputs`.
fn up_to_date(output: &Path, inputs: &[PathBuf]) -> bool {
    let Some(made) = modified(output) else {
        return false;
    };
    inputs
        .iter()
        .all(|input| modified(input).is_some_and(|t| t <= made))
}

pub fn run(args: DemoArgs) -> anyhow::Result<()> {
    let out = &args.out;
    let _lock = OutputLock::acquire(out, "demo")?;
    let corpora = out.join("corpora");
    // Written last by the synth stage: the corpora are complete.
    let synth_done = corpora.join("synth.json");
    let config = SynthConfig::default();
    let synth_stamp = serde_json::json!({"seed": config.seed, "minutes": config.minutes});
    let reuse_synth = !args.fresh
        && std::fs::read_to_string(&synth_done)
            .ok()
            .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok())
            .is_some_and(|stamp| stamp == synth_stamp);
    let done = if reuse_synth {
        Done::Reused
    } else {
        let model = corpora.join(SYNTHETIC_MODEL);
        let dir = model.parent().expect("the model path has a directory");
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write_synthetic_model(&model).with_context(|| format!("writing {}", model.display()))?;
        synthesise_bvh_corpora(&corpora, &config)?;
        synthesise_smplx_corpora(&corpora, &config)?;
        gestadapt_formats::atomic::write(&synth_done, format!("{synth_stamp}\n").as_bytes())
            .with_context(|| format!("writing {}", synth_done.display()))?;
        Done::Made
    };
    println!("synth  {} {}", done.word(), corpora.display());

    let scans_dir = out.join("scans");
    std::fs::create_dir_all(&scans_dir)
        .with_context(|| format!("creating {}", scans_dir.display()))?;
    let mut scans = Vec::new();
    // synth writes every built-in corpus.
    for corpus in gestadapt_dataset::spec::builtin_names() {
        let table = scans_dir.join(format!("{corpus}.csv"));
        let done = if !args.fresh && up_to_date(&table, std::slice::from_ref(&synth_done)) {
            Done::Reused
        } else {
            let spec = CorpusSpec::find(corpus)?;
            let found =
                super::scan::run_scan(&spec, &corpora.join(corpus), &ScanConfig::default())?;
            gestadapt_dataset::table::write(&found.rows, &table)?;
            Done::Made
        };
        let rows: Vec<gestadapt_dataset::scan::Row> = gestadapt_dataset::table::read(&table)?;
        let count = |status| rows.iter().filter(|r| r.status == status).count();
        println!(
            "scan   {} {} ({} ok, {} skipped, {} stray)",
            done.word(),
            table.display(),
            count(Status::Ok),
            count(Status::Skipped),
            count(Status::Stray)
        );
        scans.push(table);
    }

    let split_table = out.join("split.csv");
    // The split's settings, so another --seed redoes the split.
    let split_stamp_path = out.join("split.json");
    let split_stamp =
        serde_json::json!({"seed": args.seed, "test_fraction": DEMO_TEST_FRACTION}).to_string();
    let same_split = std::fs::read_to_string(&split_stamp_path).is_ok_and(|s| s == split_stamp);
    let done = if !args.fresh && same_split && up_to_date(&split_table, &scans) {
        Done::Reused
    } else {
        let config = SplitConfig {
            test_fraction: DEMO_TEST_FRACTION,
            seed: args.seed,
            ..SplitConfig::default()
        };
        let split = super::split::split(&scans, &config)?;
        gestadapt_dataset::table::write(&split.rows, &split_table)?;
        for warning in &split.warnings {
            log::warn!("{warning}");
        }
        super::split::print_summary(&split.corpora, &split_table);
        gestadapt_formats::atomic::write(&split_stamp_path, split_stamp.as_bytes())
            .with_context(|| format!("writing {}", split_stamp_path.display()))?;
        Done::Made
    };
    println!("split  {} {}", done.word(), split_table.display());

    let build_dir = out.join("build");
    let build_json = build_dir.join("build.json");
    let mut inputs = scans.clone();
    inputs.push(split_table.clone());
    let (done, build) = if !args.fresh && up_to_date(&build_json, &inputs) {
        (Done::Reused, BuildJson::read(&build_dir)?)
    } else {
        let model = corpora.join(SYNTHETIC_MODEL);
        let options = BuildOptions {
            config: BuildConfig::default(),
            jobs: None,
            part: None,
            smplx_models: gestadapt_dataset::spec::builtin_names()
                .map(|corpus| (corpus.to_string(), model.clone()))
                .collect(),
        };
        let outcome = super::build::run_build(&scans, &split_table, &build_dir, &options)?;
        (Done::Made, outcome.build)
    };
    super::build::print_funnel(&build);
    println!(
        "build  {} {} ({} shards, {} windows)",
        done.word(),
        build_dir.display(),
        build.shards.len(),
        build.total.windows
    );

    let report_dir = out.join("report");
    let report_json = report_dir.join("report.json");
    let done = if !args.fresh && up_to_date(&report_json, std::slice::from_ref(&build_json)) {
        Done::Reused
    } else {
        let report = super::stats::write_report(&build_dir, &report_dir, None)?;
        let problems = report.integrity.problems();
        if problems > 0 {
            return Err(super::stats::IntegrityFailure(problems).into());
        }
        Done::Made
    };
    println!(
        "stats  {} {}",
        done.word(),
        report_dir.join("report.md").display()
    );

    let beat_scan = scans_dir.join("beat.csv");
    let retarget_dir = out.join("retarget");
    let summary_path = retarget_dir.join("summary.json");
    let done = if !args.fresh && up_to_date(&summary_path, std::slice::from_ref(&beat_scan)) {
        Done::Reused
    } else {
        retarget_take(&beat_scan, &retarget_dir)?;
        Done::Made
    };
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&summary_path)
            .with_context(|| format!("reading {}", summary_path.display()))?,
    )?;
    println!(
        "retarget {} {} (demo robot, {} ticks: wrists {:.2} → {:.2} cm outside the box, {} hard-limit violations)",
        done.word(),
        summary_path.display(),
        summary["ticks"],
        summary["workspace_violation_before_cm"]["mean"].as_f64().unwrap_or(f64::NAN),
        summary["workspace_violation_after_cm"]["mean"].as_f64().unwrap_or(f64::NAN),
        summary["hard_limit_violations"]
    );

    let train_dir = out.join("train");
    let checkpoint = train_dir.join(gestadapt_learning::checkpoint::FILE);
    // A run of another length (an older demo's) is redone.
    let same_length = loss_ends(&train_dir.join("loss.jsonl"))
        .is_ok_and(|(_, _, n)| n as u64 == args.train_steps);
    let done =
        if !args.fresh && same_length && up_to_date(&checkpoint, std::slice::from_ref(&build_json))
        {
            Done::Reused
        } else {
            train_tiny(&build_dir, &train_dir, args.train_steps)?;
            Done::Made
        };
    let (first, last, updates) = loss_ends(&train_dir.join("loss.jsonl"))?;
    println!(
        "train  {} {} (tiny, {updates} updates, loss {first:.3} → {last:.3})",
        done.word(),
        checkpoint.display()
    );

    let sample_dir = out.join("sample");
    let summaries = ["guided", "unguided"].map(|n| sample_dir.join(n).join(super::sample::SUMMARY));
    let current = |s: &PathBuf| up_to_date(s, std::slice::from_ref(&checkpoint));
    let done = if !args.fresh && summaries.iter().all(current) {
        Done::Reused
    } else {
        sample_clip(&corpora, &train_dir, &sample_dir)?;
        Done::Made
    };
    let read = |name: &str| -> anyhow::Result<serde_json::Value> {
        let path = sample_dir.join(name).join(super::sample::SUMMARY);
        let text = std::fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        Ok(serde_json::from_slice(&text)?)
    };
    let (guided, unguided) = (read("guided")?, read("unguided")?);
    let violation = |s: &serde_json::Value| match s["violation_cm"].as_f64() {
        Some(v) => format!("{v:.2} cm"),
        None => "diverged".into(),
    };
    println!(
        "sample {} {} ({:.1} s, {} windows, DDPM: violation {} without guidance → {} with G = {})",
        done.word(),
        sample_dir.join("guided").join(super::sample::BVH).display(),
        guided["audio_s"].as_f64().unwrap_or(f64::NAN),
        guided["windows"],
        violation(&unguided),
        violation(&guided),
        guided["guidance"].as_f64().unwrap_or(f64::NAN)
    );

    let fgd_dir = out.join("fgd");
    let extractor = fgd_dir.join(gestadapt_learning::fgd::train::FILE);
    let done = if !args.fresh && up_to_date(&extractor, std::slice::from_ref(&build_json)) {
        Done::Reused
    } else {
        if fgd_dir.exists() {
            std::fs::remove_dir_all(&fgd_dir)
                .with_context(|| format!("removing {}", fgd_dir.display()))?;
        }
        let mut config = gestadapt_learning::fgd::FgdConfig::default_config();
        config.train.steps = DEMO_FGD_STEPS;
        config.train.batch = DEMO_FGD_BATCH;
        config.train.shuffle_buffer = 256;
        super::train_fgd::run_training(&gestadapt_learning::fgd::train::TrainOptions {
            shards: build_dir.clone(),
            out: fgd_dir.clone(),
            config,
        })?;
        Done::Made
    };
    let meta = gestadapt_learning::fgd::Extractor::load(&fgd_dir)?.meta;
    println!(
        "fgd    {} {} ({} updates, loss {:.3}, held-out loss {})",
        done.word(),
        extractor.display(),
        meta.step,
        meta.train_loss.unwrap_or(f64::NAN),
        meta.held_out_loss
            .map_or("—".to_string(), |v| format!("{v:.3}"))
    );

    let eval_dir = out.join("eval");
    let eval_json = eval_dir.join(super::eval::JSON);
    let done = if !args.fresh && up_to_date(&eval_json, &[checkpoint.clone(), extractor.clone()]) {
        Done::Reused
    } else {
        let options = gestadapt_learning::eval::EvalOptions {
            models: vec![gestadapt_learning::eval::Model {
                checkpoint: train_dir.clone(),
                label: Some("demo model".into()),
            }],
            fgd: fgd_dir.clone(),
            shards: build_dir.clone(),
            split: "test".into(),
            runs: DEMO_EVAL_RUNS,
            guidance: vec![0.0, gestadapt_learning::sample::sampler::DEFAULT_GUIDANCE],
            settings: gestadapt_learning::sample::sampler::Settings {
                method: gestadapt_learning::sample::sampler::Method::Ddim { steps: 20 },
                ..gestadapt_learning::sample::sampler::Settings::paper(
                    gestadapt_learning::checkpoint::load_meta(&train_dir)?
                        .config
                        .diffusion
                        .steps,
                )
            },
            boxes: gestadapt_learning::eval::Boxes::Reference,
            audio: gestadapt_learning::eval::Audio::Own,
            lookahead_s: None,
            limit: None,
            seed: 0,
            batch: 64,
        };
        let report = super::eval::run_eval(&options)?;
        super::eval::write(&report, &eval_dir)?;
        Done::Made
    };
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(&eval_json).with_context(|| format!("reading {}", eval_json.display()))?,
    )?;
    let row = |i: usize| -> String {
        let r = &report["rows"][i];
        let mean = |name: &str| {
            r["summary"][name]["mean"]
                .as_f64()
                .map_or("—".to_string(), |v| format!("{v:.2}"))
        };
        let diverged: u64 = r["runs"].as_array().map_or(0, |runs| {
            runs.iter()
                .filter_map(|m| m["diverged_windows"].as_u64())
                .sum()
        });
        let note = if diverged > 0 {
            format!(", {diverged} windows diverged")
        } else {
            String::new()
        };
        let jerk_ratio = r["summary"]["jerk_cm_s3"]["mean"]
            .as_f64()
            .zip(report["reference"]["jerk_cm_s3"].as_f64())
            .map_or("—".to_string(), |(model, real)| {
                format!("{:.2}", model / real)
            });
        format!(
            "G = {}: FGD {}, Jerk {jerk_ratio}× the real motion's, violation {} cm{note}",
            r["guidance"].as_f64().unwrap_or(f64::NAN),
            mean("fgd"),
            mean("violation_cm")
        )
    };
    println!(
        "eval   {} {} ({} test windows, DDIM 20, {} runs; {}; {})",
        done.word(),
        eval_dir.join(super::eval::MARKDOWN).display(),
        report["windows"],
        DEMO_EVAL_RUNS,
        row(0),
        row(1),
    );

    let clip = out.join("render").join("clip.gif");
    let motions = ["guided", "unguided"].map(|n| sample_dir.join(n).join(super::sample::MOTION));
    if !motions.iter().all(|m| m.exists()) {
        println!("render skipped (the sampled clip diverged: no motion to draw)");
        return Ok(());
    }
    let done = if !args.fresh && up_to_date(&clip, &motions) {
        Done::Reused
    } else {
        std::fs::create_dir_all(clip.parent().expect("a directory"))
            .with_context(|| format!("creating {}", clip.display()))?;
        let args = super::render::RenderArgs {
            motions: motions.to_vec(),
            audio: guided["audio"].as_str().map(PathBuf::from),
            workspace: Some(DEMO_BOX.into()),
            label: vec![
                format!(
                    "G = {}",
                    gestadapt_learning::sample::sampler::DEFAULT_GUIDANCE
                ),
                "G = 0".into(),
            ],
            anonymise: false,
            seed: 0,
            duration: Some(DEMO_CLIP_S),
            size: gestadapt_pictures::render::Layout::default().panel_px,
            json: false,
            out: clip.clone(),
        };
        super::render::render_motions(&args)?;
        Done::Made
    };
    println!(
        "render {} {} (the sampled clip with and without guidance, front and side views)",
        done.word(),
        clip.display()
    );
    Ok(())
}

/// Samples the first [`DEMO_CLIP_S`] seconds of the first synthetic BEAT
/// take's speech in [`DEMO_BOX`] with the demo model, with the paper's
/// guidance (`guided/`) and without it (`unguided/`), on the same seed.
fn sample_clip(corpora: &Path, train_dir: &Path, dir: &Path) -> anyhow::Result<()> {
    let beat = corpora.join("beat");
    let audio = walkdir::WalkDir::new(&beat)
        .sort_by_file_name()
        .into_iter()
        .filter_map(Result::ok)
        .map(|e| e.into_path())
        .find(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("wav")))
        .with_context(|| format!("{}: no WAV to sample for", beat.display()))?;
    for (name, guidance) in [
        ("unguided", 0.0),
        (
            "guided",
            gestadapt_learning::sample::sampler::DEFAULT_GUIDANCE,
        ),
    ] {
        let args = super::sample::SampleArgs {
            checkpoint: train_dir.to_path_buf(),
            audio: audio.clone(),
            workspace: Some(DEMO_BOX.into()),
            workspaces: None,
            duration: Some(DEMO_CLIP_S),
            history: None,
            guidance,
            sampler: super::sample::SamplerKind::Ddpm,
            steps: None,
            seed: 0,
            divergence_bound: gestadapt_learning::sample::sampler::DEFAULT_DIVERGENCE_BOUND,
            json: false,
            out: dir.join(name),
        };
        // A divergence is reported in the summary (and the stage line), not
        // an error of the demo.
        super::sample::run_sampling(&args)?;
    }
    Ok(())
}

/// A fresh `tiny` run of `steps` updates in `dir`.
fn train_tiny(build_dir: &Path, dir: &Path, steps: u64) -> anyhow::Result<()> {
    if dir.exists() {
        std::fs::remove_dir_all(dir).with_context(|| format!("removing {}", dir.display()))?;
    }
    let mut config = gestadapt_learning::model::Config::preset("tiny")?;
    config.train.steps = steps;
    let options = gestadapt_learning::train::TrainOptions {
        shards: build_dir.to_path_buf(),
        out: dir.to_path_buf(),
        config: Some(config),
        corpora: Vec::new(),
        windows: None,
        resume: false,
        steps: None,
        stop_after: None,
    };
    super::train::run_training(&options)?;
    Ok(())
}

/// Means of the first and last ten losses of a run's log, and its length.
fn loss_ends(log: &Path) -> anyhow::Result<(f64, f64, usize)> {
    let text =
        std::fs::read_to_string(log).with_context(|| format!("reading {}", log.display()))?;
    let losses: Vec<f64> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok()?["loss"].as_f64())
        .collect();
    let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
    let n = losses.len();
    Ok((
        mean(&losses[..n.min(10)]),
        mean(&losses[n.saturating_sub(10)..]),
        n,
    ))
}

/// Converts the first good BEAT take of the scan into a motion file whose
/// box is half its wrist envelope, and retargets it onto the demo robot.
fn retarget_take(beat_scan: &Path, dir: &Path) -> anyhow::Result<()> {
    use gestadapt_dataset::motion_file::MotionFile;
    use gestadapt_dataset::skeleton::ARM_LENGTH_M;
    use gestadapt_robots::profile::{RawProfile, DEMO_URDF};
    use gestadapt_robots::{output, retarget, Options};

    let rows: Vec<gestadapt_dataset::scan::Row> = gestadapt_dataset::table::read(beat_scan)?;
    let row = rows
        .iter()
        .find(|r| r.status == Status::Ok)
        .with_context(|| format!("{}: no take to retarget", beat_scan.display()))?;
    let spec = CorpusSpec::find("beat")?;
    let takes = gestadapt_dataset::source::load_segments(&row.motion, &spec, None)?;
    let features = takes[0].features()?;
    let mut motion = MotionFile {
        fps: gestadapt_dataset::resample::TARGET_FPS,
        corpus: "beat".into(),
        source_file: row.id.clone(),
        segment: None,
        workspace: None,
        window_workspaces: None,
        features: features.iter().map(|f| f.map(|v| v as f32)).collect(),
    };
    let (wrists, _) = motion.decoded();
    let mut workspace = [0f32; 6];
    for axis in 0..3 {
        let values = wrists.chunks(3).map(|w| w[axis] / ARM_LENGTH_M as f32);
        let (lo, hi) = values.fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
        let (centre, quarter) = ((lo + hi) / 2.0, (hi - lo) / 4.0);
        workspace[2 * axis] = centre - quarter;
        workspace[2 * axis + 1] = centre + quarter;
    }
    motion.workspace = Some(workspace);
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let motion_path = dir.join("motion.parquet");
    motion.write(&motion_path)?;
    let (raw, profile_path) = RawProfile::find("demo")?;
    let profile = raw.resolve(
        &profile_path,
        Path::new("robots/demo/demo_humanoid.urdf"),
        Some(DEMO_URDF),
    )?;
    let result = retarget(&profile, &motion, &motion_path, &Options::default())?;
    output::write(dir, &result)?;
    Ok(())
}
