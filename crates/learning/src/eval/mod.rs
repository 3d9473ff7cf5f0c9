//! Evaluation (paper §V-A, Tables I and III): generates the motion of every
//! window of a split with one or more checkpoints and guidance strengths,
//! several runs each, and scores it with FGD, BC, Jerk and Violation.
//!
//! - [`onsets`]: librosa's default onset detector on 16 kHz audio;
//! - [`beats`]: motion beats and the beat-consistency score;
//! - [`table`]: the report as Markdown and JSON tables;
//! - this file: generation and the metrics of each run.
//!
//! Each window is generated as the model was trained: its 4 real history
//! frames, its own audio, and a box — its own envelope (`reference`), or
//! the envelope of a window of another recording (`swap`, the paper's
//! unseen-workspace condition). Run r draws window w's noise from stream w
//! of seed `seed + r`, so runs differ and a rerun is identical. Per run:
//! - FGD: the Fréchet distance between the extractor's features of the
//!   real 34-frame windows and of the generated ones (real history + 30
//!   generated frames), as Trimodal compares them; with it the mean L1
//!   distance between paired features;
//! - BC: per window and wrist, audio onsets from its audio and motion
//!   beats from the wrist's speed over all 34 frames ([`beats`] documents
//!   the choices), both restricted to the 30 target frames (the history is
//!   real motion in both); the two wrists' scores averaged, then the
//!   windows with at least one onset;
//! - Jerk: per window over its target frames (backward differences reach
//!   into the history, so the seam counts), mean over windows;
//! - Violation: per window, the largest wrist distance from its box over
//!   the target frames, mean over windows.
//!
//! The real windows get the same BC, Jerk and Violation once, as the
//! reference row. A run in which any window diverges is reported as
//! diverged (the paper's "Diverged" for G = 128); its other windows are
//! still scored, and the count is given.

pub mod beats;
pub mod onsets;
pub mod table;

use std::path::PathBuf;
use std::time::Instant;

use crate::checkpoint::{self, CheckpointError, Loaded};
use crate::fgd::{self, Extractor};
use crate::model::data::to_representation;
use crate::sample::sampler::{Method, Request, Sampler, Settings};
use crate::sample::{self, Frame};
use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::metrics::{self, FPS};
use gestadapt_dataset::rng::Rng;
use gestadapt_dataset::shard::reader::{Entry, ReaderError, Split};
use gestadapt_dataset::shard::{HISTORY, STORED};
use gestadapt_dataset::spec::CorpusSpec;

/// Which box each window is generated in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Boxes {
    /// The window's own envelope.
    Reference,
    /// The envelope of a window of another recording.
    Swap,
}

/// Which audio each window is generated from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Audio {
    /// The window's own.
    Own,
    /// That of a window of another recording (BC is still scored against
    /// the window's own audio): the motion of a model that listens moves
    /// away from the real motion (FGD, feature distance) and off its beats.
    Swap,
}

/// One model to evaluate.
#[derive(Clone, Debug)]
pub struct Model {
    pub checkpoint: PathBuf,
    /// Its row label (derived from the checkpoint when `None`).
    pub label: Option<String>,
}

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub models: Vec<Model>,
    /// The FGD extractor's run directory.
    pub fgd: PathBuf,
    pub shards: PathBuf,
    pub split: String,
    pub runs: usize,
    /// One row per model and value.
    pub guidance: Vec<f64>,
    /// The sampler; its `guidance` is replaced by each value above.
    pub settings: Settings,
    pub boxes: Boxes,
    pub audio: Audio,
    /// Listening: each window hears only its history's audio and the first
    /// S seconds of its own, silence after (live's `--lookahead`).
    pub lookahead_s: Option<f64>,
    /// Evaluate only this many windows, spread evenly over the split.
    pub limit: Option<usize>,
    pub seed: u64,
    /// Windows per denoiser call.
    pub batch: usize,
}

