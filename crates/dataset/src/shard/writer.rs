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
use std::thread::JoinHandle;

use arrow::array::{ArrayRef, Int32Array, RecordBatch, StringArray};
use arrow::datatypes::{DataType, Field, Schema, SchemaRef};
use bytes::Bytes;
use parquet::arrow::arrow_writer::{compute_leaves, ArrowColumnChunk, ArrowRowGroupWriterFactory};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::column::writer::{get_column_writer, get_typed_column_writer_mut, ColumnCloseResult};
use parquet::data_type::{DataType as ParquetType, FloatType, Int32Type};
use parquet::file::properties::{EnabledStatistics, WriterProperties, WriterPropertiesPtr};
use parquet::file::writer::{SerializedFileWriter, SerializedPageWriter, TrackedWrite};
use parquet::schema::types::ColumnDescPtr;
use parquet::schema::types::ColumnPath;
use tempfile::NamedTempFile;

use crate::checksum::HashingWriter;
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

impl Window {
    /// Why the window's arrays cannot be a shard row (their lengths), if
    /// they cannot.
    pub fn shape_error(&self) -> Option<String> {
        [
            ("motion", self.motion.len(), STORED * FEATURE_DIM),
            ("wrists", self.wrists.len(), STORED * 6),
            ("audio", self.audio.len(), AUDIO_SAMPLES),
        ]
        .into_iter()
        .find(|(_, got, want)| got != want)
        .map(|(name, got, want)| {
            format!("a window's {name} of {got} values, where a row holds {want}")
        })
    }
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

/// What every row of one recording shares.
#[derive(Clone, Debug, PartialEq)]
pub struct RowLabels {
    pub corpus: String,
    pub recording: String,
    pub speaker: String,
    pub split: String,
}

/// The label columns of `rows` (corpus, recording, speaker, split, start
/// frame), as the first fields of `schema`.
fn label_batch(schema: &SchemaRef, rows: &[(&RowLabels, Window)]) -> RecordBatch {
    let text = |f: &dyn Fn(&RowLabels) -> &str| -> ArrayRef {
        Arc::new(StringArray::from_iter_values(
            rows.iter().map(|(l, _)| f(l)),
        ))
    };
    let columns: Vec<ArrayRef> = vec![
        text(&|l| &l.corpus),
        text(&|l| &l.recording),
        text(&|l| &l.speaker),
        text(&|l| &l.split),
        Arc::new(Int32Array::from_iter_values(
            rows.iter().map(|(_, w)| w.start_frame as i32),
        )),
    ];
    RecordBatch::try_new(schema.clone(), columns).expect("columns match the label schema")
}

/// A Parquet file being written under a temporary name beside its target;
/// [`ParquetOut::finish`] renames it into place. Dropped unfinished, the
/// temporary file is removed.
///
/// Row groups are encoded apart from the file ([`RowGroupEncoder`], on any
/// thread) and appended in order: a row group's bytes depend only on its
/// rows, so the file is the same whichever threads encoded it.
pub struct ParquetOut {
    path: PathBuf,
    temp: NamedTempFile,
    writer: SerializedFileWriter<HashingWriter<File>>,
    encoder: RowGroupEncoder,
}

/// Encodes windows into row groups of one [`ParquetOut`].
///
/// The label columns go through the Arrow writer. The list columns
/// (motion, wrists, envelopes, audio) go straight to Parquet's column
/// writer with their repetition levels laid out at once: the Arrow writer
/// works those out value by value, which was a tenth of a build (measured).
pub struct RowGroupEncoder {
    path: PathBuf,
    labels: SchemaRef,
    factory: ArrowRowGroupWriterFactory,
    leaves: Vec<ColumnDescPtr>,
    props: WriterPropertiesPtr,
}

/// A column chunk encoded apart from its file.
enum Chunk {
    Arrow(ArrowColumnChunk),
    Parquet(Bytes, ColumnCloseResult),
}

/// A row group's encoded column chunks, ready to append.
pub struct EncodedRowGroup(Vec<Chunk>);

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
        let labels = Arc::new(Schema::new(schema.fields()[..LABEL_COLUMNS.len()].to_vec()));
        // The Arrow writer puts the Arrow schema in the footer; its lower
        // half writes the row groups that `RowGroupEncoder` encodes.
        let file = HashingWriter::new(file);
        let (writer, factory) = ArrowWriter::try_new(file, Arc::new(schema), Some(props))
            .and_then(ArrowWriter::into_serialized_writer)
            .map_err(|source| parquet_error(path, source))?;
        let leaves = writer.schema_descr().columns().to_vec();
        let props = writer.properties().clone();
        Ok(ParquetOut {
            path: path.to_path_buf(),
            temp,
            writer,
            encoder: RowGroupEncoder {
                path: path.to_path_buf(),
                labels,
                factory,
                leaves,
                props,
            },
        })
    }

    /// What encodes this file's row groups (shared across threads).
    pub fn encoder(&self) -> &RowGroupEncoder {
        &self.encoder
    }

    /// The index the next appended row group gets.
    pub fn next_index(&self) -> usize {
        self.writer.flushed_row_groups().len()
    }

    /// Appends a row group encoded for index [`ParquetOut::next_index`].
    pub fn append(&mut self, group: EncodedRowGroup) -> Result<(), ShardError> {
        let error = |source| parquet_error(&self.path, source);
        let mut row_group = self.writer.next_row_group().map_err(error)?;
        for chunk in group.0 {
            match chunk {
                Chunk::Arrow(chunk) => chunk.append_to_row_group(&mut row_group),
                Chunk::Parquet(bytes, close) => row_group.append_column(&bytes, close),
            }
            .map_err(error)?;
        }
        row_group.close().map_err(error)?;
        Ok(())
    }

    /// Closes the file and starts syncing it to disk on a thread of its
    /// own, so that the next shard's encoding does not wait for the disk;
    /// [`Written::persist`] renames it into place.
    pub fn finish(self) -> Result<Written, ShardError> {
        let path = self.path;
        let (file, sha256) = self
            .writer
            .into_inner()
            .map_err(|source| parquet_error(&path, source))?
            .finish();
        drop(file);
        let temp = self.temp;
        let sync = std::thread::Builder::new()
            .name("gestadapt-sync".into())
            .spawn(move || {
                let synced = temp.as_file().sync_all();
                (temp, synced)
            })
            .map_err(|source| ShardError::Io {
                path: path.clone(),
                source,
            })?;
        Ok(Written { path, sha256, sync })
    }
}

