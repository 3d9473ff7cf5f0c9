//! Reading a build's shards for the statistics: the small per-window
//! columns through the shard reader's projected read (never motion or
//! audio), shards in parallel, and the motion column in a separate
//! streaming pass, shard by shard in bounded batches, for the integrity
//! checks and the PCA sample.

use std::collections::{BTreeSet, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{Array, FixedSizeListArray, Float32Array};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use rayon::prelude::*;

use crate::error::StatsError;
use gestadapt_dataset::features::FEATURE_DIM;
use gestadapt_dataset::shard::reader::{self, ReaderError};
use gestadapt_dataset::shard::{column, HISTORY, STORED};

/// Per-window columns of every listed shard, in build order (shards as
/// `build.json` lists them, rows in file order). Text columns are stored
/// as codes into their sorted distinct values.
#[derive(Clone, Debug, Default)]
pub struct Windows {
    /// Distinct corpus names, sorted; `corpus[i]` indexes it.
    pub corpora: Vec<String>,
    pub corpus: Vec<u16>,
    /// Distinct recording ids, sorted; `recording[i]` indexes it.
    pub recordings: Vec<String>,
    pub recording: Vec<u32>,
    /// Distinct values of the rows' `split` column; `split[i]` indexes it.
    pub splits: Vec<String>,
    pub split: Vec<u32>,
    /// Distinct split folders of the shards; `folder[i]` indexes it (the
    /// folder of the shard holding row `i`).
    pub folders: Vec<String>,
    pub folder: Vec<u32>,
    pub start_frame: Vec<i32>,
    /// 34 × (left xyz, right xyz) metres per window, window-major; empty
    /// when read with [`Projection::Envelopes`].
    pub wrists: Vec<f32>,
    /// (lx, ux, ly, uy, lz, uz), arm lengths.
    pub envelope: Vec<[f32; 6]>,
    pub body_envelope: Vec<[f32; 6]>,
}

impl Windows {
    pub fn len(&self) -> usize {
        self.corpus.len()
    }

    pub fn is_empty(&self) -> bool {
        self.corpus.is_empty()
    }

    /// How many windows each corpus (by index) has.
    pub fn per_corpus(&self) -> Vec<usize> {
        let mut counts = vec![0; self.corpora.len()];
        self.corpus.iter().for_each(|&c| counts[c as usize] += 1);
        counts
    }

    /// Each row's labels: corpus, recording, split (the row's column) and
    /// folder (the split folder of the shard holding it).
    pub fn labels(&self) -> impl Iterator<Item = [&str; 4]> + '_ {
        (0..self.len()).map(|i| {
            [
                self.corpora[self.corpus[i] as usize].as_str(),
                self.recordings[self.recording[i] as usize].as_str(),
                self.splits[self.split[i] as usize].as_str(),
                self.folders[self.folder[i] as usize].as_str(),
            ]
        })
    }

    /// Window `i`'s wrists: 34 frames × 6 values.
    pub fn wrists_of(&self, i: usize) -> &[f32] {
        &self.wrists[i * STORED * 6..(i + 1) * STORED * 6]
    }

    /// One column per envelope bound ([`ENVELOPE_NAMES`]), arm lengths, for
    /// the quantile tables.
    pub fn envelope_columns(&self) -> Vec<(&'static str, Vec<Option<f64>>)> {
        ENVELOPE_NAMES
            .iter()
            .enumerate()
            .map(|(b, &name)| {
                let bound = self.envelope.iter().map(|e| Some(f64::from(e[b])));
                (name, bound.collect())
            })
            .collect()
    }

    /// A window's name in messages: `recording@start_frame`.
    pub fn name(&self, i: usize) -> String {
        format!(
            "{}@{}",
            self.recordings[self.recording[i] as usize], self.start_frame[i]
        )
    }
}

/// The envelope bounds' names, in their stored order.
pub const ENVELOPE_NAMES: [&str; 6] = gestadapt_dataset::workspace::BOUND_NAMES;

/// Which columns beside the labels [`windows`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Projection {
    /// Envelopes (wrist and whole upper body).
    Envelopes,
    /// Envelopes and the 34 frames of wrist positions.
    EnvelopesAndWrists,
}

/// The columns of one shard, before the text columns become codes.
#[derive(Default)]
struct ShardColumns {
    corpus: Vec<String>,
    recording: Vec<String>,
    split: Vec<String>,
    start_frame: Vec<i32>,
    envelope: Vec<[f32; 6]>,
    body_envelope: Vec<[f32; 6]>,
    wrists: Vec<f32>,
}