#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    #[error(transparent)]
    Reader(#[from] ReaderError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Fgd(#[from] fgd::FgdError),
    #[error("FGD: {0}")]
    Distance(#[from] fgd::DistanceError),
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// Options that do not fit the inputs (the CLI treats it as a usage
    /// error).
    #[error("{0}")]
    Request(String),
}

/// The metrics of one run of one row.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RunMetrics {
    pub seed: u64,
    pub fgd: Option<f64>,
    /// Mean L1 distance between paired real and generated features.
    pub feature_l1: Option<f64>,
    /// Mean distance of each generated wrist from the real window's at the
    /// same frame (cm): how closely the model reproduces the motion it was
    /// conditioned on, which only a model that overfits those windows
    /// should do (`train --windows`).
    pub wrist_error_cm: Option<f64>,
    pub bc: Option<f64>,
    pub jerk_cm_s3: Option<f64>,
    pub violation_cm: Option<f64>,
    pub windows: usize,
    pub diverged_windows: usize,
    /// Seconds spent generating and scoring.
    pub generation_s: f64,
    pub metrics_s: f64,
}

/// One row: a model at one guidance strength, over every run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Row {
    pub label: String,
    pub checkpoint: String,
    pub guidance: f64,
    /// What the checkpoint is: corpora, representation, workspace input.
    pub corpora: Vec<String>,
    pub representation: String,
    pub workspace_input: bool,
    /// Mean ± std over the runs.
    pub summary: table::Summary,
    pub runs: Vec<RunMetrics>,
}

/// BC, Jerk and Violation of the real windows under the same boxes.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Reference {
    pub bc: Option<f64>,
    pub jerk_cm_s3: Option<f64>,
    pub violation_cm: Option<f64>,
}

/// A whole evaluation.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    pub schema: &'static str,
    pub shards: String,
    pub split: String,
    pub boxes: Boxes,
    pub audio: Audio,
    pub lookahead_s: Option<f64>,
    pub windows: usize,
    /// Windows with at least one audio onset (those BC averages over).
    pub windows_with_onsets: usize,
    pub sampler: String,
    pub fgd_extractor: String,
    pub fgd_extractor_sha256: String,
    pub reference: Reference,
    pub rows: Vec<Row>,
}

pub const SCHEMA_VERSION: &str = "gestadapt.eval/1";

/// Random streams of the box and audio partners.
const BOX_STREAM: u64 = 7;
const AUDIO_STREAM: u64 = 11;

/// A window with what every row reuses: its real motion, audio onsets and
/// box.
struct Prepared {
    entry: usize,
    /// The entry whose audio the model hears.
    audio_from: usize,
    workspace: [f64; 6],
    /// Onset times (s) within the target frames.
    onsets: Vec<f64>,
}

/// The entries to evaluate: all, or `limit` spread evenly (every k-th).
fn select(entries: &[Entry], limit: Option<usize>) -> Vec<usize> {
    let n = entries.len();
    match limit {
        Some(limit) if limit < n => (0..limit).map(|i| i * n / limit).collect(),
        _ => (0..n).collect(),
    }
}

/// For window i, the index of a window from another recording: the
/// entries in a seeded order, each taking the first one after it (going
/// round) whose recording differs; `None` when the split has only one
/// recording.
/// `stream` keeps the box and audio partners independent.
fn swap_partners(
    entries: &[Entry],
    chosen: &[usize],
    seed: u64,
    stream: u64,
) -> Option<Vec<usize>> {
    let order = Rng::new(seed).fork(stream).permutation(entries.len());
    let mut place = vec![0usize; entries.len()];
    for (k, &e) in order.iter().enumerate() {
        place[e] = k;
    }
    chosen
        .iter()
        .map(|&i| {
            (1..entries.len())
                .map(|s| order[(place[i] + s) % entries.len()])
                .find(|&j| entries[j].recording != entries[i].recording)
        })
        .collect()
}

/// Seconds from a target frame index of a window (frame 4 is t = 0).
fn target_time(frame: usize) -> f64 {
    (frame - HISTORY) as f64 / FPS
}

