//! Motion files: one recording's 15 Hz features as Parquet (`convert`,
//! `sample` and `retarget` read and write them).
//!
//! One row per frame: `frame` int32, `features` FixedSizeList<f32,123>,
//! `wrists` FixedSizeList<f32,6> (left xyz, right xyz) and `joints`
//! FixedSizeList<f32,114>, both from the canonical-length decoding of the
//! stored (f32) features, in metres. Key-value metadata carries the schema
//! version, fps, corpus, source file and, when there is one, the workspace
//! box. `schemas/motion-file.json` documents the same contract.

use std::collections::HashMap;
use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{Array, FixedSizeListArray, Float32Array, Int32Array, RecordBatch};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::WriterProperties;

use crate::features::{decode, FEATURE_DIM};
use crate::skeleton::{JOINT_COUNT, LEFT_WRIST, RIGHT_WRIST};

/// Version stamped in every motion file's `gestadapt.schema` key.
pub const SCHEMA_VERSION: &str = "gestadapt.motion/1";

/// Rows written per Parquet row group (about 15 minutes of motion).
const ROW_GROUP_ROWS: usize = 16_384;

/// A motion file's content.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionFile {
    pub fps: f64,
    pub corpus: String,
    /// The source recording's file name (no directories: outputs must not
    /// depend on where the inputs were).
    pub source_file: String,
    /// For a recording split at missing frames: (segment number, 15 Hz index
    /// of its first frame within the recording).
    pub segment: Option<(usize, usize)>,
    /// Normalised torso-centred box (lx, ux, ly, uy, lz, uz) in units of 0.69 m.
    pub workspace: Option<[f32; 6]>,
    /// For generated motion with a box per 30-frame window: the boxes, in
    /// window order (window w covers frames 30w..30w + 30).
    pub window_workspaces: Option<Vec<[f32; 6]>>,
    pub features: Vec<[f32; FEATURE_DIM]>,
}

/// A motion file that cannot be written or read.
pub type MotionFileError = crate::parquet_file::ParquetFileError;

fn list_field(name: &str, size: usize) -> Field {
    let item = Field::new("item", DataType::Float32, false);
    Field::new(
        name,
        DataType::FixedSizeList(Arc::new(item), size as i32),
        false,
    )
}

/// The Arrow schema of a motion file, without metadata.
pub fn arrow_schema() -> Schema {
    Schema::new(vec![
        Field::new("frame", DataType::Int32, false),
        list_field("features", FEATURE_DIM),
        list_field("wrists", 6),
        list_field("joints", 3 * JOINT_COUNT),
    ])
}

fn list_array(values: Vec<f32>, size: usize) -> FixedSizeListArray {
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    FixedSizeListArray::new(
        item,
        size as i32,
        Arc::new(Float32Array::from(values)),
        None,
    )
}

impl MotionFile {
    /// Canonical-length decoding of the stored features: (wrists, joints).
    pub fn decoded(&self) -> (Vec<f32>, Vec<f32>) {
        let mut wrists = Vec::with_capacity(6 * self.features.len());
        let mut joints = Vec::with_capacity(3 * JOINT_COUNT * self.features.len());
        for frame in &self.features {
            let wide: [f64; FEATURE_DIM] = frame.map(f64::from);
            let positions = decode(&wide);
            for j in [LEFT_WRIST, RIGHT_WRIST] {
                wrists.extend(positions[j].iter().map(|v| *v as f32));
            }
            joints.extend(positions.iter().flat_map(|p| p.iter().map(|v| *v as f32)));
        }
        (wrists, joints)
    }