/// Reads the label and envelope columns (and the wrists, if asked) of
/// `shards` (paths of existing files, with their split folder), one
/// projected read per shard, shards in parallel.
pub fn windows(
    shards: &[(PathBuf, String)],
    projection: Projection,
) -> Result<Windows, StatsError> {
    let read: Vec<ShardColumns> = shards
        .par_iter()
        .map(|(path, _)| shard_columns(path, projection))
        .collect::<Result<_, ReaderError>>()?;
    // The folder is a shard's, so its codes are made per shard.
    let (folders, shard_folder) = codes(shards.iter().map(|(_, f)| f.clone()).collect());
    let mut folder = Vec::new();
    let mut all = ShardColumns::default();
    for (c, &f) in read.into_iter().zip(&shard_folder) {
        folder.extend(std::iter::repeat_n(f, c.corpus.len()));
        all.corpus.extend(c.corpus);
        all.recording.extend(c.recording);
        all.split.extend(c.split);
        all.start_frame.extend(c.start_frame);
        all.envelope.extend(c.envelope);
        all.body_envelope.extend(c.body_envelope);
        all.wrists.extend(c.wrists);
    }
    let (corpora, corpus) = codes(all.corpus);
    let (recordings, recording) = codes(all.recording);
    let (splits, split) = codes(all.split);
    Ok(Windows {
        corpus: corpus.into_iter().map(|c| c as u16).collect(),
        corpora,
        recording,
        recordings,
        split,
        splits,
        folder,
        folders,
        start_frame: all.start_frame,
        wrists: all.wrists,
        envelope: all.envelope,
        body_envelope: all.body_envelope,
    })
}

/// The label, envelope and (if asked) wrist columns of one shard.
fn shard_columns(path: &Path, projection: Projection) -> Result<ShardColumns, ReaderError> {
    let mut names = vec![
        column::CORPUS,
        column::RECORDING,
        column::SPLIT,
        column::START_FRAME,
        column::ENVELOPE,
        column::BODY_ENVELOPE,
    ];
    let wrists = projection == Projection::EnvelopesAndWrists;
    if wrists {
        names.push(column::WRISTS);
    }
    let mut out = ShardColumns::default();
    for batch in reader::read_columns(path, &names)? {
        let text = |name| -> Result<Vec<String>, ReaderError> {
            let column = reader::strings(path, &batch, name)?;
            Ok(column
                .iter()
                .map(|v| v.unwrap_or_default().to_string())
                .collect())
        };
        out.corpus.extend(text(column::CORPUS)?);
        out.recording.extend(text(column::RECORDING)?);
        out.split.extend(text(column::SPLIT)?);
        let start = reader::int32s(path, &batch, column::START_FRAME)?;
        out.start_frame
            .extend(start.iter().map(|v| v.unwrap_or(-1)));
        let floats = |name, width| -> Result<&[f32], ReaderError> {
            Ok(reader::list_values::<Float32Array>(path, &batch, name, width)?.values())
        };
        out.envelope.extend(sixes(floats(column::ENVELOPE, 6)?));
        out.body_envelope
            .extend(sixes(floats(column::BODY_ENVELOPE, 6)?));
        if wrists {
            out.wrists.extend(floats(column::WRISTS, STORED * 6)?);
        }
    }
    Ok(out)
}

fn sixes(values: &[f32]) -> impl Iterator<Item = [f32; 6]> + '_ {
    values
        .chunks_exact(6)
        .map(|c| c.try_into().expect("chunks of six"))
}

/// Sorted distinct values and each value's index among them.
fn codes(values: Vec<String>) -> (Vec<String>, Vec<u32>) {
    let distinct: Vec<String> = values
        .iter()
        .collect::<BTreeSet<_>>()
        .into_iter()
        .cloned()
        .collect();
    let index: HashMap<&str, u32> = distinct
        .iter()
        .enumerate()
        .map(|(i, v)| (v.as_str(), i as u32))
        .collect();
    let codes = values.iter().map(|v| index[v.as_str()]).collect();
    (distinct, codes)
}

/// What the motion pass found in one shard.
#[derive(Clone, Debug, Default)]
pub struct MotionCheck {
    /// Windows with a non-finite feature, and the first few (row in shard).
    pub non_finite: u64,
    /// Windows with a direction whose length is off 1 by more than
    /// [`UNIT_TOLERANCE`].
    pub non_unit: u64,
    pub examples: Vec<(u64, String)>,
    /// Sampled frames (123 values each) of the rows asked for.
    pub sample: Vec<(u64, Vec<f32>)>,
}

/// How far a stored direction's length may be from 1: f32 storage of unit
/// vectors normalised in f64 keeps it within ~1e-7; 1e-3 flags real damage
/// without flagging rounding.
pub const UNIT_TOLERANCE: f32 = 1e-3;

/// Target frames of a sampled window that enter the PCA: every tenth, so
/// one window gives three nearly independent frames.
const SAMPLED_FRAMES: [usize; 3] = [HISTORY, HISTORY + 10, HISTORY + 20];