/// Audio onsets within the target frames, in target time.
fn target_onsets(audio: &[i16]) -> Vec<f64> {
    let samples: Vec<f32> = audio.iter().map(|&s| s as f32 / 32768.0).collect();
    let start = HISTORY as f64 / FPS;
    onsets::onset_times(&samples, gestadapt_dataset::audio::DATASET_RATE_HZ)
        .into_iter()
        .filter(|&t| t >= start)
        .map(|t| t - start)
        .collect()
}

/// What one window's 34 frames score.
struct Scored {
    bc: Option<f64>,
    jerk: Option<f64>,
    violation: f64,
}

fn score(frames: &[Frame], workspace: &[f64; 6], onsets: &[f64]) -> Scored {
    let wrists = sample::wrists_m(frames);
    let violation = metrics::violation_cm(&wrists[6 * HISTORY..], workspace);
    let jerk = metrics::jerk_cm_s3(&wrists, HISTORY);
    // Each wrist's BC, averaged (EMAGE averages over joints).
    let per_wrist: Vec<Option<f64>> = (0..2)
        .map(|w| {
            let positions: Vec<[f64; 3]> = wrists
                .chunks_exact(6)
                .map(|f| [f[3 * w], f[3 * w + 1], f[3 * w + 2]])
                .collect();
            let times: Vec<f64> = beats::motion_beat_frames(&positions, beats::SPEED_THRESHOLD)
                .into_iter()
                .filter(|&f| f >= HISTORY)
                .map(target_time)
                .collect();
            beats::beat_consistency(&times, onsets, beats::SIGMA_S)
        })
        .collect();
    let bc = match per_wrist[..] {
        [Some(l), Some(r)] => Some((l + r) / 2.0),
        _ => None,
    };
    Scored {
        bc,
        jerk,
        violation,
    }
}

/// Means over the windows that have a value.
fn mean(values: impl Iterator<Item = Option<f64>>) -> Option<f64> {
    let (sum, n) = values
        .flatten()
        .fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    (n > 0).then(|| sum / n as f64)
}

fn frames_of(motion: &[f32]) -> Vec<Frame> {
    motion
        .chunks_exact(FEATURE_DIM)
        .map(|f| f.try_into().expect("123-D frames"))
        .collect()
}

/// A corpus's title as its built-in spec gives it (its id otherwise).
fn corpus_title(id: &str) -> String {
    CorpusSpec::find(id).map_or_else(|_| id.to_string(), |spec| spec.title)
}

/// A row's label from its checkpoint when none is given.
pub fn describe(loaded: &Loaded) -> String {
    let config = &loaded.meta.config.model;
    let corpora = &loaded.meta.corpora;
    let mut label = match corpora.as_slice() {
        [] => "all corpora".to_string(),
        [one] => format!("{} expert", corpus_title(one)),
        many => many.join("+"),
    };
    if config.representation == crate::model::config::Representation::Holistic {
        label.push_str(", holistic");
    }
    if !config.workspace {
        label.push_str(", w/o workspace");
    }
    label
}

/// Progress of an evaluation: windows generated so far, of `total`.
pub struct Progress {
    pub done: u64,
    pub total: u64,
}

/// Most runs one evaluation takes (the paper reports 5): each generates
/// every window again.
pub const MAX_RUNS: usize = 1000;

