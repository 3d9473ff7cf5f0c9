//! The dataset build (`gestadapt build`, `gestadapt merge`): scanned and
//! split recordings → windows → Parquet shards, with `build.json`.
//!
//! [`window`] cuts one recording (under the thresholds of
//! [`crate::shard::config`]);
//! [`recording`] turns one recording into its spill file (resumable);
//! [`pack`] packs the spills into shards in the format of
//! [`crate::shard`]. This
//! module reads the inputs, runs the recordings on a thread pool, and writes
//! `build.json` (only what the inputs and config determine) and `run.json`
//! (when, where, how many threads). Spills are removed once the shards are
//! written; a rerun over a finished build checks the inputs' checksums
//! against `build.json` and, when nothing changed, leaves it as it is. A part build (`--part I/N`) stops after
//! its spills and writes `part.json`; [`merge`] packs parts as one build.

pub mod pack;
pub mod recording;

pub mod spill;
pub mod window;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::checksum::file_sha256;
use crate::scan::{Row, Status};
use crate::shard::config::BuildConfig;
use crate::shard::manifest::ShardEntry;
use crate::shard::manifest::{
    BuildJson, CorpusSummary, InputRecording, Inputs, SkipReason, Skipped,
};
use crate::spec::CorpusSpec;
use crate::split::SplitRow;
use recording::RecordingReport;

pub use crate::shard::manifest::BUILD_SCHEMA;
/// Version stamped in `part.json`.
const PART_SCHEMA: &str = "gestadapt.part/2";

/// A build that cannot run (a bad recording never stops one: it is
/// reported).
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error(transparent)]
    Table(#[from] crate::table::TableError),
    #[error(transparent)]
    Shard(#[from] crate::shard::ShardError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Spec(#[from] crate::spec::SpecError),
    #[error(transparent)]
    Manifest(#[from] crate::shard::manifest::ManifestError),
    /// Inputs that do not fit together (a usage or configuration error).
    #[error("{0}")]
    Inputs(String),
    /// An input table whose content is wrong in itself (bad data).
    #[error("{0}")]
    BadTable(String),
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> BuildError + '_ {
    move |source| BuildError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// A recording's report (and whether its spill was reused), or why it was
/// skipped.
type RecordingResult = Result<(RecordingReport, bool), Skipped>;

/// `--part I/N`: the I-th of N subsets of the recordings (1-based), as
/// [`balance`] deals them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Part {
    pub index: u64,
    pub count: u64,
}

/// How the recordings were dealt to the parts, in `part.json`: the same in
/// every part of one build.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Balance {
    /// The rule: `frames, longest first`.
    pub by: String,
    /// Source frames per part.
    pub frames: Vec<u64>,
    /// Recordings per part.
    pub recordings: Vec<u64>,
}

/// Deals recordings of `frames` (in any fixed order) to `count` parts,
/// longest first, each to the part with the fewest frames so far (ties: the
/// lower part; equal lengths: the earlier recording first), so the parts
/// take about as long whatever the lengths. Returns each recording's part
/// (1-based) and the balance.
pub fn balance(frames: &[u64], count: u64) -> (Vec<u64>, Balance) {
    let count = count.max(1);
    let mut order: Vec<usize> = (0..frames.len()).collect();
    order.sort_by_key(|&i| (std::cmp::Reverse(frames[i]), i));
    let mut loads: std::collections::BinaryHeap<std::cmp::Reverse<(u64, u64)>> =
        (1..=count).map(|p| std::cmp::Reverse((0, p))).collect();
    let mut parts = vec![0; frames.len()];
    let mut balance = Balance {
        by: "frames, longest first".into(),
        frames: vec![0; count as usize],
        recordings: vec![0; count as usize],
    };
    for i in order {
        let std::cmp::Reverse((load, part)) = loads.pop().expect("count >= 1 parts");
        parts[i] = part;
        balance.frames[part as usize - 1] += frames[i];
        balance.recordings[part as usize - 1] += 1;
        loads.push(std::cmp::Reverse((load + frames[i], part)));
    }
    (parts, balance)
}

/// How to build.
#[derive(Clone, Debug)]
pub struct BuildOptions {
    pub config: BuildConfig,
    /// Worker threads; `None` for one per core.
    pub jobs: Option<usize>,
    pub part: Option<Part>,
    /// SMPL-X model per corpus name, overriding the specs'.
    pub smplx_models: BTreeMap<String, PathBuf>,
}

/// Called once per finished recording, from any thread.
pub type Progress<'a> = &'a (dyn Fn(&Finished) + Sync);

/// What one recording came to, for progress.
pub struct Finished {
    pub input_bytes: u64,
    pub windows: u64,
    /// Recordings this build (or part) runs, in all.
    pub of: u64,
}

/// What a build or merge wrote.
#[derive(Clone, Debug)]
pub struct Outcome {
    pub build: BuildJson,
    pub built: usize,
    pub reused: usize,
}

/// `part.json`: a part build's results, for `merge`.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct PartJson {
    schema: String,
    gestadapt_version: String,
    part: Part,
    balance: Balance,
    config: BuildConfig,
    models: BTreeMap<String, String>,
    /// Every recording of the whole build, so merge can check coverage.
    expected: Vec<String>,
    reports: Vec<RecordingReport>,
    skipped: Vec<Skipped>,
}

