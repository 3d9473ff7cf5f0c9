//! Writes a retargeted trajectory: `trajectory.parquet` and
//! `trajectory.csv` (a `time_s` column, then one column per joint in
//! radians, or metres for a prismatic joint, named as in the URDF) and
//! `summary.json`, each through a temporary file and a rename.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, RecordBatch};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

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
}

/// The files written into the output directory.
pub const FILES: [&str; 3] = ["trajectory.parquet", "trajectory.csv", "summary.json"];

/// Writes the three files into `dir` (created if needed).
pub fn write(dir: &Path, result: &Retargeted) -> Result<(), OutputError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| OutputError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    write_parquet(&dir.join(FILES[0]), result)?;
    write_csv(&dir.join(FILES[1]), result)?;
    let summary = dir.join(FILES[2]);
    let mut json = serde_json::to_vec_pretty(&result.summary).expect("the summary serialises");
    json.push(b'\n');
    crate::atomic::write(&summary, &json).map_err(io(&summary))?;
    Ok(())
}

fn write_parquet(path: &Path, result: &Retargeted) -> Result<(), OutputError> {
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
    let temp = crate::atomic::temp_beside(path).map_err(io)?;
    let file: File = temp.as_file().try_clone().map_err(io)?;
    let mut writer = ArrowWriter::try_new(file, schema, Some(props)).map_err(pq)?;
    writer.write(&batch).map_err(pq)?;
    writer.close().map_err(pq)?;
    temp.as_file().sync_all().map_err(io)?;
    temp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}

fn write_csv(path: &Path, result: &Retargeted) -> Result<(), OutputError> {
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
    let temp = crate::atomic::temp_beside(path).map_err(io)?;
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
    temp.persist(path).map_err(|e| io(e.error))?;
    Ok(())
}