/// Runs the evaluation.
pub fn evaluate(options: &EvalOptions, on: &mut dyn FnMut(Progress)) -> Result<Report, EvalError> {
    if options.models.is_empty() || options.guidance.is_empty() || options.runs == 0 {
        return Err(EvalError::Request(
            "eval needs at least one checkpoint, one guidance value and one run".into(),
        ));
    }
    if options.runs > MAX_RUNS {
        return Err(EvalError::Request(format!(
            "{} runs is above the most an evaluation takes, {MAX_RUNS}",
            options.runs
        )));
    }
    gestadapt_formats::limits::limits()
        .check_batch("the batch", options.batch)
        .map_err(|e| EvalError::Request(e.to_string()))?;
    let extractor = Extractor::load(&options.fgd)?;
    let split = Split::open(&options.shards, &options.split)?;
    if split.entries.len() < 2 {
        return Err(EvalError::Request(format!(
            "{}: the {} split has {} windows; FGD needs at least 2",
            options.shards.display(),
            options.split,
            split.entries.len()
        )));
    }
    let chosen = select(&split.entries, options.limit);
    let partners = |swap: bool, what: &str, stream: u64| {
        if !swap {
            return Ok(chosen.clone());
        }
        swap_partners(&split.entries, &chosen, options.seed, stream).ok_or_else(|| {
            EvalError::Request(format!(
                "--{what} swap needs windows of at least two recordings in the {} split",
                options.split
            ))
        })
    };
    let box_partners = partners(options.boxes == Boxes::Swap, "boxes", BOX_STREAM)?;
    let audio_partners = partners(options.audio == Audio::Swap, "audio", AUDIO_STREAM)?;

    // One pass over the real windows: onsets, reference scores, features.
    let mut prepared = Vec::with_capacity(chosen.len());
    let mut real_scores = Vec::with_capacity(chosen.len());
    let mut real_features = Vec::with_capacity(chosen.len());
    for (c, chunk) in chosen.chunks(options.batch).enumerate() {
        let ids: Vec<_> = chunk.iter().map(|&i| split.entries[i].id).collect();
        let windows = split.read(&ids)?;
        for (k, (&entry, window)) in chunk.iter().zip(&windows).enumerate() {
            let i = c * options.batch + k;
            let workspace = split.entries[box_partners[i]].envelope.map(f64::from);
            let onsets = target_onsets(&window.audio);
            real_scores.push(score(&frames_of(&window.motion), &workspace, &onsets));
            prepared.push(Prepared {
                entry,
                audio_from: audio_partners[i],
                workspace,
                onsets,
            });
        }
        let refs: Vec<&[f32]> = windows.iter().map(|w| w.motion.as_slice()).collect();
        real_features.extend(extractor.features(&refs)?);
    }
    let reference = Reference {
        bc: mean(real_scores.iter().map(|s| s.bc)),
        jerk_cm_s3: mean(real_scores.iter().map(|s| s.jerk)),
        violation_cm: mean(real_scores.iter().map(|s| Some(s.violation))),
    };

    let total =
        (options.models.len() * options.guidance.len() * options.runs * chosen.len()) as u64;
    let mut done = 0u64;
    let device = crate::model::device();
    let mut rows = Vec::new();
    let mut schedule_steps = None;
    for model in &options.models {
        let loaded = checkpoint::load(&model.checkpoint)?;
        let k = loaded.meta.config.diffusion.steps;
        if *schedule_steps.get_or_insert(k) != k {
            return Err(EvalError::Request(format!(
                "{}: a {k}-step diffusion schedule; the checkpoints of one evaluation must share theirs",
                model.checkpoint.display()
            )));
        }
        let sampler = Sampler::new(&loaded, &device)?;
        let label = model.label.clone().unwrap_or_else(|| describe(&loaded));
        for &guidance in &options.guidance {
            let settings = Settings {
                guidance,
                ..options.settings
            };
            let mut runs = Vec::new();
            for run in 0..options.runs {
                let seed = options.seed + run as u64;
                let metrics = one_run(
                    &split,
                    &prepared,
                    &real_features,
                    &extractor,
                    &sampler,
                    &loaded,
                    &settings,
                    seed,
                    options.batch,
                    options.lookahead_s,
                    &mut |n| {
                        done += n;
                        on(Progress { done, total });
                    },
                )?;
                runs.push(metrics);
            }
            let config = &loaded.meta.config.model;
            rows.push(Row {
                label: if options.guidance.len() > 1 {
                    format!("{label}, G = {guidance}")
                } else {
                    label.clone()
                },
                checkpoint: model.checkpoint.display().to_string(),
                guidance,
                corpora: loaded.meta.corpora.clone(),
                representation: format!("{:?}", config.representation).to_lowercase(),
                workspace_input: config.workspace,
                summary: table::summarise(&runs),
                runs,
            });
        }
    }
    Ok(Report {
        schema: SCHEMA_VERSION,
        shards: options.shards.display().to_string(),
        split: options.split.clone(),
        boxes: options.boxes,
        audio: options.audio,
        lookahead_s: options.lookahead_s,
        windows: chosen.len(),
        windows_with_onsets: prepared.iter().filter(|p| !p.onsets.is_empty()).count(),
        sampler: match options.settings.method {
            Method::Ddpm => "ddpm".to_string(),
            Method::Ddim { steps } => format!("ddim {steps}"),
        },
        fgd_extractor: options.fgd.display().to_string(),
        fgd_extractor_sha256: extractor.sha256.clone(),
        reference,
        rows,
    })
}