/// Reads the motion column of `path` in batches and checks every window;
/// `sample` lists the rows (in this shard) whose frames to keep.
pub fn check_motion(path: &Path, sample: &[u64]) -> Result<MotionCheck, StatsError> {
    let parquet = |source| StatsError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(|source| StatsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet)?;
    let Some(motion_at) = builder
        .schema()
        .fields()
        .iter()
        .position(|f| f.name() == "motion")
    else {
        return Err(StatsError::Shape(format!(
            "{}: no `motion` column",
            path.display()
        )));
    };
    let mask = ProjectionMask::roots(builder.parquet_schema(), [motion_at]);
    let reader = builder
        .with_projection(mask)
        .with_batch_size(128)
        .build()
        .map_err(parquet)?;
    let mut check = MotionCheck::default();
    let mut row = 0u64;
    let mut wanted = sample.iter().peekable();
    for batch in reader {
        let batch = batch.map_err(|e| parquet(e.into()))?;
        let list = batch
            .column(0)
            .as_any()
            .downcast_ref::<FixedSizeListArray>()
            .filter(|l| l.value_length() as usize == STORED * FEATURE_DIM)
            .ok_or_else(|| {
                StatsError::Shape(format!(
                    "{}: `motion` is not a list of {} f32",
                    path.display(),
                    STORED * FEATURE_DIM
                ))
            })?;
        let values = list
            .values()
            .as_any()
            .downcast_ref::<Float32Array>()
            .ok_or_else(|| StatsError::Shape(format!("{}: `motion` is not f32", path.display())))?;
        let width = STORED * FEATURE_DIM;
        for i in 0..list.len() {
            let offset = list.value_offset_at(i);
            let window = &values.values()[offset..offset + width];
            if let Some(problem) = window_problem(window) {
                match problem {
                    Problem::NonFinite => check.non_finite += 1,
                    Problem::NonUnit(_) => check.non_unit += 1,
                }
                if check.examples.len() < 5 {
                    check.examples.push((row, problem.to_string()));
                }
            }
            if wanted.next_if_eq(&&row).is_some() {
                for f in SAMPLED_FRAMES {
                    let frame = &window[f * FEATURE_DIM..(f + 1) * FEATURE_DIM];
                    check.sample.push((row, frame.to_vec()));
                }
            }
            row += 1;
        }
    }
    Ok(check)
}

enum Problem {
    NonFinite,
    /// The frame and the length found.
    NonUnit((usize, usize, f32)),
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Problem::NonFinite => write!(f, "a non-finite feature"),
            Problem::NonUnit((frame, dir, length)) => write!(
                f,
                "frame {frame}: direction {dir} (features {}-{}) has length {length}",
                3 * dir,
                3 * dir + 2
            ),
        }
    }
}

/// The first thing wrong with a window's 34 × 123 features: every value
/// finite, and every one of the 41 stored directions (7 bones, 4 palm axes,
/// 30 finger bones) of unit length.
/// One pass over the window (this runs on every window of the build); a
/// non-finite value anywhere wins over a non-unit direction before it.
fn window_problem(window: &[f32]) -> Option<Problem> {
    let mut non_unit = None;
    for (frame, features) in window.chunks_exact(FEATURE_DIM).enumerate() {
        for (dir, d) in features.chunks_exact(3).enumerate() {
            if !(d[0].is_finite() && d[1].is_finite() && d[2].is_finite()) {
                return Some(Problem::NonFinite);
            }
            let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            if non_unit.is_none() && (length - 1.0).abs() > UNIT_TOLERANCE {
                non_unit = Some(Problem::NonUnit((frame, dir, length)));
            }
        }
    }
    non_unit
}

/// [`check_motion`] over many shards in parallel; `sample[k]` lists the
/// rows to keep of shard k.
pub fn check_all(
    shards: &[PathBuf],
    sample: &[Vec<u64>],
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<MotionCheck>, StatsError> {
    shards
        .par_iter()
        .zip(sample)
        .with_max_len(1)
        .map(|(path, rows)| {
            let check = check_motion(path, rows);
            progress();
            check
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_window() -> Vec<f32> {
        (0..STORED * FEATURE_DIM)
            .map(|i| if i % 3 == 0 { 1.0 } else { 0.0 })
            .collect()
    }

    #[test]
    fn window_checks_name_what_is_wrong() {
        let mut w = unit_window();
        assert!(window_problem(&w).is_none());
        // Frame 2, direction 11 (the first finger bone, features 33-35).
        w[2 * FEATURE_DIM + 33] = 0.5;
        assert_eq!(
            window_problem(&w).unwrap().to_string(),
            "frame 2: direction 11 (features 33-35) has length 0.5"
        );
        // A NaN after the non-unit direction still makes it non-finite.
        w[30 * FEATURE_DIM + 4] = f32::NAN;
        assert!(matches!(window_problem(&w), Some(Problem::NonFinite)));
        w[7] = f32::NAN;
        assert!(matches!(window_problem(&w), Some(Problem::NonFinite)));
        let codes = codes(vec!["b".into(), "a".into(), "b".into()]);
        assert_eq!(codes, (vec!["a".into(), "b".into()], vec![1, 0, 1]));
    }
}