/// The recordings to build, with their split and spec, and those the scan
/// already skipped.
struct Plan {
    jobs: Vec<(Row, String)>,
    scan_skipped: Vec<Skipped>,
    specs: BTreeMap<String, CorpusSpec>,
    models: BTreeMap<String, String>,
}

fn plan(scans: &[PathBuf], split: &Path, options: &BuildOptions) -> Result<Plan, BuildError> {
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    for path in scans {
        for row in crate::table::read::<Row>(path)? {
            if row.status == Status::Stray {
                continue;
            }
            if rows.contains_key(&row.id) {
                return Err(BuildError::Inputs(format!(
                    "recording `{}` is in two scan tables (the second: {})",
                    row.id,
                    path.display()
                )));
            }
            rows.insert(row.id.clone(), row);
        }
    }
    // A recording listed twice (on one side or on both) is refused: with the
    // last row winning, a test recording could be trained on unseen.
    let mut sides: BTreeMap<String, (u64, SplitRow)> = BTreeMap::new();
    for (line, row) in crate::table::read_with_lines::<SplitRow>(split)? {
        if let Some((first, earlier)) = sides.get(&row.id) {
            return Err(BuildError::BadTable(format!(
                "{}:{line}: lists `{}` again, as {} (line {first} has it as {}): each recording \
                 is on one side once",
                split.display(),
                row.id,
                row.split.as_str(),
                earlier.split.as_str()
            )));
        }
        sides.insert(row.id.clone(), (line, row));
    }
    for id in sides.keys() {
        if rows.get(id).is_none_or(|r| r.status != Status::Ok) {
            return Err(BuildError::Inputs(format!(
                "{} lists `{id}`, which no scan table has as ok: rerun `gestadapt split` on these scans",
                split.display()
            )));
        }
    }
    let mut jobs = Vec::new();
    let mut scan_skipped = Vec::new();
    for (id, row) in rows {
        if row.status == Status::Skipped {
            let detail = row.reason.replace(
                &row.motion.display().to_string(),
                &row.motion.file_name().unwrap_or_default().to_string_lossy(),
            );
            scan_skipped.push(Skipped {
                id,
                corpus: row.corpus,
                reason: SkipReason::Scan,
                detail,
            });
            continue;
        }
        let side = sides.get(&id).ok_or_else(|| {
            BuildError::Inputs(format!(
                "`{id}` is in a scan table but not in {}: rerun `gestadapt split` on these scans",
                split.display()
            ))
        })?;
        jobs.push((row, side.1.split.as_str().to_string()));
    }
    let mut specs = BTreeMap::new();
    let mut models = BTreeMap::new();
    for (row, _) in &jobs {
        if specs.contains_key(&row.corpus) {
            continue;
        }
        let mut spec = CorpusSpec::find(&row.corpus)?;
        if let Some(smplx) = spec.smplx.as_mut() {
            if let Some(model) = options.smplx_models.get(&row.corpus) {
                smplx.model = model.clone();
            }
            let sha = file_sha256(&smplx.model).unwrap_or_else(|_| "missing".to_string());
            models.insert(row.corpus.clone(), sha);
        }
        specs.insert(row.corpus.clone(), spec);
    }
    Ok(Plan {
        jobs,
        scan_skipped,
        specs,
        models,
    })
}

