//! Writes a retargeted trajectory: `trajectory.parquet` and
//! `trajectory.csv` (a `time_s` column, then one column per joint in
//! radians, or metres for a prismatic joint, named as in the URDF),
//! `summary.json`, and two figures of the wrist paths in the robot base
//! frame, front (y–z) and side (x–z), with the box drawn and the paths
//! without it beside those with it. Every file is first written in full to
//! a temporary file beside its target; only when all five are written are
//! they renamed into place, so a run that fails leaves none of its files.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, RecordBatch};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;
use tempfile::NamedTempFile;

use super::Retargeted;

/// Schema version stamped in the Parquet metadata.
pub const SCHEMA_VERSION: &str = "gestadapt.trajectory/1";

/// Why the outputs cannot be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: {source}")]
    Csv { path: PathBuf, source: csv::Error },
    #[error(transparent)]
    Plot(#[from] gestadapt_pictures::plot::PlotError),
}

/// The files written into the output directory.
pub const FILES: [&str; 5] = [
    "trajectory.parquet",
    "trajectory.csv",
    "summary.json",
    "wrists_front.png",
    "wrists_side.png",
];

/// A file written in full under a temporary name, and where it goes.
struct Staged {
    temp: NamedTempFile,
    path: PathBuf,
}

/// Writes the five files into `dir` (created if needed), all or none.
pub fn write(dir: &Path, result: &Retargeted) -> Result<(), OutputError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let mut staged = vec![
        stage_parquet(&dir.join(FILES[0]), result)?,
        stage_csv(&dir.join(FILES[1]), result)?,
    ];
    let summary = dir.join(FILES[2]);
    let mut json = serde_json::to_vec_pretty(&result.summary).expect("the summary serialises");
    json.push(b'\n');
    let mut temp = gestadapt_formats::atomic::temp_beside(&summary).map_err(io(&summary))?;
    temp.write_all(&json).map_err(io(&summary))?;
    temp.as_file().sync_all().map_err(io(&summary))?;
    staged.push(Staged {
        temp,
        path: summary,
    });
    staged.extend(stage_figures(dir, result)?);
    // Every file is whole: only renames are left. Should one fail, those
    // already renamed are removed again, so that no file of this run stays
    // beside the (other) files of an earlier one.
    let mut placed: Vec<PathBuf> = Vec::new();
    for Staged { temp, path } in staged {
        if let Err(e) = temp.persist(&path) {
            for done in &placed {
                let _ = std::fs::remove_file(done);
            }
            return Err(io(&path)(e.error));
        }
        placed.push(path);
    }
    Ok(())
}

/// The wrist paths seen from the front (y, z) and the side (x, z).
fn stage_figures(dir: &Path, result: &Retargeted) -> Result<Vec<Staged>, OutputError> {
    use gestadapt_pictures::plot::{scatter, Series};
    let robot = &result.summary.robot;
    let wrists = |run: &super::solve::Run, axis: usize, label: &str| Series {
        label: label.to_string(),
        points: run
            .ticks
            .iter()
            .flat_map(|t| t.wrists_m.iter().map(|w| [w[axis] as f32, w.z as f32]))
            .collect(),
    };
    let mut staged = Vec::new();
    for (file, axis, name, view) in [
        (FILES[3], 1, "y (m, robot's left)", "front"),
        (FILES[4], 0, "x (m, forward)", "side"),
    ] {
        let mut series = Vec::new();
        if let Some(before) = &result.before {
            series.push(wrists(before, axis, "wrists without the box"));
        }
        let label = if result.workspace.is_some() {
            "wrists with the box"
        } else {
            "wrists"
        };
        series.push(wrists(&result.run, axis, label));
        if let Some(b) = &result.workspace {
            series.push(Series {
                label: "box".into(),
                points: rectangle(
                    (b.lower_m[axis], b.lower_m.z),
                    (b.upper_m[axis], b.upper_m.z),
                ),
            });
        }
        let title = format!("{robot}: wrist paths, {view} view (base frame)");
        // The plotter writes its own temporary file and renames it onto
        // ours; ours is renamed into place with the others.
        let path = dir.join(file);
        let temp = gestadapt_formats::atomic::temp_beside_with_suffix(&path, ".png").map_err(
            |source| OutputError::Io {
                path: path.clone(),
                source,
            },
        )?;
        scatter(temp.path(), &title, name, "z (m, up)", &series)?;
        staged.push(Staged { temp, path });
    }
    Ok(staged)
}

