//! Streaming training windows out of a build's train shards: row groups in
//! a fresh seeded order every epoch, through a shuffle buffer that mixes
//! windows across row groups and shards, optionally only some corpora
//! (single-corpus experts). Its position — epoch, cursor and which rows sit
//! in the buffer — is small and serialisable, so a resumed run reads the
//! same windows in the same order as one that never stopped.

use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{
    Array, FixedSizeListArray, Float32Array, Int16Array, Int32Array, RecordBatch, StringArray,
};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ProjectionMask;
use serde::{Deserialize, Serialize};

use crate::features::FEATURE_DIM;
use crate::parquet_file::ParquetFileError;
use crate::rng::Rng;
use crate::shard::manifest::BuildJson;
use crate::shard::{column, AUDIO_SAMPLES, STORED};

/// Why the training windows cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ReaderError {
    #[error("{}: not a build directory (no readable build.json): {message}", dir.display())]
    NotABuild { dir: PathBuf, message: String },
    #[error("{}: no train windows{}", dir.display(), corpus_note(corpora))]
    Empty { dir: PathBuf, corpora: Vec<String> },
    #[error(transparent)]
    File(#[from] ParquetFileError),
}

fn corpus_note(corpora: &[String]) -> String {
    if corpora.is_empty() {
        String::new()
    } else {
        format!(" of corpus {}", corpora.join(", "))
    }
}

/// A window's place: shard (in build.json order), row group, row in group.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub struct RowId {
    pub shard: u32,
    pub group: u32,
    pub row: u32,
}

/// One training window as the shard stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    pub id: RowId,
    /// 34 × 123, frame-major.
    pub motion: Vec<f32>,
    pub audio: Vec<i16>,
    pub envelope: [f32; 6],
}

/// Where the reader is: enough to rebuild its state exactly.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Position {
    pub epoch: u64,
    /// Row groups of this epoch's order already poured into the buffer.
    pub cursor: usize,
    /// The buffer's rows, in buffer order.
    pub buffered: Vec<RowId>,
    /// Draws which buffered window comes out next.
    pub rng: Rng,
}

/// A row group with the rows the corpus filter keeps.
struct Unit {
    shard: usize,
    group: usize,
    rows: Vec<u32>,
}

/// The train windows of one build.
pub struct Reader {
    dir: PathBuf,
    paths: Vec<PathBuf>,
    units: Vec<Unit>,
    windows: u64,
    capacity: usize,
    seed: u64,
    order: Vec<usize>,
    position: Position,
    buffer: Vec<Window>,
}

const COLUMNS: [&str; 3] = [column::MOTION, column::AUDIO, column::ENVELOPE];

impl Reader {
    /// The train shards listed in `dir/build.json`, keeping only windows of
    /// `corpora` (all when empty), with a buffer of `capacity` windows.
    pub fn open(
        dir: &Path,
        corpora: &[String],
        capacity: usize,
        seed: u64,
    ) -> Result<Reader, ReaderError> {
        let build = BuildJson::read(dir).map_err(|e| ReaderError::NotABuild {
            dir: dir.to_path_buf(),
            message: e.to_string(),
        })?;
        let paths: Vec<PathBuf> = build
            .shards
            .iter()
            .filter(|s| s.path.starts_with("train/"))
            .map(|s| dir.join(&s.path))
            .collect();
        let mut units = Vec::new();
        for (shard, path) in paths.iter().enumerate() {
            let labels = if corpora.is_empty() {
                None
            } else {
                Some(read_corpus_column(path)?)
            };
            let groups = row_group_sizes(path)?;
            let mut start = 0usize;
            for (group, rows) in groups.into_iter().enumerate() {
                let kept: Vec<u32> = (0..rows as u32)
                    .filter(|&r| match &labels {
                        None => true,
                        Some(l) => corpora.iter().any(|c| *c == l[start + r as usize]),
                    })
                    .collect();
                start += rows;
                if !kept.is_empty() {
                    units.push(Unit {
                        shard,
                        group,
                        rows: kept,
                    });
                }
            }
        }
        let windows = units.iter().map(|u| u.rows.len() as u64).sum();
        if windows == 0 {
            return Err(ReaderError::Empty {
                dir: dir.to_path_buf(),
                corpora: corpora.to_vec(),
            });
        }
        let mut reader = Reader {
            dir: dir.to_path_buf(),
            paths,
            units,
            windows,
            capacity,
            seed,
            order: Vec::new(),
            position: Position {
                epoch: 0,
                cursor: 0,
                buffered: Vec::new(),
                rng: Rng::new(seed).fork(1),
            },
            buffer: Vec::new(),
        };
        reader.order = reader.epoch_order(0);
        Ok(reader)
    }

