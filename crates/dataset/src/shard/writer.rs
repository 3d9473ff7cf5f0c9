//! The shard format (`schemas/shard.json`): one Parquet row per window,
//! self-contained for training, and its atomic writer.
//!
//! Columns: `corpus`, `recording`, `speaker`, `split` (utf8), `start_frame`
//! (int32), `motion` FixedSizeList<f32, 34·123> (frame-major), `wrists`
//! FixedSizeList<f32, 34·6>, `envelope` and `body_envelope`
//! FixedSizeList<f32, 6>, `audio` FixedSizeList<i16, 36266>. Shapes, rates
//! and the schema version are in the key-value metadata.

use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{
    ArrayRef, FixedSizeListArray, Float32Array, Int16Array, Int32Array, RecordBatch, StringArray,
};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use parquet::arrow::arrow_writer::{compute_leaves, ArrowColumnChunk, ArrowRowGroupWriterFactory};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnPath;
use tempfile::NamedTempFile;

use crate::features::FEATURE_DIM;
use crate::shard::{column, AUDIO_SAMPLES, HISTORY, STORED, TARGET};

/// A kept window, as a shard row stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    /// 15 Hz index of the first history frame in the whole recording.
    pub start_frame: u32,
    /// 34 × 123 features, frame-major.
    pub motion: Vec<f32>,
    /// 34 × (left xyz, right xyz), canonical decoding, metres.
    pub wrists: Vec<f32>,
    /// Both wrists' box over the target frames: (lx, ux, ly, uy, lz, uz) in
    /// arm lengths.
    pub envelope: [f32; 6],
    /// The same for every joint of the upper body but spine3 (the origin).
    pub body_envelope: [f32; 6],
    /// 16 kHz int16, [floor(start_frame·16000/15), +36266): the build cuts
    /// only windows whose audio lies inside the recording's.
    pub audio: Vec<i16>,
}

/// Version stamped in every shard's `gestadapt.schema` key.
pub const SCHEMA_VERSION: &str = "gestadapt.shard/1";

/// A shard or spill that cannot be written or read.
pub type ShardError = crate::parquet_file::ParquetFileError;

/// The scalar columns readers filter on.
const LABEL_COLUMNS: [&str; 5] = [
    column::CORPUS,
    column::RECORDING,
    column::SPEAKER,
    column::SPLIT,
    column::START_FRAME,
];

fn list_field(name: &str, item: DataType, size: usize) -> Field {
    let item = Field::new("item", item, false);
    Field::new(
        name,
        DataType::FixedSizeList(Arc::new(item), size as i32),
        false,
    )
}