impl From<serde_json::Error> for BuildError {
    fn from(e: serde_json::Error) -> BuildError {
        BuildError::Inputs(e.to_string())
    }
}

/// What the config, code version, a corpus's model and a repaired frame
/// rate amount to: a spill made under another stamp is rebuilt.
fn stamp(config: &BuildConfig, model: Option<&String>, repaired_fps: Option<f64>) -> String {
    let text = serde_json::json!({
        "config": config,
        "repaired_fps": repaired_fps,
        "version": env!("CARGO_PKG_VERSION"),
        "build_schema": BUILD_SCHEMA,
        "shard_schema": crate::shard::SCHEMA_VERSION,
        "model": model,
    })
    .to_string();
    crate::checksum::hex(&Sha256::digest(text.as_bytes()))
}

/// Removes the temporary files a killed run left under `dir`.
fn remove_partials(dir: &Path) -> Result<(), BuildError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        if entry
            .file_name()
            .to_string_lossy()
            .starts_with(".gestadapt-partial-")
        {
            std::fs::remove_file(entry.path()).map_err(io_error(&entry.path()))?;
        }
    }
    Ok(())
}

/// The finished build in `out`, when `build.json` is there and was made
/// from the same recordings (by checksum), splits, config, code and models.
fn up_to_date(
    out: &Path,
    plan: &Plan,
    config: &BuildConfig,
    jobs: Option<usize>,
) -> Result<Option<BuildJson>, BuildError> {
    let Ok(previous) = BuildJson::read(out) else {
        return Ok(None);
    };
    // A recording that failed last time is retried, so a build that
    // skipped any beyond the scan's own is never up to date.
    let skipped: BTreeSet<&str> = previous
        .total
        .skipped
        .iter()
        .map(|k| k.id.as_str())
        .collect();
    let scan_skipped: BTreeSet<&str> = plan.scan_skipped.iter().map(|k| k.id.as_str()).collect();
    let same_setup = previous.config == *config
        && previous.inputs.models == plan.models
        && previous.gestadapt_version == env!("CARGO_PKG_VERSION")
        && previous.inputs.recordings.len() == plan.jobs.len()
        && skipped == scan_skipped;
    if !same_setup {
        return Ok(None);
    }
    let listed: BTreeMap<&str, &InputRecording> = previous
        .inputs
        .recordings
        .iter()
        .map(|r| (r.id.as_str(), r))
        .collect();
    let unchanged = on_pool(jobs, || {
        plan.jobs.par_iter().all(|(row, side)| {
            let Some(listed) = listed.get(row.id.as_str()) else {
                return false;
            };
            let audio = row.audio.as_ref().unwrap_or(&row.motion);
            listed.split == *side
                && listed.repaired_fps == row.repaired_fps()
                && file_sha256(&row.motion).is_ok_and(|s| s == listed.motion_sha256)
                && file_sha256(audio).is_ok_and(|s| s == listed.audio_sha256)
        })
    })?;
    let shards_there = previous.shards.iter().all(|s| out.join(&s.path).is_file());
    Ok((unchanged && shards_there).then_some(previous))
}

/// Removes the spills under `dir` that are not in `keep`: all of them once
/// the shards are written, or those of recordings this build does not hold
/// (left by an earlier build over other inputs), so `spill/` does not grow.
fn remove_spills(dir: &Path, keep: &BTreeSet<PathBuf>) -> Result<(), BuildError> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.flatten() {
        let path = entry.path();
        if path.extension().is_some_and(|e| e == "spill") && !keep.contains(&path) {
            std::fs::remove_file(&path).map_err(io_error(&path))?;
        }
    }
    Ok(())
}