/// A finished file being synced; dropped without [`Written::persist`], its
/// temporary file is removed once the sync ends.
pub struct Written {
    path: PathBuf,
    sha256: String,
    sync: JoinHandle<(NamedTempFile, std::io::Result<()>)>,
}

impl Written {
    /// Waits for the sync and renames the file into place; returns its
    /// sha256 (hex).
    pub fn persist(self) -> Result<String, ShardError> {
        let path = self.path;
        let io = |source| ShardError::Io {
            path: path.clone(),
            source,
        };
        let (temp, synced) = self.sync.join().map_err(|_| ShardError::Invalid {
            path: path.clone(),
            message: "the thread syncing it panicked".into(),
        })?;
        synced.map_err(io)?;
        temp.persist(&path).map_err(|e| io(e.error))?;
        Ok(self.sha256)
    }
}

impl RowGroupEncoder {
    /// Encodes `rows` as row group `index`.
    pub fn encode(
        &self,
        index: usize,
        rows: &[(&RowLabels, Window)],
    ) -> Result<EncodedRowGroup, ShardError> {
        let invalid = |message: String| ShardError::Invalid {
            path: self.path.clone(),
            message,
        };
        for (k, (_, window)) in rows.iter().enumerate() {
            if let Some(message) = window.shape_error() {
                return Err(invalid(format!("row {k} of row group {index}: {message}")));
            }
        }
        let error = |source| parquet_error(&self.path, source);
        let mut chunks = Vec::with_capacity(self.leaves.len());
        let labels = label_batch(&self.labels, rows);
        // One writer per leaf; those past the labels are left unused.
        let writers = self.factory.create_column_writers(index).map_err(error)?;
        for ((field, column), mut writer) in self
            .labels
            .fields()
            .iter()
            .zip(labels.columns())
            .zip(writers)
        {
            for leaf in compute_leaves(field, column).map_err(error)? {
                writer.write(&leaf).map_err(error)?;
            }
            chunks.push(Chunk::Arrow(writer.close().map_err(error)?));
        }
        let floats = |f: &dyn Fn(&Window) -> &[f32]| -> Vec<f32> {
            rows.iter()
                .flat_map(|(_, w)| f(w).iter().copied())
                .collect()
        };
        let lists = [
            (floats(&|w| &w.motion), STORED * FEATURE_DIM),
            (floats(&|w| &w.wrists), STORED * 6),
            (floats(&|w| &w.envelope), 6),
            (floats(&|w| &w.body_envelope), 6),
        ];
        let mut leaf = LABEL_COLUMNS.len();
        for (values, size) in &lists {
            chunks.push(self.list::<FloatType>(leaf, values, *size, rows.len())?);
            leaf += 1;
        }
        // Parquet stores int16 as INT32 (annotated INT(16, signed)).
        let audio: Vec<i32> = rows
            .iter()
            .flat_map(|(_, w)| w.audio.iter().map(|&s| s as i32))
            .collect();
        chunks.push(self.list::<Int32Type>(leaf, &audio, AUDIO_SAMPLES, rows.len())?);
        Ok(EncodedRowGroup(chunks))
    }

    /// Leaf `leaf`, a fixed-size list of `size` values in each of `rows`
    /// rows (`values` holds them all), none of them null.
    fn list<T: ParquetType>(
        &self,
        leaf: usize,
        values: &[T::T],
        size: usize,
        rows: usize,
    ) -> Result<Chunk, ShardError> {
        let descr = self.leaves[leaf].clone();
        // `encode` checked every window's shape.
        debug_assert_eq!(values.len(), size * rows, "{}", descr.path());
        // Every value is present (the top definition level), and the first
        // of each row starts a new record (repetition level 0).
        let def = vec![descr.max_def_level(); values.len()];
        let mut rep = vec![descr.max_rep_level(); values.len()];
        for first in rep.iter_mut().step_by(size) {
            *first = 0;
        }
        let error = |source| parquet_error(&self.path, source);
        let mut sink = TrackedWrite::new(Vec::new());
        let mut writer = get_column_writer(
            descr,
            self.props.clone(),
            Box::new(SerializedPageWriter::new(&mut sink)),
        );
        get_typed_column_writer_mut::<T>(&mut writer)
            .write_batch(values, Some(&def), Some(&rep))
            .map_err(error)?;
        let close = writer.close().map_err(error)?;
        let bytes = sink.into_inner().map_err(error)?;
        Ok(Chunk::Parquet(Bytes::from(bytes), close))
    }
}

fn parquet_error(path: &Path, source: parquet::errors::ParquetError) -> ShardError {
    ShardError::Parquet {
        path: path.to_path_buf(),
        source,
    }
}
