//! `gestadapt stats`: what a build's shards hold, checked against its
//! `build.json` and comparable with the paper — the funnel, per-corpus
//! tables of envelopes, box volumes, wrist speed and reach, each corpus's
//! share of the pooled workspace, the cross-recording envelope analysis of
//! §III-C, the Fig. 2 views, and integrity checks.
//!
//! This file runs the analysis ([`analyse`]). [`read`] gets the columns
//! (the shard reader's projected read for the small ones, a streaming pass
//! for motion); [`tables`] makes the per-corpus tables; [`nearest`],
//! [`coverage`] and [`pca`] are the analyses; [`integrity`] checks the
//! files; [`report`] holds the report's types and writes `report.md`,
//! `report.json` and the figures through [`gestadapt_pictures::plot`];
//! [`config`] and [`error`] are the settings and the errors; [`compare`]
//! compares two builds; [`audit`] reports what the scans decided about each
//! recording's motion and audio, before a build.

pub mod audit;
pub mod compare;
pub mod config;
pub mod coverage;
pub mod error;
pub mod integrity;
pub mod nearest;
pub mod pca;
pub mod read;
pub mod report;
pub mod tables;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub use config::StatsConfig;
pub use error::StatsError;
pub use read::ENVELOPE_NAMES;
pub use report::{
    CorpusStats, FunnelRow, Integrity, PcaSummary, Report, View, Views, REPORT_SCHEMA,
};

use coverage::Axis;
use gestadapt_dataset::shard::manifest::{BuildJson, CorpusSummary};
use gestadapt_dataset::shard::{HISTORY, STORED};
use gestadapt_dataset::skeleton::ARM_LENGTH_M;
use read::Windows;
use tables::{Quantiles, SplitCount};

/// The front, side and top views: their names, and the box axes on the
/// horizontal and vertical axis (0 = x, 1 = y, 2 = z).
pub const VIEWS: [(&str, [usize; 2]); 3] = [("front", [0, 1]), ("side", [2, 1]), ("top", [0, 2])];

/// Progress of a stats run, reported from any thread.
#[derive(Clone, Copy, Debug)]
pub enum Step<'a> {
    /// A stage starts, with this many steps.
    Stage(&'a str, u64),
    /// One step of the current stage is done.
    Tick,
}

/// Called at every [`Step`].
pub type Progress<'a> = &'a (dyn Fn(Step) + Sync);