/// Runs `f` on a pool of `jobs` threads (or rayon's default).
fn on_pool<T: Send>(jobs: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, BuildError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(jobs) = jobs {
        builder = builder.num_threads(jobs);
    }
    let pool = builder
        .build()
        .map_err(|e| BuildError::Inputs(format!("cannot start {jobs:?} threads: {e}")))?;
    Ok(pool.install(f))
}

/// Builds the dataset from scan and split tables into `out`.
pub fn build(
    scans: &[PathBuf],
    split: &Path,
    out: &Path,
    options: &BuildOptions,
    progress: Progress,
) -> Result<Outcome, BuildError> {
    let started = Instant::now();
    options.config.validate().map_err(BuildError::Inputs)?;
    let plan = plan(scans, split, options)?;
    let spill_dir = out.join("spill");
    std::fs::create_dir_all(&spill_dir).map_err(io_error(&spill_dir))?;
    for dir in [
        out.to_path_buf(),
        spill_dir.clone(),
        out.join("train"),
        out.join("test"),
    ] {
        remove_partials(&dir)?;
    }
    let frames: Vec<u64> = plan
        .jobs
        .iter()
        .map(|(r, _)| r.frames.unwrap_or(0))
        .collect();
    let (parts, balanced) = balance(&frames, options.part.map_or(1, |p| p.count));
    let chosen: Vec<&(Row, String)> = plan
        .jobs
        .iter()
        .zip(&parts)
        .filter(|(_, part)| options.part.is_none_or(|p| p.index == **part))
        .map(|(job, _)| job)
        .collect();
    let config = &options.config;
    if options.part.is_none() {
        if let Some(previous) = up_to_date(out, &plan, config, options.jobs)? {
            // Nothing changed since the last build: its shards stand.
            remove_spills(&spill_dir, &BTreeSet::new())?;
            write_run_json(out, "build", started, options.jobs, 0, plan.jobs.len())?;
            return Ok(Outcome {
                build: previous,
                built: 0,
                reused: plan.jobs.len(),
            });
        }
    }
    // Largest recordings first, so no thread is left with a big one at the
    // end: the threads take them from one queue in that order (a split
    // range would hand the second thread the small half first). The results
    // go back into id order below.
    let mut order: Vec<usize> = (0..chosen.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(chosen[i].0.motion_bytes.unwrap_or(0)));
    let mut results: Vec<(usize, RecordingResult)> = on_pool(options.jobs, || {
        order
            .iter()
            .par_bridge()
            .map(|&i| {
                let (row, side) = chosen[i];
                let spec = &plan.specs[&row.corpus];
                let job = recording::Job {
                    row,
                    split: side,
                    spec,
                };
                let stamp = stamp(config, plan.models.get(&row.corpus), row.repaired_fps());
                let result = recording::build(&job, &spill_dir, config, &stamp);
                let bytes = row.motion_bytes.unwrap_or(0) + row.audio_bytes.unwrap_or(0);
                let windows = result.as_ref().map_or(0, |(r, _)| r.funnel.kept);
                progress(&Finished {
                    input_bytes: bytes,
                    windows,
                    of: chosen.len() as u64,
                });
                let result = result.map_err(|(reason, detail)| Skipped {
                    id: row.id.clone(),
                    corpus: row.corpus.clone(),
                    reason,
                    detail,
                });
                (i, result)
            })
            .collect()
    })?;
    results.sort_by_key(|(i, _)| *i);
    let mut reports = Vec::new();
    let mut skipped = plan.scan_skipped.clone();
    let (mut built, mut reused) = (0, 0);
    for (_, result) in results {
        match result {
            Ok((report, was_reused)) => {
                if was_reused {
                    reused += 1;
                } else {
                    built += 1;
                }
                reports.push(report);
            }
            Err(skip) => skipped.push(skip),
        }
    }

    let keep = chosen
        .iter()
        .map(|(row, _)| recording::spill_path(&spill_dir, &row.id))
        .collect();
    remove_spills(&spill_dir, &keep)?;

    if let Some(part) = options.part {
        let json = PartJson {
            schema: PART_SCHEMA.into(),
            gestadapt_version: env!("CARGO_PKG_VERSION").into(),
            part,
            balance: balanced,
            config: config.clone(),
            models: plan.models.clone(),
            expected: plan.jobs.iter().map(|(r, _)| r.id.clone()).collect(),
            reports: reports.clone(),
            skipped: skipped.clone(),
        };
        write_json(&out.join("part.json"), &json)?;
    }
    let spills: Vec<(RecordingReport, PathBuf)> = reports
        .into_iter()
        .map(|r| {
            let path = recording::spill_path(&spill_dir, &r.id);
            (r, path)
        })
        .collect();
    let build = match options.part {
        // A part stops at its spills; merge packs them.
        Some(_) => {
            let reports: Vec<RecordingReport> = spills.iter().map(|(r, _)| r.clone()).collect();
            summarise(config, plan.models, &reports, skipped, Vec::new())
        }
        None => {
            let build = finish(out, config, plan.models, spills, skipped, options.jobs)?;
            // The shards hold every window now; a rerun checks build.json.
            remove_spills(&spill_dir, &BTreeSet::new())?;
            build
        }
    };
    write_run_json(out, "build", started, options.jobs, built, reused)?;
    Ok(Outcome {
        build,
        built,
        reused,
    })
}

