//! The shard files against `build.json`: every listed shard present, with
//! its checksum and row count (from the Parquet footer), and no unlisted
//! shard files beside them.

use std::collections::BTreeSet;
use std::fs::File;
use std::path::Path;

use parquet::file::reader::{FileReader, SerializedFileReader};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use gestadapt_dataset::checksum::file_sha256;
use gestadapt_dataset::shard::manifest::ShardEntry;

/// Something wrong with one shard file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardProblem {
    /// Relative to the build directory.
    pub path: String,
    pub problem: String,
}

/// Checks each listed shard under `dir` (in parallel) and looks for
/// unlisted ones; `progress` is called once per listed shard. Returns the
/// problems, and for each listed shard its rows when its content can be
/// trusted (present, readable, checksum as listed) or `None` when the
/// analysis must leave it out.
pub fn check_shards(
    dir: &Path,
    listed: &[ShardEntry],
    progress: &(dyn Fn() + Sync),
) -> (Vec<ShardProblem>, Vec<Option<u64>>) {
    let results: Vec<(Option<u64>, Option<String>)> = listed
        .par_iter()
        .with_max_len(1)
        .map(|entry| {
            let checked = check_one(dir, entry);
            progress();
            checked
        })
        .collect();
    let usable = results.iter().map(|(rows, _)| *rows).collect();
    let mut problems: Vec<ShardProblem> = listed
        .iter()
        .zip(results)
        .filter_map(|(entry, (_, problem))| {
            problem.map(|problem| ShardProblem {
                path: entry.path.clone(),
                problem,
            })
        })
        .collect();
    let names: BTreeSet<&str> = listed.iter().map(|e| e.path.as_str()).collect();
    for side in ["train", "test"] {
        let Ok(entries) = std::fs::read_dir(dir.join(side)) else {
            continue;
        };
        let mut unlisted: Vec<String> = entries
            .flatten()
            .map(|e| format!("{side}/{}", e.file_name().to_string_lossy()))
            .filter(|name| name.ends_with(".parquet") && !names.contains(name.as_str()))
            .collect();
        unlisted.sort();
        problems.extend(unlisted.into_iter().map(|path| ShardProblem {
            path,
            problem: "not listed in build.json".into(),
        }));
    }
    (problems, usable)
}

/// One shard's rows if its content can be used, and what is wrong with it.
fn check_one(dir: &Path, entry: &ShardEntry) -> (Option<u64>, Option<String>) {
    let path = dir.join(&entry.path);
    if !path.is_file() {
        return (None, Some("missing (listed in build.json)".into()));
    }
    let rows = File::open(&path)
        .map_err(|e| e.to_string())
        .and_then(|f| SerializedFileReader::new(f).map_err(|e| e.to_string()))
        .map(|r| r.metadata().file_metadata().num_rows() as u64);
    let rows = match rows {
        Ok(rows) => rows,
        Err(e) => return (None, Some(format!("unreadable, left out: {e}"))),
    };
    let mut wrong = Vec::new();
    if rows != entry.rows {
        wrong.push(format!("{rows} rows, build.json says {}", entry.rows));
    }
    let mut usable = Some(rows);
    match file_sha256(&path) {
        Ok(sha) if sha != entry.sha256 => {
            wrong.push(format!(
                "sha256 {}…, build.json says {}… (left out of the analysis)",
                &sha[..12],
                entry.sha256.get(..12).unwrap_or(&entry.sha256)
            ));
            usable = None;
        }
        Ok(_) => {}
        Err(e) => {
            wrong.push(format!("cannot be read for its checksum, left out: {e}"));
            usable = None;
        }
    }
    (usable, (!wrong.is_empty()).then(|| wrong.join("; ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_and_an_unlisted_shard_are_named() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(dir.path().join("train")).unwrap();
        std::fs::write(dir.path().join("train/shard-00009.parquet"), b"x").unwrap();
        let listed = [ShardEntry {
            path: "test/shard-00000.parquet".into(),
            rows: 3,
            sha256: "00".into(),
        }];
        let (problems, readable) = check_shards(dir.path(), &listed, &|| {});
        assert_eq!(readable, [None]);
        assert_eq!(
            problems,
            [
                ShardProblem {
                    path: "test/shard-00000.parquet".into(),
                    problem: "missing (listed in build.json)".into()
                },
                ShardProblem {
                    path: "train/shard-00009.parquet".into(),
                    problem: "not listed in build.json".into()
                }
            ]
        );
    }
}