/// Generates and scores every prepared window once with `seed`.
#[allow(clippy::too_many_arguments)]
fn one_run(
    split: &Split,
    prepared: &[Prepared],
    real_features: &[Vec<f64>],
    extractor: &Extractor,
    sampler: &Sampler,
    loaded: &Loaded,
    settings: &Settings,
    seed: u64,
    batch: usize,
    lookahead_s: Option<f64>,
    on_windows: &mut dyn FnMut(u64),
) -> Result<RunMetrics, EvalError> {
    let representation = loaded.meta.config.model.representation;
    let dim = representation.dim();
    let root = Rng::new(seed);
    let mut generation_s = 0.0;
    let mut metrics_s = 0.0;
    let mut scores = Vec::new();
    let mut generated_features = Vec::new();
    let mut paired = Vec::new();
    let mut wrist_errors = Vec::new();
    let mut diverged = 0usize;
    for (c, chunk) in prepared.chunks(batch).enumerate() {
        let tick = Instant::now();
        let ids: Vec<_> = chunk.iter().map(|p| split.entries[p.entry].id).collect();
        let windows = split.read(&ids)?;
        let heard = if chunk.iter().all(|p| p.audio_from == p.entry) {
            windows.iter().map(|w| w.audio.clone()).collect()
        } else {
            let ids: Vec<_> = chunk
                .iter()
                .map(|p| split.entries[p.audio_from].id)
                .collect();
            split
                .read(&ids)?
                .into_iter()
                .map(|w| w.audio)
                .collect::<Vec<_>>()
        };
        let mut heard: Vec<Vec<i16>> = heard;
        if let Some(s) = lookahead_s {
            let cut = sample::listening_cut(s);
            for audio in &mut heard {
                audio[cut..].fill(0);
            }
        }
        let requests = chunk
            .iter()
            .zip(&windows)
            .zip(heard)
            .enumerate()
            .map(|(k, ((p, w), audio))| Request {
                history: to_representation(&w.motion[..HISTORY * FEATURE_DIM], representation),
                audio,
                workspace: p.workspace,
                rng: root.fork((c * batch + k) as u64),
            })
            .collect();
        let outcomes = sampler.sample(requests, settings, || {})?;
        generation_s += tick.elapsed().as_secs_f64();
        let tick = Instant::now();
        let mut made = Vec::new();
        for (k, ((p, w), outcome)) in chunk.iter().zip(&windows).zip(outcomes).enumerate() {
            let Ok(generated) = outcome else {
                diverged += 1;
                continue;
            };
            let mut frames = frames_of(&w.motion[..HISTORY * FEATURE_DIM]);
            let mut degenerate = false;
            for frame in generated.frames.chunks_exact(dim) {
                match sample::tidy(frame, representation) {
                    Ok(f) => frames.push(f),
                    Err(_) => degenerate = true,
                }
            }
            if degenerate {
                diverged += 1;
                continue;
            }
            debug_assert_eq!(frames.len(), STORED);
            let real = sample::wrists_m(&frames_of(&w.motion[HISTORY * FEATURE_DIM..]));
            let made_wrists = sample::wrists_m(&frames[HISTORY..]);
            wrist_errors.push(
                real.chunks_exact(3)
                    .zip(made_wrists.chunks_exact(3))
                    .map(|(a, b)| {
                        100.0
                            * a.iter()
                                .zip(b)
                                .map(|(x, y)| (x - y).powi(2))
                                .sum::<f64>()
                                .sqrt()
                    })
                    .sum::<f64>()
                    / (real.len() / 3) as f64,
            );
            scores.push(score(&frames, &p.workspace, &p.onsets));
            made.push((c * batch + k, frames.concat()));
        }
        let refs: Vec<&[f32]> = made.iter().map(|(_, m)| m.as_slice()).collect();
        for ((index, _), features) in made.iter().zip(extractor.features(&refs)?) {
            paired.push(
                real_features[*index]
                    .iter()
                    .zip(&features)
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>()
                    / features.len() as f64,
            );
            generated_features.push(features);
        }
        metrics_s += tick.elapsed().as_secs_f64();
        on_windows(chunk.len() as u64);
    }
    let tick = Instant::now();
    let fgd = if generated_features.len() >= 2 {
        Some(fgd::frechet_distance(&generated_features, real_features)?)
    } else {
        None
    };
    metrics_s += tick.elapsed().as_secs_f64();
    Ok(RunMetrics {
        seed,
        fgd,
        feature_l1: mean(paired.iter().map(|&v| Some(v))),
        wrist_error_cm: mean(wrist_errors.iter().map(|&v| Some(v))),
        bc: mean(scores.iter().map(|s| s.bc)),
        jerk_cm_s3: mean(scores.iter().map(|s| s.jerk)),
        violation_cm: mean(scores.iter().map(|s| Some(s.violation))),
        windows: prepared.len(),
        diverged_windows: diverged,
        generation_s,
        metrics_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_dataset::shard::reader::RowId;

    fn entry(recording: &str) -> Entry {
        Entry {
            id: RowId {
                shard: 0,
                group: 0,
                row: 0,
            },
            corpus: "beat".into(),
            recording: recording.into(),
            envelope: [0.0; 6],
        }
    }

    #[test]
    fn a_limit_spreads_the_windows_evenly() {
        let entries: Vec<Entry> = (0..10).map(|i| entry(&format!("r{i}"))).collect();
        assert_eq!(select(&entries, Some(4)), vec![0, 2, 5, 7]);
        assert_eq!(select(&entries, Some(40)).len(), 10);
        assert_eq!(select(&entries, None).len(), 10);
    }

    #[test]
    fn swapped_boxes_come_from_another_recording() {
        let entries: Vec<Entry> = ["a", "a", "a", "b", "b", "c"]
            .iter()
            .map(|r| entry(r))
            .collect();
        let chosen: Vec<usize> = (0..6).collect();
        let partners = swap_partners(&entries, &chosen, 3, BOX_STREAM).unwrap();
        for (&i, &j) in chosen.iter().zip(&partners) {
            assert_ne!(entries[i].recording, entries[j].recording, "{i} → {j}");
        }
        // Seeded: the same seed, the same partners; another seed, others.
        assert_eq!(
            swap_partners(&entries, &chosen, 3, BOX_STREAM).unwrap(),
            partners
        );
        let single: Vec<Entry> = (0..3).map(|_| entry("a")).collect();
        assert!(swap_partners(&single, &[0, 1, 2], 3, BOX_STREAM).is_none());
    }

    #[test]
    fn onsets_in_the_history_are_dropped_and_times_start_at_the_target() {
        assert_eq!(target_time(HISTORY), 0.0);
        assert!((target_time(HISTORY + 15) - 1.0).abs() < 1e-12);
        // Silence has no onsets at all.
        assert!(target_onsets(&vec![0i16; gestadapt_dataset::shard::AUDIO_SAMPLES]).is_empty());
    }
}