/// Packs the spills of part builds into `out`, byte for byte as one build
/// of all their recordings would.
pub fn merge(parts: &[PathBuf], out: &Path, jobs: Option<usize>) -> Result<Outcome, BuildError> {
    let started = Instant::now();
    let mut jsons: Vec<(PathBuf, PartJson)> = Vec::new();
    for dir in parts {
        let path = dir.join("part.json");
        let text = std::fs::read_to_string(&path).map_err(io_error(&path))?;
        let schema = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v["schema"].as_str().map(String::from));
        if schema.as_deref() != Some(PART_SCHEMA) {
            return Err(BuildError::Inputs(format!(
                "{}: schema {}, this tool merges {PART_SCHEMA} (rebuild the part)",
                path.display(),
                schema.map_or("missing".into(), |s| format!("`{s}`"))
            )));
        }
        let json: PartJson = serde_json::from_str(&text)
            .map_err(|e| BuildError::Inputs(format!("{}: {e}", path.display())))?;
        jsons.push((dir.clone(), json));
    }
    let Some((_, first)) = jsons.first() else {
        return Err(BuildError::Inputs("merge needs at least one part".into()));
    };
    let first = first.clone();
    let mut seen = BTreeSet::new();
    for (dir, json) in &jsons {
        let same = json.config == first.config
            && json.models == first.models
            && json.expected == first.expected
            && json.balance == first.balance
            && json.gestadapt_version == first.gestadapt_version
            && json.part.count == first.part.count;
        if !same {
            return Err(BuildError::Inputs(format!(
                "{} is a part of another build (its config, models, recordings or part count differ)",
                dir.display()
            )));
        }
        if !seen.insert(json.part.index) {
            return Err(BuildError::Inputs(format!(
                "part {}/{} is given twice",
                json.part.index, json.part.count
            )));
        }
    }
    let missing: Vec<String> = (1..=first.part.count)
        .filter(|i| !seen.contains(i))
        .map(|i| format!("{i}/{}", first.part.count))
        .collect();
    if !missing.is_empty() {
        return Err(BuildError::Inputs(format!(
            "parts missing: {}",
            missing.join(", ")
        )));
    }
    let mut spills = Vec::new();
    let mut skipped = BTreeSet::new();
    for (dir, json) in &jsons {
        for report in &json.reports {
            spills.push((
                report.clone(),
                recording::spill_path(&dir.join("spill"), &report.id),
            ));
        }
        skipped.extend(json.skipped.iter().cloned());
    }
    spills.sort_by(|a, b| a.0.id.cmp(&b.0.id));
    std::fs::create_dir_all(out).map_err(io_error(out))?;
    for dir in [out.to_path_buf(), out.join("train"), out.join("test")] {
        remove_partials(&dir)?;
    }
    let build = finish(
        out,
        &first.config,
        first.models.clone(),
        spills,
        skipped.into_iter().collect(),
        jobs,
    )?;
    write_run_json(out, "merge", started, jobs, 0, 0)?;
    Ok(Outcome {
        build,
        built: 0,
        reused: 0,
    })
}

