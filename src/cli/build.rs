//! `gestadapt build` and `gestadapt merge`: the dataset's shards from scan
//! and split tables, with a progress bar, a funnel table per corpus, and
//! exit code 3 under `--strict` when a recording was skipped.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use clap::Args;
use gestadapt_dataset::build::{build, merge, BuildOptions, Finished, Outcome, Part};
use gestadapt_dataset::shard::config::BuildConfig;
use gestadapt_dataset::shard::manifest::BuildJson;

use super::lock::OutputLock;
use super::{print_json, UsageError};

#[derive(Args, Debug)]
pub struct BuildArgs {
    /// Scan tables from `gestadapt scan`, one or more.
    #[arg(long, value_name = "FILE.csv", num_args = 1.., required = true)]
    scan: Vec<PathBuf>,
    /// The split table from `gestadapt split`.
    #[arg(long, value_name = "FILE.csv")]
    split: PathBuf,
    /// The build directory: shards under train/ and test/, build.json,
    /// run.json, and the per-recording spills a rerun resumes from.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Build configuration (configs/build.toml shows the defaults).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Build only part I of N (for a cluster array job); `merge` the parts.
    #[arg(long, value_name = "I/N", value_parser = parse_part)]
    part: Option<Part>,
    /// SMPL-X model for the SMPL-X corpora, as PATH (all of them) or
    /// CORPUS=PATH; repeatable.
    #[arg(long, value_name = "[CORPUS=]PATH")]
    smplx_model: Vec<String>,
    /// Exit with code 3 when any recording was skipped.
    #[arg(long)]
    strict: bool,
    /// Print the resolved configuration and exit.
    #[arg(long)]
    print_config: bool,
    /// Print build.json's summary on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct MergeArgs {
    /// Directories of `build --part I/N` runs, all parts of one build.
    #[arg(value_name = "PART_DIR", required = true)]
    parts: Vec<PathBuf>,
    /// The build directory to write.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Worker threads for packing (default: one per core).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Exit with code 3 when any recording was skipped.
    #[arg(long)]
    strict: bool,
    /// Print build.json's summary on stdout.
    #[arg(long)]
    json: bool,
}

fn parse_part(text: &str) -> Result<Part, String> {
    let bad = || format!("`{text}` is not I/N with 1 <= I <= N");
    let (i, n) = text.split_once('/').ok_or_else(bad)?;
    let (index, count) = (
        i.parse::<u64>().map_err(|_| bad())?,
        n.parse::<u64>().map_err(|_| bad())?,
    );
    if index == 0 || index > count {
        return Err(bad());
    }
    Ok(Part { index, count })
}

/// Some recordings were skipped and `--strict` was given (exit code 3).
#[derive(Debug, thiserror::Error)]
#[error("{0} recording(s) skipped, and --strict")]
pub struct StrictFailure(pub usize);

/// `--smplx-model` values: `CORPUS=PATH` for one corpus, `PATH` for every
/// SMPL-X corpus.
fn smplx_models(values: &[String]) -> BTreeMap<String, PathBuf> {
    let mut models = BTreeMap::new();
    for value in values {
        match value.split_once('=') {
            Some((corpus, path)) if !corpus.contains('/') => {
                models.insert(corpus.to_string(), PathBuf::from(path));
            }
            _ => {
                for corpus in gestadapt_dataset::spec::builtin_names() {
                    models
                        .entry(corpus.to_string())
                        .or_insert_with(|| PathBuf::from(value));
                }
            }
        }
    }
    models
}

pub fn run(args: BuildArgs) -> anyhow::Result<()> {
    let config = match &args.config {
        Some(path) => BuildConfig::from_file(path).map_err(|e| UsageError(e.to_string()))?,
        None => BuildConfig::default(),
    };
    if args.print_config {
        return print_json(&config);
    }
    let options = BuildOptions {
        config,
        jobs: args.jobs.map(usize::from),
        part: args.part,
        smplx_models: smplx_models(&args.smplx_model),
    };
    let _lock = OutputLock::acquire(&args.out, "build")?;
    let outcome = run_build(&args.scan, &args.split, &args.out, &options)?;
    report(
        &outcome,
        &args.out,
        args.json,
        args.strict,
        args.part.is_some(),
    )
}