/// Points along a rectangle's edges, dense enough to read as its outline.
fn rectangle(lower: (f64, f64), upper: (f64, f64)) -> Vec<[f32; 2]> {
    const PER_EDGE: usize = 200;
    let corners = [lower, (upper.0, lower.1), upper, (lower.0, upper.1), lower];
    corners
        .windows(2)
        .flat_map(|edge| {
            let ((x0, y0), (x1, y1)) = (edge[0], edge[1]);
            (0..PER_EDGE).map(move |i| {
                let t = i as f64 / PER_EDGE as f64;
                [(x0 + (x1 - x0) * t) as f32, (y0 + (y1 - y0) * t) as f32]
            })
        })
        .collect()
}

fn stage_parquet(path: &Path, result: &Retargeted) -> Result<Staged, OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let pq = |source| OutputError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let summary = &result.summary;
    let n = summary.joints.len();
    let mut fields = vec![Field::new("time_s", DataType::Float64, false)];
    fields.extend(
        summary
            .joints
            .iter()
            .map(|name| Field::new(name, DataType::Float64, false)),
    );
    let metadata: std::collections::HashMap<String, String> = [
        ("gestadapt.schema", SCHEMA_VERSION.to_string()),
        ("robot", summary.robot.clone()),
        ("rate_hz", summary.rate_hz.to_string()),
        ("motion", summary.motion.clone()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let schema = Arc::new(Schema::new(fields).with_metadata(metadata));
    let mut columns: Vec<ArrayRef> = vec![Arc::new(Float64Array::from(result.times_s.clone()))];
    for j in 0..n {
        let values: Vec<f64> = result.run.q.chunks(n).map(|q| q[j]).collect();
        columns.push(Arc::new(Float64Array::from(values)));
    }
    let batch = RecordBatch::try_new(schema.clone(), columns).expect("columns match the schema");
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).expect("valid level"),
        ))
        .build();
    let temp = gestadapt_formats::atomic::temp_beside(path).map_err(io)?;
    let file: File = temp.as_file().try_clone().map_err(io)?;
    let mut writer = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
    writer.write(&batch).map_err(pq)?;
    writer.close().map_err(pq)?;
    temp.as_file().sync_all().map_err(io)?;
    Ok(Staged {
        temp,
        path: path.to_path_buf(),
    })
}

fn stage_csv(path: &Path, result: &Retargeted) -> Result<Staged, OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let csv_error = |source| OutputError::Csv {
        path: path.to_path_buf(),
        source,
    };
    let summary = &result.summary;
    let n = summary.joints.len();
    let temp = gestadapt_formats::atomic::temp_beside(path).map_err(io)?;
    {
        let mut writer = csv::Writer::from_writer(temp.as_file());
        let mut header = vec!["time_s".to_string()];
        header.extend(summary.joints.iter().cloned());
        writer.write_record(&header).map_err(csv_error)?;
        for (time, q) in result.times_s.iter().zip(result.run.q.chunks(n)) {
            let mut record = vec![time.to_string()];
            record.extend(q.iter().map(f64::to_string));
            writer.write_record(&record).map_err(csv_error)?;
        }
        writer.flush().map_err(io)?;
    }
    temp.as_file().sync_all().map_err(io)?;
    Ok(Staged {
        temp,
        path: path.to_path_buf(),
    })
}