/// Packs the spills (sorted by id) per split and writes `build.json`.
fn finish(
    out: &Path,
    config: &BuildConfig,
    models: BTreeMap<String, String>,
    spills: Vec<(RecordingReport, PathBuf)>,
    skipped: Vec<Skipped>,
    jobs: Option<usize>,
) -> Result<BuildJson, BuildError> {
    let paths: BTreeMap<String, PathBuf> = spills
        .iter()
        .map(|(r, path)| (r.id.clone(), path.clone()))
        .collect();
    let read = |report: &RecordingReport, offset: u64, rows: u64| {
        let path = &paths[&report.id];
        spill::read_windows(path, offset, rows)
            .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", path.display())))
    };
    let reports = spills.into_iter().map(|(r, _)| r).collect();
    assemble(out, config, models, reports, skipped, &read, jobs)
}

/// Writes a finished build into `out` from recordings whose windows are
/// already cut: packs each split's windows (recordings in id order) into
/// shards and writes `build.json`. The build uses it over its spills; tools
/// and tests that make windows without native recordings (constructed
/// builds, the stats benchmark) call it with their own `windows`.
pub fn assemble(
    out: &Path,
    config: &BuildConfig,
    models: BTreeMap<String, String>,
    mut reports: Vec<RecordingReport>,
    skipped: Vec<Skipped>,
    windows: pack::WindowSource,
    jobs: Option<usize>,
) -> Result<BuildJson, BuildError> {
    config.validate().map_err(BuildError::Inputs)?;
    reports.sort_by(|a, b| a.id.cmp(&b.id));
    let of_split = |split: &str| -> Vec<&RecordingReport> {
        reports.iter().filter(|r| r.split == split).collect()
    };
    let (test, train) = (of_split("test"), of_split("train"));
    let shards = on_pool(
        jobs,
        || -> Result<Vec<ShardEntry>, crate::shard::ShardError> {
            let mut shards = pack::pack(out, "test", &test, windows, config)?;
            shards.extend(pack::pack(out, "train", &train, windows, config)?);
            Ok(shards)
        },
    )??;
    let build = summarise(config, models, &reports, skipped, shards);
    write_json(&out.join("build.json"), &build)?;
    Ok(build)
}

fn summarise(
    config: &BuildConfig,
    models: BTreeMap<String, String>,
    reports: &[RecordingReport],
    mut skipped: Vec<Skipped>,
    shards: Vec<ShardEntry>,
) -> BuildJson {
    skipped.sort();
    let mut corpora: BTreeMap<String, CorpusSummary> = BTreeMap::new();
    let mut total = CorpusSummary::default();
    for report in reports {
        for summary in [
            corpora.entry(report.corpus.clone()).or_default(),
            &mut total,
        ] {
            summary.recordings += 1;
            summary.hours += report.hours();
            summary.windows += report.funnel.kept;
            match report.split.as_str() {
                "test" => summary.test_windows += report.funnel.kept,
                _ => summary.train_windows += report.funnel.kept,
            }
            summary.funnel.add(&report.funnel);
        }
    }
    for skip in &skipped {
        for summary in [corpora.entry(skip.corpus.clone()).or_default(), &mut total] {
            summary.skipped.push(skip.clone());
            *summary.skipped_by_reason.entry(skip.reason).or_default() += 1;
        }
    }
    BuildJson {
        schema: BUILD_SCHEMA.into(),
        gestadapt_version: env!("CARGO_PKG_VERSION").into(),
        shard_schema: crate::shard::SCHEMA_VERSION.into(),
        config: config.clone(),
        inputs: Inputs {
            models,
            recordings: reports
                .iter()
                .map(|r| InputRecording {
                    id: r.id.clone(),
                    split: r.split.clone(),
                    motion_sha256: r.motion_sha256.clone(),
                    audio_sha256: r.audio_sha256.clone(),
                    windows: r.funnel.kept,
                    motion_s: r.motion_s(),
                    audio_s: r.audio_s(),
                    overlap_s: r.motion_s().min(r.audio_s()),
                    trimmed_s: (r.motion_s() - r.audio_s()).max(0.0),
                    repaired_fps: r.repaired_fps,
                })
                .collect(),
        },
        shards,
        corpora,
        total,
    }
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<(), BuildError> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    gestadapt_formats::atomic::write(path, text.as_bytes()).map_err(io_error(path))
}

