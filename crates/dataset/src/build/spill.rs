//! A recording's windows on disk between cutting and packing: fixed-size
//! little-endian records (start frame, motion, wrists, envelopes, audio, in
//! the shard's column order, then the CRC-32 of those bytes), then the
//! recording's report as JSON, its length (u64), its CRC-32 and a magic.
//! The footer is written last, so a file without it is unfinished and is
//! rebuilt; a record or report whose CRC does not match is corrupt, and
//! reading it is an error naming the spill and the record, never data
//! merged into shards.
//!
//! Spills are not compressed or Parquet-encoded: each is written once and
//! read once, and doing either cost a third of a build (measured). Nor are
//! they synced to disk: a 17 s build spent 2.0 s in `fsync`, 231 of its 237
//! calls on spills (measured). A spill that a crash left incomplete fails
//! [`records_intact`] and is rebuilt. The build removes them once its
//! shards and `build.json` are written; a part build keeps them for
//! `merge`.

use std::fs::File;
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use tempfile::NamedTempFile;

use crate::shard::writer::Window;

use crate::features::FEATURE_DIM;
use crate::shard::{AUDIO_SAMPLES, STORED, WINDOW_BYTES};

/// The last 8 bytes of a finished spill. (Version 1 had no checksums; its
/// spills read as unfinished, and are rebuilt.)
const MAGIC: &[u8; 8] = b"GASPILL2";

/// The footer's fixed tail: the report's length, its CRC-32, the magic.
const TAIL_BYTES: usize = 8 + 4 + 8;

/// A record: one window, then its CRC-32.
pub const RECORD_BYTES: usize = WINDOW_BYTES + 4;

/// A spill being written under a temporary name beside its target.
pub struct SpillWriter {
    path: PathBuf,
    temp: NamedTempFile,
    out: BufWriter<File>,
    record: Vec<u8>,
}

/// Writes `values` little-endian from byte `at` of `record` on, and moves
/// `at` past them.
fn put<T: Copy, const N: usize>(
    record: &mut [u8],
    at: &mut usize,
    values: &[T],
    bytes: impl Fn(T) -> [u8; N],
) {
    let end = *at + N * values.len();
    for (out, &v) in record[*at..end].chunks_exact_mut(N).zip(values) {
        out.copy_from_slice(&bytes(v));
    }
    *at = end;
}

impl SpillWriter {
    pub fn create(path: &Path) -> io::Result<SpillWriter> {
        let temp = gestadapt_formats::atomic::temp_beside(path)?;
        let out = BufWriter::with_capacity(1 << 20, temp.as_file().try_clone()?);
        Ok(SpillWriter {
            path: path.to_path_buf(),
            temp,
            out,
            record: vec![0; RECORD_BYTES],
        })
    }

    /// Appends one window's record.
    pub fn push(&mut self, w: &Window) -> io::Result<()> {
        if let Some(message) = w.shape_error() {
            return Err(io::Error::new(io::ErrorKind::InvalidInput, message));
        }
        let r = &mut self.record;
        let mut at = 0;
        put(r, &mut at, &[w.start_frame], u32::to_le_bytes);
        for values in [&w.motion[..], &w.wrists, &w.envelope, &w.body_envelope] {
            put(r, &mut at, values, f32::to_le_bytes);
        }
        put(r, &mut at, &w.audio, i16::to_le_bytes);
        debug_assert_eq!(at, WINDOW_BYTES);
        let crc = crc32fast::hash(&r[..WINDOW_BYTES]);
        r[WINDOW_BYTES..].copy_from_slice(&crc.to_le_bytes());
        self.out.write_all(r)
    }

    /// Writes the footer (`report`, its length, its CRC, the magic) and
    /// renames the file into place (unsynced: see the module doc).
    pub fn finish(mut self, report: &str) -> io::Result<()> {
        self.out.write_all(report.as_bytes())?;
        self.out.write_all(&(report.len() as u64).to_le_bytes())?;
        self.out
            .write_all(&crc32fast::hash(report.as_bytes()).to_le_bytes())?;
        self.out.write_all(MAGIC)?;
        self.out.flush()?;
        drop(self.out);
        self.temp.persist(&self.path).map_err(|e| e.error)?;
        Ok(())
    }
}