    /// Only `n` of the windows the filter keeps, spread evenly over them in
    /// file order (window ⌊i·total/n⌋ for i < n, the ones `eval --windows n`
    /// picks from the same split): a run that overfits a handful of windows
    /// checks the pipeline end to end.
    pub fn spread_windows(mut self, n: u64) -> Reader {
        let total = self.windows;
        if n < total {
            let kept: std::collections::BTreeSet<u64> = (0..n).map(|i| i * total / n).collect();
            let mut index = 0u64;
            self.units.retain_mut(|unit| {
                unit.rows.retain(|_| {
                    index += 1;
                    kept.contains(&(index - 1))
                });
                !unit.rows.is_empty()
            });
            self.windows = n;
            self.order = self.epoch_order(0);
        }
        self
    }

    /// Train windows the filter keeps.
    pub fn windows(&self) -> u64 {
        self.windows
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The row groups' order in `epoch`: a permutation seeded by the run's
    /// seed and the epoch, so it needs no storing.
    fn epoch_order(&self, epoch: u64) -> Vec<usize> {
        Rng::new(self.seed)
            .fork(1000 + epoch)
            .permutation(self.units.len())
    }

    /// The next window: the buffer is topped up to its capacity (row group
    /// by row group, into later epochs when one ends), then a uniformly
    /// drawn window leaves it.
    pub fn next_window(&mut self) -> Result<Window, ReaderError> {
        while self.buffer.len() < self.capacity {
            if self.position.cursor == self.order.len() {
                self.position.epoch += 1;
                self.position.cursor = 0;
                self.order = self.epoch_order(self.position.epoch);
            }
            let unit = &self.units[self.order[self.position.cursor]];
            let windows = read_rows(&self.paths[unit.shard], unit.shard, unit.group, &unit.rows)?;
            self.position.cursor += 1;
            self.buffer.extend(windows);
        }
        let i = self.position.rng.below(self.buffer.len() as u64) as usize;
        Ok(self.buffer.swap_remove(i))
    }

    pub fn position(&self) -> Position {
        Position {
            buffered: self.buffer.iter().map(|w| w.id).collect(),
            ..self.position.clone()
        }
    }

    /// Puts the reader where `position` says, re-reading the buffered rows.
    pub fn restore(&mut self, position: &Position) -> Result<(), ReaderError> {
        let mut wanted: Vec<RowId> = position.buffered.clone();
        wanted.sort_unstable();
        wanted.dedup();
        let mut found = std::collections::HashMap::new();
        for ids in wanted.chunk_by(|a, b| (a.shard, a.group) == (b.shard, b.group)) {
            let (shard, group) = (ids[0].shard as usize, ids[0].group as usize);
            let path = self.paths.get(shard).ok_or_else(|| {
                invalid(
                    &self.dir,
                    "the checkpoint's reader names a shard the build does not have",
                )
            })?;
            let rows: Vec<u32> = ids.iter().map(|id| id.row).collect();
            for w in read_rows(path, shard, group, &rows)? {
                found.insert(w.id, w);
            }
        }
        self.buffer = position
            .buffered
            .iter()
            .map(|id| found.get(id).cloned())
            .collect::<Option<_>>()
            .ok_or_else(|| {
                invalid(
                    &self.dir,
                    "the checkpoint's buffered rows are not in the shards",
                )
            })?;
        self.position = Position {
            buffered: Vec::new(),
            ..position.clone()
        };
        self.order = self.epoch_order(position.epoch);
        Ok(())
    }

    /// The motion of about `limit` windows spread over the whole train set
    /// (every k-th window in file order), for the normalisation; only the
    /// motion column is read.
    pub fn stats_sample(&self, limit: usize) -> Result<Vec<Vec<f32>>, ReaderError> {
        let stride = (self.windows as usize).div_ceil(limit.max(1)).max(1);
        let mut out = Vec::new();
        let mut next = 0usize;
        let mut seen = 0usize;
        for unit in &self.units {
            let rows: Vec<u32> = unit
                .rows
                .iter()
                .enumerate()
                .filter(|(i, _)| (seen + i).is_multiple_of(stride))
                .map(|(_, &r)| r)
                .collect();
            seen += unit.rows.len();
            if rows.is_empty() || next >= limit {
                continue;
            }
            let motion = read_motion(&self.paths[unit.shard], unit.group, &rows)?;
            next += motion.len();
            out.extend(motion);
        }
        Ok(out)
    }
}

/// One window of a split, located and labelled (its motion and audio are
/// read later, a few row groups at a time, by [`Split::read`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Entry {
    pub id: RowId,
    pub corpus: String,
    pub recording: String,
    pub envelope: [f32; 6],
}