pub fn run_merge(args: MergeArgs) -> anyhow::Result<()> {
    let _lock = OutputLock::acquire(&args.out, "merge")?;
    let outcome = merge(&args.parts, &args.out, args.jobs.map(usize::from)).map_err(usage)?;
    report(&outcome, &args.out, args.json, args.strict, false)
}

/// Input errors are usage errors (exit 2); the rest exit 1.
fn usage(e: gestadapt_dataset::build::BuildError) -> anyhow::Error {
    match e {
        gestadapt_dataset::build::BuildError::Inputs(message) => UsageError(message).into(),
        gestadapt_dataset::build::BuildError::Spec(e) => UsageError(e.to_string()).into(),
        other => other.into(),
    }
}

/// Builds with a progress bar on stderr: recordings, windows, MB/s, ETA.
pub fn run_build(
    scans: &[PathBuf],
    split: &Path,
    out: &Path,
    options: &BuildOptions,
) -> anyhow::Result<Outcome> {
    let recordings: u64 = scans
        .iter()
        .filter_map(|p| gestadapt_dataset::table::read::<gestadapt_dataset::scan::Row>(p).ok())
        .flatten()
        .filter(|r| r.status == gestadapt_dataset::scan::Status::Ok)
        .filter(|r| options.part.is_none_or(|p| p.holds(&r.id)))
        .count() as u64;
    let bar = indicatif::ProgressBar::new(recordings).with_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} recordings, {msg}, {elapsed} (ETA {eta})",
        )
        .expect("a valid template"),
    );
    let (bytes, windows) = (AtomicU64::new(0), AtomicU64::new(0));
    let started = Instant::now();
    let progress = |done: &Finished| {
        let b = bytes.fetch_add(done.input_bytes, Ordering::Relaxed) + done.input_bytes;
        let w = windows.fetch_add(done.windows, Ordering::Relaxed) + done.windows;
        let seconds = started.elapsed().as_secs_f64().max(1e-3);
        bar.set_message(format!("{w} windows, {:.0} MB/s", b as f64 / 1e6 / seconds));
        bar.inc(1);
    };
    let outcome = build(scans, split, out, options, &progress).map_err(usage)?;
    bar.finish_and_clear();
    Ok(outcome)
}

fn report(
    outcome: &Outcome,
    out: &Path,
    json: bool,
    strict: bool,
    part: bool,
) -> anyhow::Result<()> {
    let build = &outcome.build;
    for skip in &build.total.skipped {
        log::warn!("skipped {} ({:?}): {}", skip.id, skip.reason, skip.detail);
    }
    if json {
        print_json(&serde_json::json!({
            "out": out,
            "built": outcome.built,
            "reused": outcome.reused,
            "shards": build.shards,
            "corpora": build.corpora,
            "total": build.total,
        }))?;
    } else {
        print_funnel(build);
        if part {
            println!(
                "part written under {} (merge the parts with `gestadapt merge`)",
                out.display()
            );
        } else {
            println!(
                "{} shards, {} windows -> {} (build.json)",
                build.shards.len(),
                build.total.windows,
                out.display()
            );
        }
    }
    let skipped = build.total.skipped.len();
    if strict && skipped > 0 {
        return Err(StrictFailure(skipped).into());
    }
    Ok(())
}

/// A table of the funnel per corpus: candidates, each filter's drops, kept.
pub fn print_funnel(build: &BuildJson) {
    println!(
        "{:<15} {:>5} {:>7} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}",
        "corpus",
        "recs",
        "hours",
        "candidates",
        "no_ext",
        "no_audio",
        "missing",
        "unstable",
        "still",
        "silence",
        "kept",
        "test"
    );
    let total = "total".to_string();
    let rows = build
        .corpora
        .iter()
        .chain(std::iter::once((&total, &build.total)));
    for (corpus, s) in rows {
        let f = &s.funnel;
        println!(
            "{corpus:<15} {:>5} {:>7.2} {:>9} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}",
            s.recordings,
            s.hours,
            f.candidates,
            f.no_extension,
            f.audio_ended,
            f.missing_frames,
            f.unstable_envelope,
            f.stationary,
            f.silence,
            f.kept,
            s.test_windows
        );
    }
}