/// `run.json`: the facts of this run that `build.json` must not hold.
fn write_run_json(
    out: &Path,
    command: &str,
    started: Instant,
    jobs: Option<usize>,
    built: usize,
    reused: usize,
) -> Result<(), BuildError> {
    let since_epoch = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let host = std::fs::read_to_string("/etc/hostname")
        .map(|h| h.trim().to_string())
        .unwrap_or_default();
    let json = serde_json::json!({
        "command": command,
        "gestadapt_version": env!("CARGO_PKG_VERSION"),
        "finished_unix_s": since_epoch,
        "seconds": started.elapsed().as_secs_f64(),
        "threads": jobs.unwrap_or_else(rayon::current_num_threads),
        "host": host,
        "recordings_built": built,
        "recordings_reused": reused,
    });
    write_json(&out.join("run.json"), &json)
}

#[cfg(test)]
mod part_tests {
    use super::*;

    #[test]
    fn parts_are_dealt_longest_first() {
        // Uneven lengths: a few long takes among many short clips, as when
        // BEAT's 120 fps takes share a build with SHOW's 10-s clips.
        let mut frames: Vec<u64> = (0..200).map(|i| 300 + (i * 37) % 200).collect();
        frames.extend([80_000, 60_000, 45_000, 20_000, 7_000]);
        let (parts, balance) = super::balance(&frames, 4);
        assert_eq!(balance.recordings.iter().sum::<u64>(), frames.len() as u64);
        assert_eq!(
            balance.frames.iter().sum::<u64>(),
            frames.iter().sum::<u64>()
        );
        for p in 1..=4u64 {
            let load: u64 = frames
                .iter()
                .zip(&parts)
                .filter(|(_, q)| **q == p)
                .map(|(f, _)| f)
                .sum();
            assert_eq!(load, balance.frames[p as usize - 1]);
        }
        // The longest part cannot be shorter than the longest recording; the
        // others fill up to it.
        let (max, min) = (
            *balance.frames.iter().max().unwrap(),
            *balance.frames.iter().min().unwrap(),
        );
        assert_eq!(max, 80_000);
        assert!(min >= 60_000, "{balance:?}");
        // By id hash, as before, the same recordings land far apart.
        let hashed: Vec<u64> = (0..frames.len())
            .map(|i| {
                let digest = Sha256::digest(format!("corpus/rec_{i:03}").as_bytes());
                u64::from_le_bytes(digest[..8].try_into().unwrap()) % 4
            })
            .collect();
        let mut loads = [0u64; 4];
        for (f, p) in frames.iter().zip(&hashed) {
            loads[*p as usize] += f;
        }
        assert!(loads.iter().max().unwrap() - loads.iter().min().unwrap() > max - min);
        // Even lengths: LPT leaves parts within one recording of each other.
        let even: Vec<u64> = (0..103).map(|i| 1000 + i % 7).collect();
        let (_, b) = super::balance(&even, 4);
        let spread = b.frames.iter().max().unwrap() - b.frames.iter().min().unwrap();
        assert!(spread <= 1006, "{b:?}");
        assert_eq!(
            b.recordings.iter().max().unwrap() - b.recordings.iter().min().unwrap(),
            1
        );
        // One part holds everything.
        assert_eq!(super::balance(&even, 1).0, vec![1; 103]);
    }
}