/// The Arrow schema of a shard, with its metadata.
pub fn arrow_schema() -> Schema {
    let metadata: HashMap<String, String> = [
        ("gestadapt.schema", SCHEMA_VERSION.to_string()),
        ("fps", "15".into()),
        ("history_frames", HISTORY.to_string()),
        ("target_frames", TARGET.to_string()),
        ("motion_shape", format!("[{STORED}, {FEATURE_DIM}]")),
        ("wrists_shape", format!("[{STORED}, 2, 3]")),
        ("envelope_shape", "[6]".into()),
        ("audio_rate_hz", "16000".into()),
        ("audio_shape", format!("[{AUDIO_SAMPLES}]")),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    Schema::new(vec![
        Field::new(column::CORPUS, DataType::Utf8, false),
        Field::new(column::RECORDING, DataType::Utf8, false),
        Field::new(column::SPEAKER, DataType::Utf8, false),
        Field::new(column::SPLIT, DataType::Utf8, false),
        Field::new(column::START_FRAME, DataType::Int32, false),
        list_field(column::MOTION, DataType::Float32, STORED * FEATURE_DIM),
        list_field(column::WRISTS, DataType::Float32, STORED * 6),
        list_field(column::ENVELOPE, DataType::Float32, 6),
        list_field(column::BODY_ENVELOPE, DataType::Float32, 6),
        list_field(column::AUDIO, DataType::Int16, AUDIO_SAMPLES),
    ])
    .with_metadata(metadata)
}

fn f32_list(values: Vec<f32>, size: usize) -> ArrayRef {
    let item = Arc::new(Field::new("item", DataType::Float32, false));
    Arc::new(FixedSizeListArray::new(
        item,
        size as i32,
        Arc::new(Float32Array::from(values)),
        None,
    ))
}

/// What every row of one recording shares.
#[derive(Clone, Debug, PartialEq)]
pub struct RowLabels {
    pub corpus: String,
    pub recording: String,
    pub speaker: String,
    pub split: String,
}

/// A record batch of `rows`, each a window with its recording's labels.
pub fn batch(schema: &SchemaRef, rows: &[(&RowLabels, Window)]) -> RecordBatch {
    let text = |f: &dyn Fn(&RowLabels) -> &str| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|(l, _)| f(l)),
        ))
    };
    let gather = |f: &dyn Fn(&Window) -> &[f32]| -> Vec<f32> {
        rows.iter()
            .flat_map(|(_, w)| f(w).iter().copied())
            .collect()
    };
    let audio: Vec<i16> = rows
        .iter()
        .flat_map(|(_, w)| w.audio.iter().copied())
        .collect();
    let item = Arc::new(Field::new("item", DataType::Int16, false));
    let columns: Vec<ArrayRef> = vec![
        text(&|l| &l.corpus),
        text(&|l| &l.recording),
        text(&|l| &l.speaker),
        text(&|l| &l.split),
        Arc::new(Int32Array::from_iter_values(
            rows.iter().map(|(_, w)| w.start_frame as i32),
        )),
        f32_list(gather(&|w| &w.motion), STORED * FEATURE_DIM),
        f32_list(gather(&|w| &w.wrists), STORED * 6),
        f32_list(gather(&|w| &w.envelope), 6),
        f32_list(gather(&|w| &w.body_envelope), 6),
        Arc::new(FixedSizeListArray::new(
            item,
            AUDIO_SAMPLES as i32,
            Arc::new(Int16Array::from(audio)),
            None,
        )),
    ];
    RecordBatch::try_new(schema.clone(), columns).expect("columns match the shard schema")
}

/// A Parquet file being written under a temporary name beside its target;
/// [`ParquetOut::finish`] renames it into place. Dropped unfinished, the
/// temporary file is removed.
///
/// Row groups are encoded apart from the file ([`RowGroupEncoder`], on any
/// thread) and appended in order: a row group's bytes depend only on its
/// batch, so the file is the same whichever threads encoded it.
pub struct ParquetOut {
    path: PathBuf,
    temp: NamedTempFile,
    writer: SerializedFileWriter<File>,
    encoder: RowGroupEncoder,
}

/// Encodes record batches into row groups of one [`ParquetOut`].
pub struct RowGroupEncoder {
    path: PathBuf,
    schema: SchemaRef,
    factory: ArrowRowGroupWriterFactory,
}

/// A row group's encoded column chunks, ready to append.
pub struct EncodedRowGroup(Vec<ArrowColumnChunk>);