    /// Writes the file atomically: to a temporary name beside `path`, then
    /// renamed, so a killed run never leaves a half-written file.
    pub fn write(&self, path: &Path) -> Result<(), MotionFileError> {
        let io = |source| MotionFileError::Io {
            path: path.to_path_buf(),
            source,
        };
        let pq = |source| MotionFileError::Parquet {
            path: path.to_path_buf(),
            source,
        };
        let mut metadata = HashMap::new();
        metadata.insert("gestadapt.schema".to_string(), SCHEMA_VERSION.to_string());
        metadata.insert("fps".into(), self.fps.to_string());
        metadata.insert("corpus".into(), self.corpus.clone());
        metadata.insert("source_file".into(), self.source_file.clone());
        if let Some((segment, first_frame)) = self.segment {
            metadata.insert("segment".into(), segment.to_string());
            metadata.insert("first_frame".into(), first_frame.to_string());
        }
        let box_text = |b: &[f32; 6]| b.map(|v| v.to_string()).join(",");
        if let Some(b) = &self.workspace {
            metadata.insert("workspace".into(), box_text(b));
        }
        if let Some(boxes) = &self.window_workspaces {
            let text: Vec<String> = boxes.iter().map(box_text).collect();
            metadata.insert("window_workspaces".into(), text.join(";"));
        }
        let schema = Arc::new(arrow_schema().with_metadata(metadata));
        let (wrists, joints) = self.decoded();
        let frames = Int32Array::from_iter_values(0..self.features.len() as i32);
        let features: Vec<f32> = self.features.iter().flatten().copied().collect();
        let batch = RecordBatch::try_new(
            schema.clone(),
            vec![
                Arc::new(frames),
                Arc::new(list_array(features, FEATURE_DIM)),
                Arc::new(list_array(wrists, 6)),
                Arc::new(list_array(joints, 3 * JOINT_COUNT)),
            ],
        )
        .map_err(|e| pq(e.into()))?;
        let props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(3).expect("3 is a valid zstd level"),
            ))
            .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
            .set_created_by(format!("gestadapt {}", env!("CARGO_PKG_VERSION")))
            .build();
        let temp = gestadapt_formats::atomic::temp_beside(path).map_err(io)?;
        let mut writer =
            ArrowWriter::try_new(temp.as_file().try_clone().map_err(io)?, schema, Some(props))
                .map_err(pq)?;
        writer.write(&batch).map_err(pq)?;
        writer.close().map_err(pq)?;
        temp.as_file().sync_all().map_err(io)?;
        temp.persist(path).map_err(|e| io(e.error))?;
        Ok(())
    }

    /// Reads a motion file written by [`MotionFile::write`].
    pub fn read(path: &Path) -> Result<MotionFile, MotionFileError> {
        let invalid = |message: String| MotionFileError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let pq = |source| MotionFileError::Parquet {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(|source| MotionFileError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let builder = ParquetRecordBatchReaderBuilder::try_new(file).map_err(pq)?;
        let metadata = builder.schema().metadata().clone();
        let version = metadata
            .get("gestadapt.schema")
            .cloned()
            .unwrap_or_default();
        if version != SCHEMA_VERSION {
            return Err(invalid(format!(
                "schema `{version}`, expected `{SCHEMA_VERSION}` (not a gestadapt motion file?)"
            )));
        }
        let get = |key: &str| {
            metadata
                .get(key)
                .cloned()
                .ok_or_else(|| invalid(format!("no `{key}` metadata")))
        };
        let fps: f64 = get("fps")?
            .parse()
            .map_err(|_| invalid("bad `fps` metadata".into()))?;
        let parse_box = |text: &str| -> Result<[f32; 6], MotionFileError> {
            let values: Vec<f32> = text
                .split(',')
                .map(|v| v.parse())
                .collect::<Result<_, _>>()
                .map_err(|_| invalid(format!("bad workspace metadata `{text}`")))?;
            values
                .try_into()
                .map_err(|_| invalid(format!("a workspace needs 6 values, found `{text}`")))
        };
        let workspace = metadata
            .get("workspace")
            .map(|text| parse_box(text))
            .transpose()?;
        let window_workspaces = metadata
            .get("window_workspaces")
            .map(|text| {
                text.split(';')
                    .map(parse_box)
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()?;
        let number = |key: &str| -> Result<Option<usize>, MotionFileError> {
            metadata
                .get(key)
                .map(|v| {
                    v.parse()
                        .map_err(|_| invalid(format!("bad `{key}` metadata `{v}`")))
                })
                .transpose()
        };
        let segment = number("segment")?.zip(number("first_frame")?);
        let mut features = Vec::new();
        for batch in builder.build().map_err(pq)? {
            let batch = batch.map_err(|e| pq(e.into()))?;
            let column = batch
                .column_by_name("features")
                .and_then(|c| c.as_any().downcast_ref::<FixedSizeListArray>())
                .filter(|c| c.value_length() == FEATURE_DIM as i32)
                .ok_or_else(|| invalid("no `features` FixedSizeList<f32,123> column".into()))?;
            let values = column
                .values()
                .as_any()
                .downcast_ref::<Float32Array>()
                .ok_or_else(|| invalid("`features` items are not f32".into()))?;
            for row in values.values().chunks_exact(FEATURE_DIM) {
                features.push(
                    row.try_into()
                        .expect("chunks_exact yields FEATURE_DIM items"),
                );
            }
        }
        Ok(MotionFile {
            fps,
            corpus: get("corpus")?,
            source_file: get("source_file")?,
            segment,
            workspace,
            window_workspaces,
            features,
        })
    }
}