/// The footer text of a finished spill whose report matches its CRC;
/// `None` for anything else (an unfinished, foreign or corrupt file, which
/// the build then rebuilds).
pub fn read_footer(path: &Path) -> Option<String> {
    let mut file = File::open(path).ok()?;
    let len = file.metadata().ok()?.len();
    let tail_bytes = TAIL_BYTES as u64;
    if len < tail_bytes {
        return None;
    }
    let mut tail = [0u8; TAIL_BYTES];
    file.seek(SeekFrom::Start(len - tail_bytes)).ok()?;
    file.read_exact(&mut tail).ok()?;
    if &tail[12..] != MAGIC {
        return None;
    }
    let text_len = u64::from_le_bytes(tail[..8].try_into().ok()?);
    let crc = u32::from_le_bytes(tail[8..12].try_into().ok()?);
    let start = (len - tail_bytes).checked_sub(text_len)?;
    if start % RECORD_BYTES as u64 != 0 {
        return None;
    }
    let mut text = vec![0u8; usize::try_from(text_len).ok()?];
    file.seek(SeekFrom::Start(start)).ok()?;
    file.read_exact(&mut text).ok()?;
    if crc32fast::hash(&text) != crc {
        return None;
    }
    String::from_utf8(text).ok()
}

/// Whether the finished spill at `path` holds `rows` records, each matching
/// its CRC: what a spill must pass to be reused, since a crash can leave a
/// renamed spill whose records never reached the disk.
pub fn records_intact(path: &Path, rows: u64) -> bool {
    let Ok(file) = File::open(path) else {
        return false;
    };
    let mut file = io::BufReader::with_capacity(1 << 20, file);
    let mut record = vec![0u8; RECORD_BYTES];
    (0..rows).all(|_| {
        file.read_exact(&mut record).is_ok() && {
            let (window, crc) = record.split_at(WINDOW_BYTES);
            crc32fast::hash(window).to_le_bytes() == crc
        }
    })
}

fn take_f32s(bytes: &[u8], count: usize, at: &mut usize) -> Vec<f32> {
    let end = *at + 4 * count;
    let values = bytes[*at..end]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
        .collect();
    *at = end;
    values
}

fn six(values: Vec<f32>) -> [f32; 6] {
    values.try_into().expect("six values")
}