/// Analyses the build in `dir`.
pub fn analyse(
    dir: &Path,
    config: &StatsConfig,
    progress: Progress,
) -> Result<(Report, Views), StatsError> {
    let build = BuildJson::read(dir)?;
    let mut integrity = Integrity::default();

    progress(Step::Stage("checking shards", build.shards.len() as u64));
    let (problems, usable) = integrity::check_shards(dir, &build.shards, &|| progress(Step::Tick));
    integrity.shards = problems;
    let shards: Vec<(PathBuf, String)> = build
        .shards
        .iter()
        .zip(&usable)
        .filter(|(_, rows)| rows.is_some())
        .map(|(s, _)| {
            let folder = s.path.split('/').next().unwrap_or_default().to_string();
            (dir.join(&s.path), folder)
        })
        .collect();

    progress(Step::Stage("reading labels and envelopes", 1));
    let windows = read::windows(&shards, read::Projection::EnvelopesAndWrists)?;
    let per_corpus = windows.per_corpus();
    progress(Step::Tick);

    let sides = tables::sides(windows.labels());
    integrity.leaks = sides.leaks.clone();
    integrity.misfiled_rows = sides.misfiled;

    // The motion pass: every window checked, a sample kept for the PCA.
    let offsets = shard_offsets(&usable);
    let samples = pca_rows(&windows, &per_corpus, &offsets, config);
    progress(Step::Stage("checking motion", shards.len() as u64));
    let paths: Vec<PathBuf> = shards.iter().map(|(p, _)| p.clone()).collect();
    let checks = read::check_all(&paths, &samples, &|| progress(Step::Tick))?;
    let mut sample_rows: Vec<(usize, Vec<f32>)> = Vec::new();
    for (k, check) in checks.into_iter().enumerate() {
        integrity.non_finite_windows += check.non_finite;
        integrity.non_unit_windows += check.non_unit;
        for (row, what) in check.examples {
            let i = offsets[k] + row as usize;
            if i < windows.len() {
                integrity.example(format!("{}: {what}", windows.name(i)));
            }
        }
        sample_rows.extend(
            check
                .sample
                .into_iter()
                .map(|(row, frame)| (offsets[k] + row as usize, frame)),
        );
    }

    progress(Step::Stage("envelopes and wrists", 4));
    let per_window = per_window(&windows);
    for (i, w) in per_window.iter().enumerate() {
        if !w.contains_wrists {
            integrity.envelope_misses += 1;
            integrity.example(format!(
                "{}: the envelope does not hold the window's wrists",
                windows.name(i)
            ));
        }
    }
    progress(Step::Tick);
    let to_cm = |d: Option<f64>| d.map(|d| d * ARM_LENGTH_M * 100.0);
    let nearest_wrist: Vec<Option<f64>> =
        nearest::nearest_other_all(&windows.envelope, &windows.recording)
            .into_iter()
            .map(to_cm)
            .collect();
    progress(Step::Tick);
    let nearest_body: Vec<Option<f64>> =
        nearest::nearest_other_all(&windows.body_envelope, &windows.recording)
            .into_iter()
            .map(to_cm)
            .collect();
    progress(Step::Tick);

    let mut values: Vec<(&'static str, Vec<Option<f64>>)> = windows.envelope_columns();
    values.push((
        "box_volume_m3",
        per_window.iter().map(|w| Some(w.volume_m3)).collect(),
    ));
    values.push((
        "wrist_speed_m_s",
        per_window.iter().map(|w| Some(w.speed_m_s)).collect(),
    ));
    values.push((
        "reach_m",
        per_window.iter().map(|w| Some(w.reach_m)).collect(),
    ));
    values.push(("nearest_wrist_cm", nearest_wrist.clone()));
    values.push(("nearest_body_cm", nearest_body.clone()));
    let table = tables::quantiles(&windows.corpora, &windows.corpus, &values);
    progress(Step::Tick);

    progress(Step::Stage("workspace coverage and PCA", 2));
    let thresholds: Vec<u32> = per_corpus
        .iter()
        .map(|&n| ((n as f64 * config.support_share).ceil() as u32).max(1))
        .collect();
    let (supports, pooled_support) = workspace(&windows, &thresholds, config);
    let views = VIEWS
        .iter()
        .map(|&(name, dims)| view(&windows, &thresholds, config, name, dims))
        .collect();
    progress(Step::Tick);
    let (pca, pca_points) = fit_pca(&windows, &sample_rows);
    progress(Step::Tick);

    let mut corpora = BTreeMap::new();
    for (c, name) in windows.corpora.iter().enumerate() {
        let mut stats = corpus_stats(&table[&Some(name.clone())]);
        stats.windows = per_corpus[c] as u64;
        stats.support_m3 = supports[c];
        stats.workspace_share = if pooled_support > 0.0 {
            supports[c] / pooled_support
        } else {
            0.0
        };
        corpora.insert(name.clone(), stats);
    }
    let mut pooled = corpus_stats(&table[&None]);
    pooled.windows = windows.len() as u64;
    pooled.support_m3 = pooled_support;
    pooled.workspace_share = 1.0;

    let (funnel, funnel_total) = funnel(&build, &sides.counts);
    for (name, row) in funnel.iter().chain([(&"total".to_string(), &funnel_total)]) {
        let in_shards = row.train.windows + row.test.windows;
        if in_shards != row.funnel.kept {
            integrity.count_mismatches.push(format!(
                "{name}: {in_shards} windows in the shards, build.json says {}",
                row.funnel.kept
            ));
        }
    }

    let report = Report {
        schema: REPORT_SCHEMA.into(),
        gestadapt_version: env!("CARGO_PKG_VERSION").into(),
        build_version: build.gestadapt_version.clone(),
        build_config_sha256: build.config.sha256(),
        config: config.clone(),
        shards: build.shards.len() as u64,
        windows: windows.len() as u64,
        funnel,
        funnel_total,
        corpora,
        pooled,
        pca,
        integrity,
        figures: Vec::new(),
    };
    let views = Views {
        corpora: windows.corpora.clone(),
        pca_points,
        views,
        nearest_wrist_cm: nearest_wrist.into_iter().flatten().collect(),
        nearest_body_cm: nearest_body.into_iter().flatten().collect(),
    };
    Ok((report, views))
}

fn corpus_stats(q: &BTreeMap<String, Quantiles>) -> CorpusStats {
    CorpusStats {
        envelope: ENVELOPE_NAMES
            .iter()
            .map(|&n| (n.to_string(), q[n]))
            .collect(),
        box_volume_m3: q["box_volume_m3"],
        wrist_speed_m_s: q["wrist_speed_m_s"],
        reach_m: q["reach_m"],
        nearest_wrist_cm: q["nearest_wrist_cm"],
        nearest_body_cm: q["nearest_body_cm"],
        ..CorpusStats::default()
    }
}

/// Per-window derived values.
struct PerWindow {
    volume_m3: f64,
    speed_m_s: f64,
    reach_m: f64,
    contains_wrists: bool,
}

/// How far (arm lengths) a wrist may sit outside its own envelope before it
/// counts as a miss: the envelope is rounded to f32 after dividing by the
/// arm length, so the two disagree by ~1e-7; 1e-5 (7 µm) is far above that.
const CONTAIN_TOLERANCE: f64 = 1e-5;

fn per_window(windows: &Windows) -> Vec<PerWindow> {
    use rayon::prelude::*;
    (0..windows.len())
        .into_par_iter()
        .map(|i| {
            let e = windows.envelope[i].map(f64::from);
            let volume_m3 = (e[1] - e[0]) * (e[3] - e[2]) * (e[5] - e[4]) * ARM_LENGTH_M.powi(3);
            let wrists = windows.wrists_of(i);
            let at = |frame: usize, hand: usize, axis: usize| {
                f64::from(wrists[frame * 6 + hand * 3 + axis])
            };
            let (mut speed, mut reach, mut contains) = (0.0, 0.0f64, true);
            for frame in HISTORY..STORED {
                for hand in 0..2 {
                    let step: f64 = (0..3)
                        .map(|a| (at(frame, hand, a) - at(frame - 1, hand, a)).powi(2))
                        .sum();
                    speed += step.sqrt() * 15.0;
                    let r: f64 = (0..3).map(|a| at(frame, hand, a).powi(2)).sum();
                    reach = reach.max(r.sqrt());
                    for a in 0..3 {
                        let p = at(frame, hand, a) / ARM_LENGTH_M;
                        if p < e[2 * a] - CONTAIN_TOLERANCE || p > e[2 * a + 1] + CONTAIN_TOLERANCE
                        {
                            contains = false;
                        }
                    }
                }
            }
            PerWindow {
                volume_m3,
                speed_m_s: speed / (2 * (STORED - HISTORY)) as f64,
                reach_m: reach,
                contains_wrists: contains,
            }
        })
        .collect()
}

/// The first row of each usable shard (rows as its footer says) in
/// [`Windows`] order.
fn shard_offsets(usable: &[Option<u64>]) -> Vec<usize> {
    let mut at = 0;
    usable
        .iter()
        .flatten()
        .map(|&rows| {
            let here = at;
            at += rows as usize;
            here
        })
        .collect()
}

/// Rows (per readable shard) sampled for the PCA: up to
/// `pca_windows_per_corpus` windows per corpus, evenly spaced.
fn pca_rows(
    windows: &Windows,
    per_corpus: &[usize],
    offsets: &[usize],
    config: &StatsConfig,
) -> Vec<Vec<u64>> {
    let mut seen = vec![0usize; windows.corpora.len()];
    let mut rows = vec![Vec::new(); offsets.len()];
    let mut shard = 0;
    for i in 0..windows.len() {
        while shard + 1 < offsets.len() && offsets[shard + 1] <= i {
            shard += 1;
        }
        let c = windows.corpus[i] as usize;
        let step = per_corpus[c].div_ceil(config.pca_windows_per_corpus.max(1));
        if seen[c].is_multiple_of(step.max(1)) {
            rows[shard].push((i - offsets[shard]) as u64);
        }
        seen[c] += 1;
    }
    rows
}

fn fit_pca(windows: &Windows, sample: &[(usize, Vec<f32>)]) -> (PcaSummary, Vec<Vec<[f32; 2]>>) {
    let refs: Vec<&[f32]> = sample.iter().map(|(_, f)| f.as_slice()).collect();
    let mut points = vec![Vec::new(); windows.corpora.len()];
    let Some(pca) = pca::Pca::fit(&refs, 2) else {
        return (PcaSummary::default(), points);
    };
    for (i, frame) in sample {
        let p = pca.project(frame);
        points[windows.corpus[*i] as usize].push([p[0] as f32, p[1] as f32]);
    }
    let summary = PcaSummary {
        frames: sample.len() as u64,
        explained: pca.explained.clone(),
    };
    (summary, points)
}

/// The envelopes of corpus `c` (or all, `None`) as boxes in metres.
fn boxes_m(windows: &Windows, c: Option<usize>) -> impl Iterator<Item = [f64; 6]> + '_ {
    windows
        .envelope
        .iter()
        .zip(&windows.corpus)
        .filter(move |(_, &k)| c.is_none_or(|c| c == k as usize))
        .map(|(e, _)| e.map(|b| f64::from(b) * ARM_LENGTH_M))
}