/// Every window of one split of a build (`val`, `test`), in file order:
/// evaluation reads it whole rather than shuffled.
pub struct Split {
    paths: Vec<PathBuf>,
    pub entries: Vec<Entry>,
}

impl Split {
    /// The shards of `split` listed in `dir/build.json`, indexed by their
    /// corpus, recording and envelope columns.
    pub fn open(dir: &Path, split: &str) -> Result<Split, ReaderError> {
        let build = BuildJson::read(dir).map_err(|e| ReaderError::NotABuild {
            dir: dir.to_path_buf(),
            message: e.to_string(),
        })?;
        let prefix = format!("{split}/");
        let paths: Vec<PathBuf> = build
            .shards
            .iter()
            .filter(|s| s.path.starts_with(&prefix))
            .map(|s| dir.join(&s.path))
            .collect();
        let mut entries = Vec::new();
        for (shard, path) in paths.iter().enumerate() {
            for (group, rows) in row_group_sizes(path)?.into_iter().enumerate() {
                let rows: Vec<u32> = (0..rows as u32).collect();
                let labels = [column::CORPUS, column::RECORDING, column::ENVELOPE];
                for_rows(path, group, &labels, &rows, |batch, i, row| {
                    let text = |name: &str| -> Result<String, ReaderError> {
                        Ok(strings(path, batch, name)?.value(i).to_string())
                    };
                    let envelope = list_values::<Float32Array>(path, batch, column::ENVELOPE, 6)?;
                    let mut env = [0f32; 6];
                    env.copy_from_slice(&envelope.values()[6 * i..6 * i + 6]);
                    entries.push(Entry {
                        id: RowId {
                            shard: shard as u32,
                            group: group as u32,
                            row,
                        },
                        corpus: text(column::CORPUS)?,
                        recording: text(column::RECORDING)?,
                        envelope: env,
                    });
                    Ok(())
                })?;
            }
        }
        Ok(Split { paths, entries })
    }

    /// The windows at `ids`, in the order given.
    pub fn read(&self, ids: &[RowId]) -> Result<Vec<Window>, ReaderError> {
        let mut sorted = ids.to_vec();
        sorted.sort_unstable();
        sorted.dedup();
        let mut found = std::collections::HashMap::new();
        for group in sorted.chunk_by(|a, b| (a.shard, a.group) == (b.shard, b.group)) {
            let shard = group[0].shard as usize;
            let path = &self.paths[shard];
            let rows: Vec<u32> = group.iter().map(|id| id.row).collect();
            for w in read_rows(path, shard, group[0].group as usize, &rows)? {
                found.insert(w.id, w);
            }
        }
        Ok(ids.iter().map(|id| found[id].clone()).collect())
    }
}

fn invalid(path: &Path, message: &str) -> ReaderError {
    ReaderError::File(ParquetFileError::Invalid {
        path: path.to_path_buf(),
        message: message.to_string(),
    })
}

fn parquet_error(path: &Path) -> impl Fn(parquet::errors::ParquetError) -> ReaderError + '_ {
    move |source| {
        ReaderError::File(ParquetFileError::Parquet {
            path: path.to_path_buf(),
            source,
        })
    }
}

fn builder(path: &Path) -> Result<ParquetRecordBatchReaderBuilder<File>, ReaderError> {
    let file = File::open(path).map_err(|source| {
        ReaderError::File(ParquetFileError::Io {
            path: path.to_path_buf(),
            source,
        })
    })?;
    ParquetRecordBatchReaderBuilder::try_new(file).map_err(parquet_error(path))
}

fn row_group_sizes(path: &Path) -> Result<Vec<usize>, ReaderError> {
    let b = builder(path)?;
    Ok(b.metadata()
        .row_groups()
        .iter()
        .map(|g| g.num_rows() as usize)
        .collect())
}

/// `columns` of every row of the shard at `path`, in file order, as record
/// batches: a projected read, so the other columns are never decoded (the
/// statistics read the labels and envelopes of a whole build this way).
pub fn read_columns(path: &Path, columns: &[&str]) -> Result<Vec<RecordBatch>, ReaderError> {
    read_group(path, None, columns)
}

/// `columns` of row group `group` (all of it) as record batches.
fn read_group(
    path: &Path,
    group: Option<usize>,
    columns: &[&str],
) -> Result<Vec<RecordBatch>, ReaderError> {
    let b = builder(path)?;
    let roots: Vec<usize> = columns
        .iter()
        .map(|name| {
            b.schema()
                .index_of(name)
                .map_err(|_| invalid(path, &format!("not a shard: no `{name}` column")))
        })
        .collect::<Result<_, _>>()?;
    let mask = ProjectionMask::roots(b.parquet_schema(), roots);
    let b = b.with_projection(mask).with_batch_size(8192);
    let b = match group {
        Some(g) => b.with_row_groups(vec![g]),
        None => b,
    };
    b.build()
        .map_err(parquet_error(path))?
        .map(|batch| batch.map_err(|e| parquet_error(path)(e.into())))
        .collect()
}