/// Reads `rows` windows from record `offset` on; a record whose CRC does
/// not match is an `InvalidData` error naming it.
pub fn read_windows(path: &Path, offset: u64, rows: u64) -> io::Result<Vec<Window>> {
    let mut file = File::open(path)?;
    file.seek(SeekFrom::Start(offset * RECORD_BYTES as u64))?;
    let mut bytes = vec![0u8; rows as usize * RECORD_BYTES];
    file.read_exact(&mut bytes)?;
    for (k, record) in bytes.chunks_exact(RECORD_BYTES).enumerate() {
        let (window, crc) = record.split_at(WINDOW_BYTES);
        if crc32fast::hash(window).to_le_bytes() != crc {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                format!(
                    "window record {} fails its checksum: the spill is corrupt (delete it and \
                     rebuild the recording)",
                    offset + k as u64
                ),
            ));
        }
    }
    Ok(bytes
        .chunks_exact(RECORD_BYTES)
        .map(|record| {
            let mut at = 4;
            let start_frame = u32::from_le_bytes(record[..4].try_into().expect("4 bytes"));
            let motion = take_f32s(record, STORED * FEATURE_DIM, &mut at);
            let wrists = take_f32s(record, STORED * 6, &mut at);
            let envelope = six(take_f32s(record, 6, &mut at));
            let body_envelope = six(take_f32s(record, 6, &mut at));
            let audio = record[at..at + 2 * AUDIO_SAMPLES]
                .chunks_exact(2)
                .map(|b| i16::from_le_bytes([b[0], b[1]]))
                .collect();
            Window {
                start_frame,
                motion,
                wrists,
                envelope,
                body_envelope,
                audio,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(k: u32) -> Window {
        Window {
            start_frame: k,
            motion: (0..STORED * FEATURE_DIM)
                .map(|i| i as f32 * 0.5 + k as f32)
                .collect(),
            wrists: (0..STORED * 6).map(|i| -(i as f32)).collect(),
            envelope: [1.0, 2.0, 3.0, 4.0, 5.0, k as f32],
            body_envelope: [-1.0; 6],
            audio: (0..AUDIO_SAMPLES)
                .map(|i| (i as i32 - 20_000) as i16)
                .collect(),
        }
    }

    #[test]
    fn a_window_of_the_wrong_shape_is_refused_by_the_spill_and_the_shard() {
        let dir = tempfile::tempdir().unwrap();
        let mut short = window(0);
        short.audio.pop();
        let mut out = SpillWriter::create(&dir.path().join("r.spill")).unwrap();
        let e = out.push(&short).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidInput);
        assert!(e.to_string().contains("audio of 36265 values"), "{e}");

        // A long motion beside a short one: the column's total is right,
        // but the rows are not.
        let (mut long, mut cut) = (window(1), window(2));
        long.motion.push(0.0);
        cut.motion.pop();
        let labels = crate::shard::writer::RowLabels {
            corpus: "c".into(),
            recording: "r".into(),
            speaker: "s".into(),
            split: "train".into(),
        };
        let path = dir.path().join("s.parquet");
        let shard = crate::shard::writer::ParquetOut::create(&path, Default::default(), 1).unwrap();
        let rows = [(&labels, window(0)), (&labels, long), (&labels, cut)];
        let Err(e) = shard.encoder().encode(0, &rows) else {
            panic!("a misshapen row encoded");
        };
        let e = e.to_string();
        assert!(
            e.contains("row 1 of row group 0: a window's motion of 4183"),
            "{e}"
        );
        assert!(shard.encoder().encode(0, &rows[..1]).is_ok());
    }

    #[test]
    fn windows_and_the_footer_round_trip_and_unfinished_files_are_not_spills() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.spill");
        let mut out = SpillWriter::create(&path).unwrap();
        for k in 0..5 {
            out.push(&window(k)).unwrap();
        }
        assert!(read_footer(&path).is_none(), "nothing there before finish");
        out.finish("{\"id\":\"x\"}").unwrap();
        assert_eq!(read_footer(&path).as_deref(), Some("{\"id\":\"x\"}"));
        assert!(records_intact(&path, 5));
        assert!(!records_intact(&path, 6), "a record short");
        assert_eq!(
            read_windows(&path, 1, 3).unwrap(),
            (1..4).map(window).collect::<Vec<_>>()
        );
        assert_eq!(
            std::fs::metadata(&path).unwrap().len(),
            5 * RECORD_BYTES as u64 + 10 + TAIL_BYTES as u64
        );
        let bytes = std::fs::read(&path).unwrap();

        // One flipped bit in a record's audio is an error naming the record;
        // the others still read. One in the report makes the file no spill.
        let mut corrupt = bytes.clone();
        corrupt[2 * RECORD_BYTES + WINDOW_BYTES - 7] ^= 0x10;
        std::fs::write(&path, &corrupt).unwrap();
        let e = read_windows(&path, 0, 5).unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::InvalidData);
        assert!(
            e.to_string()
                .starts_with("window record 2 fails its checksum"),
            "{e}"
        );
        assert_eq!(
            read_windows(&path, 3, 2).unwrap(),
            vec![window(3), window(4)]
        );
        assert!(!records_intact(&path, 5), "a corrupt record");
        assert!(records_intact(&path, 2), "the two records before it");
        let mut corrupt = bytes.clone();
        corrupt[5 * RECORD_BYTES + 3] ^= 0x01;
        std::fs::write(&path, &corrupt).unwrap();
        assert!(read_footer(&path).is_none(), "a corrupt report");

        // A file cut anywhere is not a finished spill.
        for cut in [0, 100, WINDOW_BYTES, bytes.len() - 1] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            assert!(read_footer(&path).is_none(), "cut at {cut}");
        }
    }
}