impl ParquetOut {
    /// Starts `path` with the shard schema plus `metadata`, compressed with
    /// zstd at `level`.
    pub fn create(
        path: &Path,
        metadata: HashMap<String, String>,
        level: i32,
    ) -> Result<ParquetOut, ShardError> {
        let io = |source| ShardError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mut schema = arrow_schema();
        schema.metadata.extend(metadata);
        // The arrays are motion and audio samples: dictionary encoding and
        // min/max statistics only cost time there (18 % and 2 % of a build,
        // measured), so they are kept for the label columns alone.
        let mut props = WriterProperties::builder()
            .set_compression(Compression::ZSTD(
                ZstdLevel::try_new(level).map_err(|source| parquet_error(path, source))?,
            ))
            .set_dictionary_enabled(false)
            .set_statistics_enabled(EnabledStatistics::None)
            .set_created_by(format!("gestadapt {}", env!("CARGO_PKG_VERSION")));
        for column in LABEL_COLUMNS {
            props = props
                .set_column_dictionary_enabled(ColumnPath::from(column), true)
                .set_column_statistics_enabled(ColumnPath::from(column), EnabledStatistics::Chunk);
        }
        let props = props.build();
        let temp = gestadapt_formats::atomic::temp_beside(path).map_err(io)?;
        let file = temp.as_file().try_clone().map_err(io)?;
        let schema = Arc::new(schema);
        // The Arrow writer puts the Arrow schema in the footer; its lower
        // half writes the row groups that `RowGroupEncoder` encodes.
        let (writer, factory) = ArrowWriter::try_new(file, schema.clone(), Some(props))
            .and_then(ArrowWriter::into_serialized_writer)
            .map_err(|source| parquet_error(path, source))?;
        Ok(ParquetOut {
            path: path.to_path_buf(),
            temp,
            writer,
            encoder: RowGroupEncoder {
                path: path.to_path_buf(),
                schema,
                factory,
            },
        })
    }

    pub fn schema(&self) -> SchemaRef {
        self.encoder.schema.clone()
    }

    /// What encodes this file's row groups (shared across threads).
    pub fn encoder(&self) -> &RowGroupEncoder {
        &self.encoder
    }

    /// The index the next appended row group gets.
    pub fn next_index(&self) -> usize {
        self.writer.flushed_row_groups().len()
    }

    /// Writes `batch` as the next row group.
    pub fn write_row_group(&mut self, batch: &RecordBatch) -> Result<(), ShardError> {
        let group = self.encoder.encode(self.next_index(), batch)?;
        self.append(group)
    }

    /// Appends a row group encoded for index [`ParquetOut::next_index`].
    pub fn append(&mut self, group: EncodedRowGroup) -> Result<(), ShardError> {
        let path = &self.path;
        let mut row_group = self
            .writer
            .next_row_group()
            .map_err(|source| parquet_error(path, source))?;
        for chunk in group.0 {
            chunk
                .append_to_row_group(&mut row_group)
                .map_err(|source| parquet_error(path, source))?;
        }
        row_group
            .close()
            .map_err(|source| parquet_error(path, source))?;
        Ok(())
    }

    /// Closes the file, syncs it and renames it into place.
    pub fn finish(self) -> Result<(), ShardError> {
        let path = self.path;
        self.writer
            .close()
            .map_err(|source| parquet_error(&path, source))?;
        let io = |source| ShardError::Io {
            path: path.clone(),
            source,
        };
        self.temp.as_file().sync_all().map_err(io)?;
        self.temp.persist(&path).map_err(|e| io(e.error))?;
        Ok(())
    }
}

impl RowGroupEncoder {
    /// Encodes `batch` (of the file's schema) as row group `index`, as the
    /// Arrow writer would.
    pub fn encode(&self, index: usize, batch: &RecordBatch) -> Result<EncodedRowGroup, ShardError> {
        let error = |source| parquet_error(&self.path, source);
        let mut writers = self.factory.create_column_writers(index).map_err(error)?;
        // Every column of the shard schema is one Parquet leaf.
        if writers.len() != batch.num_columns() {
            return Err(ShardError::Invalid {
                path: self.path.clone(),
                message: format!(
                    "a batch of {} columns for {} leaves",
                    batch.num_columns(),
                    writers.len()
                ),
            });
        }
        for ((field, column), writer) in self
            .schema
            .fields()
            .iter()
            .zip(batch.columns())
            .zip(&mut writers)
        {
            for leaf in compute_leaves(field, column).map_err(error)? {
                writer.write(&leaf).map_err(error)?;
            }
        }
        let chunks = writers
            .into_iter()
            .map(|w| w.close())
            .collect::<Result<_, _>>()
            .map_err(error)?;
        Ok(EncodedRowGroup(chunks))
    }
}

fn parquet_error(path: &Path, source: parquet::errors::ParquetError) -> ShardError {
    ShardError::Parquet {
        path: path.to_path_buf(),
        source,
    }
}