/// Grid axes spanning every envelope along box axes `dims`.
fn axes_for(windows: &Windows, dims: &[usize], cell_m: f64) -> Vec<Axis> {
    dims.iter()
        .map(|&d| {
            let (mut low, mut high) = (f64::INFINITY, f64::NEG_INFINITY);
            for b in boxes_m(windows, None) {
                low = low.min(b[2 * d]);
                high = high.max(b[2 * d + 1]);
            }
            if !low.is_finite() || !high.is_finite() {
                (low, high) = (-0.5, 0.5);
            }
            // Garbage bounds must not make a grid of billions of cells.
            Axis::spanning(low.max(-3.0), high.min(3.0), cell_m)
        })
        .collect()
}

/// Each corpus's support volume in 3-D (cells covered by at least
/// `thresholds[c]` of its envelopes), and that of their union (m³).
fn workspace(windows: &Windows, thresholds: &[u32], config: &StatsConfig) -> (Vec<f64>, f64) {
    let axes = axes_for(windows, &[0, 1, 2], config.cell_3d_m);
    let cells: usize = axes.iter().map(|a| a.cells).product();
    let mut union = vec![false; cells];
    let mut volumes = Vec::new();
    for (c, &threshold) in thresholds.iter().enumerate() {
        let grid = coverage::count(&axes, &[0, 1, 2], boxes_m(windows, Some(c)));
        let support = grid.support(threshold);
        let n = support.iter().filter(|&&s| s).count();
        volumes.push(n as f64 * grid.cell_size());
        union.iter_mut().zip(&support).for_each(|(u, &s)| *u |= s);
    }
    let cell = config.cell_3d_m.powi(3);
    (volumes, union.iter().filter(|&&s| s).count() as f64 * cell)
}

