//! The final pass of a build: packs the per-recording spills into shards
//! of the configured size, per split, in recording-id order. Shard k of a
//! split holds that split's windows [k·R, (k+1)·R); its row groups are cut
//! at fixed offsets and each is encoded on its own, so the bytes depend
//! only on the windows and the config — not on how recordings were
//! scheduled — and a shard's row groups are encoded in parallel. Windows
//! come from a [`WindowSource`]: the build's spills, or windows made
//! without native recordings (constructed test builds, the stats
//! benchmark).

use std::collections::HashMap;
use std::ops::Range;
use std::path::Path;

use rayon::prelude::*;

use crate::build::recording::RecordingReport;
use crate::shard::config::BuildConfig;
use crate::shard::manifest::ShardEntry;
use crate::shard::writer::Window;
use crate::shard::writer::{EncodedRowGroup, ParquetOut, RowLabels, ShardError, Written};

/// Windows [offset, offset + rows) of a recording (its report's
/// `funnel.kept` windows, in start-frame order), from any thread.
pub type WindowSource<'a> =
    &'a (dyn Fn(&RecordingReport, u64, u64) -> std::io::Result<Vec<Window>> + Sync);

/// One recording's windows, with what its rows carry.
struct Spilled<'a> {
    report: &'a RecordingReport,
    rows: u64,
    labels: RowLabels,
}

/// A run of rows of one recording.
struct Piece<'a> {
    spill: &'a Spilled<'a>,
    offset: u64,
    rows: u64,
}

/// The pieces of `spills` (concatenated) covering rows [start, end).
fn pieces<'a>(spills: &'a [Spilled<'a>], start: u64, end: u64) -> Vec<Piece<'a>> {
    let mut out = Vec::new();
    let mut at = 0u64;
    for spill in spills {
        let (from, to) = (at.max(start), (at + spill.rows).min(end));
        if from < to {
            out.push(Piece {
                spill,
                offset: from - at,
                rows: to - from,
            });
        }
        at += spill.rows;
        if at >= end {
            break;
        }
    }
    out
}

/// Writes `dir/<split>/shard-NNNNN.parquet` from the windows of `reports`
/// (in order) and returns the shards; stale shards of an earlier build are
/// removed.
pub fn pack(
    dir: &Path,
    split: &str,
    reports: &[&RecordingReport],
    windows: WindowSource,
    config: &BuildConfig,
) -> Result<Vec<ShardEntry>, ShardError> {
    let spills: Vec<Spilled> = reports
        .iter()
        .map(|&report| Spilled {
            report,
            rows: report.funnel.kept,
            labels: report.labels(),
        })
        .collect();
    let split_dir = dir.join(split);
    std::fs::create_dir_all(&split_dir).map_err(|source| ShardError::Io {
        path: split_dir.clone(),
        source,
    })?;
    let total: u64 = spills.iter().map(|s| s.rows).sum();
    let per_shard = config.shard_rows() as u64;
    let count = total.div_ceil(per_shard);
    let names: Vec<String> = (0..count)
        .map(|k| format!("shard-{k:05}.parquet"))
        .collect();
    remove_stale(&split_dir, &names)?;
    // One shard after another; the row groups of each are encoded in
    // parallel, and each shard is synced while the next is encoded.
    let mut shards = Vec::with_capacity(count as usize);
    let mut land = |(entry, written): (ShardEntry, Written)| -> Result<(), ShardError> {
        let sha256 = written.persist()?;
        shards.push(ShardEntry { sha256, ..entry });
        Ok(())
    };
    let mut syncing = None;
    for k in 0..count {
        let (start, end) = (k * per_shard, ((k + 1) * per_shard).min(total));
        let name = &names[k as usize];
        let path = split_dir.join(name);
        let written = write_shard(&path, split, k, &spills, start..end, windows, config)?;
        let entry = ShardEntry {
            path: format!("{split}/{name}"),
            rows: end - start,
            sha256: String::new(),
        };
        if let Some(previous) = syncing.replace((entry, written)) {
            land(previous)?;
        }
    }
    if let Some(last) = syncing {
        land(last)?;
    }
    Ok(shards)
}

/// Removes `shard-*.parquet` files that are not in `keep`.
fn remove_stale(dir: &Path, keep: &[String]) -> Result<(), ShardError> {
    let io = |source| ShardError::Io {
        path: dir.to_path_buf(),
        source,
    };
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name().to_string_lossy().to_string();
        if name.starts_with("shard-") && name.ends_with(".parquet") && !keep.contains(&name) {
            std::fs::remove_file(entry.path()).map_err(io)?;
        }
    }
    Ok(())
}

/// Writes the shard of rows `rows` (of `spills` concatenated): its row
/// groups are read and encoded a wave at a time, one per thread, and
/// appended in order, so memory holds one wave.
fn write_shard(
    path: &Path,
    split: &str,
    index: u64,
    spills: &[Spilled],
    rows: Range<u64>,
    windows: WindowSource,
    config: &BuildConfig,
) -> Result<Written, ShardError> {
    let metadata = HashMap::from([
        ("split".to_string(), split.to_string()),
        ("shard".to_string(), index.to_string()),
        (
            "gestadapt.version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("build_config_sha256".to_string(), config.sha256()),
    ]);
    let mut out = ParquetOut::create(path, metadata, config.zstd_level)?;
    let groups: Vec<Range<u64>> = rows
        .clone()
        .step_by(config.row_group_rows)
        .map(|from| from..(from + config.row_group_rows as u64).min(rows.end))
        .collect();
    for wave in groups.chunks(rayon::current_num_threads()) {
        let first = out.next_index();
        let encoder = out.encoder();
        let encoded: Vec<Result<EncodedRowGroup, ShardError>> = wave
            .par_iter()
            .enumerate()
            .map(|(k, group)| {
                let rows = read_rows(path, &pieces(spills, group.start, group.end), windows)?;
                encoder.encode(first + k, &rows)
            })
            .collect();
        for group in encoded {
            out.append(group?)?;
        }
    }
    out.finish()
}

/// The windows of `pieces`, with their labels; a failed read names the
/// shard being written and the recording.
fn read_rows<'a>(
    path: &Path,
    pieces: &[Piece<'a>],
    windows: WindowSource,
) -> Result<Vec<(&'a RowLabels, Window)>, ShardError> {
    let mut rows = Vec::new();
    for piece in pieces {
        let id = &piece.spill.report.id;
        let invalid = |message: String| ShardError::Invalid {
            path: path.to_path_buf(),
            message: format!("the windows of {id}: {message}"),
        };
        let (at, take) = (piece.offset, piece.rows);
        let read = windows(piece.spill.report, at, take).map_err(|e| invalid(e.to_string()))?;
        if read.len() as u64 != take {
            let got = read.len();
            return Err(invalid(format!("asked for {take} from {at}, got {got}")));
        }
        rows.extend(read.into_iter().map(|w| (&piece.spill.labels, w)));
    }
    Ok(rows)
}