fn read_corpus_column(path: &Path) -> Result<Vec<String>, ReaderError> {
    let mut out = Vec::new();
    for batch in read_group(path, None, &[column::CORPUS])? {
        let column = strings(path, &batch, column::CORPUS)?;
        out.extend(column.iter().map(|v| v.unwrap_or_default().to_string()));
    }
    Ok(out)
}

/// String column `name` of a batch read from `path`.
pub fn strings<'a>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a StringArray, ReaderError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<StringArray>())
        .ok_or_else(|| invalid(path, &format!("`{name}` is not a string column")))
}

/// Int32 column `name` of a batch read from `path`.
pub fn int32s<'a>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
) -> Result<&'a Int32Array, ReaderError> {
    batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<Int32Array>())
        .ok_or_else(|| invalid(path, &format!("`{name}` is not an int32 column")))
}

/// The values of a FixedSizeList column of `width` items of type `A`, of a
/// batch read from `path`.
pub fn list_values<'a, A: Array + 'static>(
    path: &Path,
    batch: &'a RecordBatch,
    name: &str,
    width: usize,
) -> Result<&'a A, ReaderError> {
    let wrong = || {
        invalid(
            path,
            &format!("`{name}` is not a list of {width} numbers of the shard type"),
        )
    };
    let list = batch
        .column_by_name(name)
        .and_then(|c| c.as_any().downcast_ref::<FixedSizeListArray>())
        .filter(|l| l.value_length() as usize == width && l.offset() == 0)
        .ok_or_else(wrong)?;
    list.values().as_any().downcast_ref::<A>().ok_or_else(wrong)
}

/// Calls `take(batch, i, row)` for each of `rows` (ascending) of row group
/// `group` of `path`, `i` being the row's index in `batch`, reading only
/// `columns`.
fn for_rows(
    path: &Path,
    group: usize,
    columns: &[&str],
    rows: &[u32],
    mut take: impl FnMut(&RecordBatch, usize, u32) -> Result<(), ReaderError>,
) -> Result<(), ReaderError> {
    let mut base = 0usize;
    let mut wanted = rows.iter().peekable();
    for batch in read_group(path, Some(group), columns)? {
        let n = batch.num_rows();
        while let Some(&&row) = wanted.peek() {
            if row as usize >= base + n {
                break;
            }
            take(&batch, row as usize - base, row)?;
            wanted.next();
        }
        base += n;
    }
    if wanted.next().is_some() {
        return Err(invalid(
            path,
            &format!("row group {group} has fewer rows than its metadata says"),
        ));
    }
    Ok(())
}

const MOTION: usize = STORED * FEATURE_DIM;

/// The windows at `rows` of row group `group` of `path` (shard `shard`).
fn read_rows(
    path: &Path,
    shard: usize,
    group: usize,
    rows: &[u32],
) -> Result<Vec<Window>, ReaderError> {
    let mut out = Vec::with_capacity(rows.len());
    for_rows(path, group, &COLUMNS, rows, |batch, i, row| {
        let motion = list_values::<Float32Array>(path, batch, column::MOTION, MOTION)?;
        let audio = list_values::<Int16Array>(path, batch, column::AUDIO, AUDIO_SAMPLES)?;
        let envelope = list_values::<Float32Array>(path, batch, column::ENVELOPE, 6)?;
        let mut env = [0f32; 6];
        env.copy_from_slice(&envelope.values()[6 * i..6 * i + 6]);
        out.push(Window {
            id: RowId {
                shard: shard as u32,
                group: group as u32,
                row,
            },
            motion: motion.values()[MOTION * i..MOTION * (i + 1)].to_vec(),
            audio: audio.values()[AUDIO_SAMPLES * i..AUDIO_SAMPLES * (i + 1)].to_vec(),
            envelope: env,
        });
        Ok(())
    })?;
    Ok(out)
}

/// Only the motion of `rows` of a row group (the audio is never decoded).
fn read_motion(path: &Path, group: usize, rows: &[u32]) -> Result<Vec<Vec<f32>>, ReaderError> {
    let mut out = Vec::with_capacity(rows.len());
    for_rows(path, group, &[column::MOTION], rows, |batch, i, _| {
        let motion = list_values::<Float32Array>(path, batch, column::MOTION, MOTION)?;
        out.push(motion.values()[MOTION * i..MOTION * (i + 1)].to_vec());
        Ok(())
    })?;
    Ok(out)
}