fn view(
    windows: &Windows,
    thresholds: &[u32],
    config: &StatsConfig,
    name: &'static str,
    dims: [usize; 2],
) -> View {
    let axes = axes_for(windows, &dims, config.cell_2d_m);
    let pooled = coverage::count(&axes, &dims, boxes_m(windows, None));
    let supports = (0..windows.corpora.len())
        .map(|c| coverage::count(&axes, &dims, boxes_m(windows, Some(c))).support(thresholds[c]))
        .collect();
    let label = |d: usize| ["x (m)", "y (m)", "z (m)"][d];
    View {
        name,
        axes: [label(dims[0]), label(dims[1])],
        pooled,
        supports,
    }
}

/// The funnel per corpus and in total (build.json's summaries), with the
/// sides as the shards hold them (recordings per side from `build.json`'s
/// inputs, since a recording that kept no window has no rows).
fn funnel(
    build: &BuildJson,
    counts: &BTreeMap<(String, String), SplitCount>,
) -> (BTreeMap<String, FunnelRow>, FunnelRow) {
    // `None` is the total.
    let row = |corpus: Option<&str>, summary: &CorpusSummary| {
        let side = |s: &str| {
            let mut count = SplitCount::default();
            for ((c, folder), n) in counts {
                if folder == s && corpus.is_none_or(|name| name == c) {
                    count.windows += n.windows;
                }
            }
            count.recordings = build
                .inputs
                .recordings
                .iter()
                .filter(|r| {
                    r.split == s && corpus.is_none_or(|c| r.id.split('/').next() == Some(c))
                })
                .count() as u64;
            count
        };
        FunnelRow {
            recordings: summary.recordings,
            hours: summary.hours,
            funnel: summary.funnel,
            train: side("train"),
            test: side("test"),
            skipped: summary.skipped.len() as u64,
        }
    };
    let rows = build
        .corpora
        .iter()
        .map(|(name, summary)| (name.clone(), row(Some(name), summary)))
        .collect();
    (rows, row(None, &build.total))
}
