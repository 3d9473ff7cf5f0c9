//! numpy's `.npy` arrays and `.npz` archives (a zip of `.npy` files, as
//! `np.savez` and `np.savez_compressed` write them): reading into and writing
//! from [`Array`].
//!
//! This module owns the `.npy` codec (magic, version, the header dict and
//! its `descr` string, data length) and the zip container; the element types,
//! byte swapping and Fortran-to-C reordering are `crate::array`'s
//! ([`ElementType`], [`Array::from_raw`]), shared with the pickle reader.
//! Supported dtypes are those of [`ArrayData`]: `f2` (widened to f32), `f4`,
//! `f8`, `i1`–`i8`, `u1`–`u8`, `b1`, `S<n>` byte strings and `U<n>` unicode
//! strings (BEAT2's `model` and `gender` are `<U9` and `<U7` scalars), little-
//! or big-endian; Fortran-ordered data is reordered to C order on the way in.
//! Object (`|O`, pickled), complex, datetime and structured dtypes are
//! rejected by name, when that entry is read.
//!
//! Reading is lazy per entry ([`NpzReader::read`]): a caller that needs three
//! keys of the SMPL-X model file never decodes its 120 MB `posedirs`, and an
//! entry nobody asks for (an object array, an unknown dtype) never stops a
//! load. [`NpzReader::header`] reads an entry's dtype and shape alone. Writing
//! streams one entry at a time into a temporary file beside the target, which
//! [`NpzWriter::finish`] renames into place, so a killed writer leaves no
//! half-written archive.
//!
//! Format reference: numpy `lib/format.py` (NEP 1): magic `\x93NUMPY`,
//! version byte pair, header length (u16 in 1.0, u32 in 2.0 and 3.0), a
//! Python dict literal `{'descr': '<f8', 'fortran_order': False, 'shape':
//! (3, 4), }` padded with spaces and a newline to a multiple of 64 bytes,
//! then the raw data.

use std::collections::HashSet;
use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use zip::result::ZipError;
use zip::write::SimpleFileOptions;
use zip::{CompressionMethod, DateTime, ZipArchive, ZipWriter};

use crate::array::{Array, ArrayData, ElementType, RawArrayError};
use crate::limits::limits;

const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// numpy aligns the start of the data to this many bytes (`ARRAY_ALIGN`).
const ARRAY_ALIGN: usize = 64;

/// The longest header we accept. numpy refuses headers over 10 000 bytes
/// unless told otherwise; real headers are under 200.
const MAX_HEADER_BYTES: usize = 1 << 20;

/// Why one `.npy` array cannot be decoded or encoded.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    #[error("not a .npy array: starts with {found:?}, expected b\"\\x93NUMPY\"")]
    Magic { found: Vec<u8> },
    #[error("unsupported .npy format version {major}.{minor} (1.0, 2.0 and 3.0 are read)")]
    Version { major: u8, minor: u8 },
    #[error("header is {length} bytes, more than the {max} accepted")]
    HeaderTooLong { length: usize, max: usize },
    #[error("bad header {header:?}: {reason}")]
    Header { header: String, reason: String },
    #[error("unsupported dtype '{descr}': {why}")]
    Dtype { descr: String, why: &'static str },
    #[error("shape {shape:?} overflows the address space")]
    Overflow { shape: Vec<usize> },
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
    #[error("shape {shape:?} of {dtype} needs {expected} data bytes, but more follow them (at least {at_least} in all)")]
    TrailingData {
        shape: Vec<usize>,
        dtype: String,
        expected: u64,
        at_least: u64,
    },
    #[error("shape {shape:?} of {dtype} needs {expected} data bytes, found {found}")]
    DataLength {
        shape: Vec<usize>,
        dtype: String,
        expected: u64,
        found: u64,
    },
    #[error("shape {shape:?} holds {expected} elements, but the data has {found}")]
    Inconsistent {
        shape: Vec<usize>,
        expected: usize,
        found: usize,
    },
    #[error("{0}")]
    Io(#[from] io::Error),
}

/// A `.npz` or `.npy` file that cannot be read or written. Every variant
/// names the file, and those about one array name its entry (the array name,
/// without `.npy`).
#[derive(Debug, thiserror::Error)]
pub enum NpzError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error("{}: not a readable zip archive: {source}", path.display())]
    Zip {
        path: PathBuf,
        #[source]
        source: ZipError,
    },
    #[error("{}: entry {entry:?}: {source}", path.display())]
    ZipEntry {
        path: PathBuf,
        entry: String,
        #[source]
        source: ZipError,
    },
    #[error("{}: entry {entry:?}: {kind}", path.display())]
    Entry {
        path: PathBuf,
        entry: String,
        kind: NpyError,
    },
    #[error("{}: {kind}", path.display())]
    Npy { path: PathBuf, kind: NpyError },
    #[error("{}: no entry {entry:?} (entries: {})", path.display(), available.join(", "))]
    Missing {
        path: PathBuf,
        entry: String,
        available: Vec<String>,
    },
    #[error("{}: entry {entry:?} appears twice", path.display())]
    Duplicate { path: PathBuf, entry: String },
}

/// How [`NpzWriter`] stores each entry: `Stored` as `np.savez` does,
/// `Deflated` as `np.savez_compressed` does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    Stored,
    Deflated,
}

// ---------------------------------------------------------------------------
// dtype

/// Parses a numpy type string such as `<f8`, `>i4`, `|b1` or `|S4` into the
/// element type and whether its bytes are big-endian. A string without a
/// byte-order character is native, as numpy reads it.
fn parse_descr(descr: &str) -> Result<(ElementType, bool), NpyError> {
    let unsupported = |why| NpyError::Dtype {
        descr: descr.to_string(),
        why,
    };
    let (order, rest) = match descr.chars().next() {
        Some(order @ ('<' | '>' | '|' | '=')) => (order, &descr[1..]),
        _ => ('=', descr),
    };
    let Some(code) = rest.chars().next() else {
        return Err(unsupported("empty type string"));
    };
    ElementType::parse(order, code, &rest[code.len_utf8()..])
        .map_err(|error| unsupported(error.reason()))
}

// ---------------------------------------------------------------------------
// header

/// A `.npy` header: the dtype as numpy spells it, the layout and the shape.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NpyHeader {
    /// numpy's type string, e.g. `<f8`, `<U9`, `|O`.
    pub descr: String,
    pub fortran_order: bool,
    pub shape: Vec<usize>,
}

/// A cursor over the header's Python dict literal. numpy writes it with
/// `repr`, so only strings, `True`/`False` and tuples of integers occur.
struct Literal<'a> {
    text: &'a [u8],
    at: usize,
}

impl Literal<'_> {
    fn skip_space(&mut self) {
        while self.at < self.text.len() && self.text[self.at].is_ascii_whitespace() {
            self.at += 1;
        }
    }

    fn peek(&mut self) -> Option<u8> {
        self.skip_space();
        self.text.get(self.at).copied()
    }

    fn eat(&mut self, byte: u8) -> bool {
        if self.peek() == Some(byte) {
            self.at += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, byte: u8) -> Result<(), String> {
        if self.eat(byte) {
            Ok(())
        } else {
            Err(format!("expected '{}' at byte {}", byte as char, self.at))
        }
    }

    fn string(&mut self) -> Result<String, String> {
        let quote = match self.peek() {
            Some(q @ (b'\'' | b'"')) => q,
            _ => return Err(format!("expected a quoted string at byte {}", self.at)),
        };
        let start = self.at + 1;
        let Some(len) = self.text[start..].iter().position(|&b| b == quote) else {
            return Err("unterminated string".into());
        };
        self.at = start + len + 1;
        String::from_utf8(self.text[start..start + len].to_vec())
            .map_err(|_| "string is not UTF-8".into())
    }

    fn word(&mut self) -> &[u8] {
        self.skip_space();
        let start = self.at;
        while self.at < self.text.len() && self.text[self.at].is_ascii_alphanumeric() {
            self.at += 1;
        }
        &self.text[start..self.at]
    }

    fn boolean(&mut self) -> Result<bool, String> {
        match self.word() {
            b"True" => Ok(true),
            b"False" => Ok(false),
            other => Err(format!(
                "expected True or False, found {:?}",
                String::from_utf8_lossy(other)
            )),
        }
    }

    fn shape(&mut self) -> Result<Vec<usize>, String> {
        self.expect(b'(')?;
        let mut shape = Vec::new();
        loop {
            if self.eat(b')') {
                return Ok(shape);
            }
            let word = self.word();
            // Python 2 wrote longs as `3L`.
            let digits = word.strip_suffix(b"L").unwrap_or(word);
            let dim = std::str::from_utf8(digits)
                .ok()
                .and_then(|d| d.parse::<usize>().ok())
                .ok_or_else(|| {
                    format!(
                        "shape entry {:?} is not a non-negative integer",
                        String::from_utf8_lossy(word)
                    )
                })?;
            shape.push(dim);
            if !self.eat(b',') {
                self.expect(b')')?;
                return Ok(shape);
            }
        }
    }
}

fn parse_header(text: &str) -> Result<NpyHeader, String> {
    let mut cursor = Literal {
        text: text.as_bytes(),
        at: 0,
    };
    cursor.expect(b'{')?;
    let (mut descr, mut fortran_order, mut shape) = (None, None, None);
    while !cursor.eat(b'}') {
        let key = cursor.string()?;
        cursor.expect(b':')?;
        match key.as_str() {
            "descr" => {
                if cursor.peek() == Some(b'[') {
                    return Err("structured dtypes (a list descr) are not supported".into());
                }
                descr = Some(cursor.string()?);
            }
            "fortran_order" => fortran_order = Some(cursor.boolean()?),
            "shape" => shape = Some(cursor.shape()?),
            other => return Err(format!("unexpected key {other:?}")),
        }
        if !cursor.eat(b',') {
            cursor.expect(b'}')?;
            break;
        }
    }
    match (descr, fortran_order, shape) {
        (Some(descr), Some(fortran_order), Some(shape)) => Ok(NpyHeader {
            descr,
            fortran_order,
            shape,
        }),
        _ => Err("needs the keys 'descr', 'fortran_order' and 'shape'".into()),
    }
}

// ---------------------------------------------------------------------------
// reading

/// Reads one `.npy` array from `reader`, which must end where the array
/// ends. Data comes back in C order and native byte order.
///
/// Errors: [`NpyError`] for a bad magic, version, header or dtype, data of
/// the wrong length, or a read failure.
pub fn read_npy<R: Read>(reader: &mut R) -> Result<Array, NpyError> {
    let header = read_npy_header(reader)?;
    read_npy_data(reader, header)
}

/// Reads the magic, version and header dict of a `.npy`, leaving `reader`
/// at the start of the data.
///
/// Errors: [`NpyError`] for a bad magic, version or header, or a read
/// failure.
pub fn read_npy_header<R: Read>(reader: &mut R) -> Result<NpyHeader, NpyError> {
    let mut preamble = [0u8; 8];
    let got = read_up_to(reader, &mut preamble)?;
    if got < 8 || &preamble[..6] != MAGIC {
        return Err(NpyError::Magic {
            found: preamble[..got].to_vec(),
        });
    }
    let (major, minor) = (preamble[6], preamble[7]);
    let header_len = match (major, minor) {
        (1, 0) => {
            let mut len = [0u8; 2];
            reader.read_exact(&mut len)?;
            usize::from(u16::from_le_bytes(len))
        }
        (2 | 3, 0) => {
            let mut len = [0u8; 4];
            reader.read_exact(&mut len)?;
            u32::from_le_bytes(len) as usize
        }
        _ => return Err(NpyError::Version { major, minor }),
    };
    if header_len > MAX_HEADER_BYTES {
        return Err(NpyError::HeaderTooLong {
            length: header_len,
            max: MAX_HEADER_BYTES,
        });
    }
    let mut header_bytes = vec![0u8; header_len];
    reader.read_exact(&mut header_bytes)?;
    // Version 1.0 and 2.0 headers are latin-1, 3.0 UTF-8; numpy only writes
    // ASCII in either, so a lossy decode only matters for the error text.
    let header_text = String::from_utf8_lossy(&header_bytes).into_owned();
    parse_header(&header_text).map_err(|reason| NpyError::Header {
        header: header_text.trim_end().to_string(),
        reason,
    })
}

/// Bytes read past an array's data to find how many follow it, at most.
const TRAILING_READ: u64 = 1 << 20;

/// Decodes the data that follows `header`.
fn read_npy_data<R: Read>(reader: &mut R, header: NpyHeader) -> Result<Array, NpyError> {
    let (element, big_endian) = parse_descr(&header.descr)?;
    let expected = element
        .data_bytes(&header.shape)
        .map_err(|error| raw_error(error, &header.descr))?;
    limits().check_array_bytes(
        &format!("the data of shape {:?} of {}", header.shape, header.descr),
        Some(expected as u64),
    )?;

    // Read through `take` rather than preallocating `expected` bytes, so a
    // corrupt header claiming terabytes fails on the short read, not in the
    // allocator.
    let mut bytes = Vec::with_capacity(expected.min(1 << 26));
    reader
        .by_ref()
        .take(expected as u64)
        .read_to_end(&mut bytes)?;
    // Reading to the end also makes the zip reader check the entry's CRC.
    // Past the data, read only enough to know that more follows: an entry
    // may inflate to gigabytes after a small header.
    let trailing = io::copy(&mut reader.by_ref().take(TRAILING_READ), &mut io::sink())?;
    if bytes.len() == expected && trailing == TRAILING_READ {
        return Err(NpyError::TrailingData {
            dtype: header.descr.clone(),
            shape: header.shape,
            expected: expected as u64,
            at_least: expected as u64 + trailing,
        });
    }
    if bytes.len() != expected || trailing != 0 {
        return Err(NpyError::DataLength {
            dtype: header.descr.clone(),
            shape: header.shape,
            expected: expected as u64,
            found: bytes.len() as u64 + trailing,
        });
    }
    Array::from_raw(
        header.shape,
        element,
        big_endian,
        header.fortran_order,
        &bytes,
    )
    .map_err(|error| raw_error(error, &header.descr))
}

/// The [`NpyError`] for data that does not fit its shape, naming the dtype
/// as the header spelled it.
fn raw_error(error: RawArrayError, descr: &str) -> NpyError {
    match error {
        RawArrayError::Overflow { shape } => NpyError::Overflow { shape },
        RawArrayError::Size {
            shape,
            expected,
            found,
            ..
        } => NpyError::DataLength {
            shape,
            dtype: descr.to_string(),
            expected: expected as u64,
            found: found as u64,
        },
    }
}

/// Fills as much of `buf` as the reader has; returns how much.
fn read_up_to<R: Read>(reader: &mut R, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match reader.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Reads a standalone `.npy` file.
///
/// Errors: [`NpzError::Io`] when it cannot be opened, [`NpzError::Npy`]
/// when its content is not a supported array.
pub fn read_npy_file(path: impl AsRef<Path>) -> Result<Array, NpzError> {
    let path = path.as_ref();
    let file = File::open(path).map_err(|source| NpzError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    read_npy(&mut BufReader::new(file)).map_err(|kind| NpzError::Npy {
        path: path.to_path_buf(),
        kind,
    })
}

/// An open `.npz` archive whose arrays are decoded on request.
pub struct NpzReader {
    path: PathBuf,
    archive: ZipArchive<BufReader<File>>,
    /// Array names (entry names without `.npy`), in archive order.
    names: Vec<String>,
    /// Zip index of each name.
    indices: Vec<usize>,
}

impl std::fmt::Debug for NpzReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NpzReader")
            .field("path", &self.path)
            .field("names", &self.names)
            .finish()
    }
}

impl NpzReader {
    /// Opens an archive and lists its arrays; nothing is decoded yet.
    ///
    /// Errors: [`NpzError::Io`], [`NpzError::Zip`] for a file that is not a
    /// zip archive, [`NpzError::Duplicate`] when two entries give the same
    /// array name (`a` and `a.npy`).
    pub fn open(path: impl AsRef<Path>) -> Result<NpzReader, NpzError> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| NpzError::Io {
            path: path.clone(),
            source,
        })?;
        let archive = ZipArchive::new(BufReader::new(file)).map_err(|source| match source {
            ZipError::Io(source) => NpzError::Io {
                path: path.clone(),
                source,
            },
            source => NpzError::Zip {
                path: path.clone(),
                source,
            },
        })?;
        let mut names = Vec::new();
        let mut indices = Vec::new();
        let mut seen = HashSet::new();
        for index in 0..archive.len() {
            let Some(entry) = archive.name_for_index(index) else {
                continue;
            };
            if entry.ends_with('/') {
                continue;
            }
            // np.load strips the suffix the same way (`NpzFile.files`).
            let name = entry.strip_suffix(".npy").unwrap_or(entry).to_string();
            if !seen.insert(name.clone()) {
                return Err(NpzError::Duplicate { path, entry: name });
            }
            names.push(name);
            indices.push(index);
        }
        Ok(NpzReader {
            path,
            archive,
            names,
            indices,
        })
    }

    /// The archive's path, for error messages.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Array names, in archive order, without the `.npy` suffix.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    pub fn contains(&self, name: &str) -> bool {
        self.names.iter().any(|n| n == name)
    }

    /// Decodes the array `name`.
    ///
    /// Errors: [`NpzError::Missing`] (listing the names there are),
    /// [`NpzError::ZipEntry`] for an unreadable zip entry (unsupported
    /// compression, bad local header), [`NpzError::Entry`] for bad `.npy`
    /// content or a failed CRC check.
    pub fn read(&mut self, name: &str) -> Result<Array, NpzError> {
        let position = self.position(name)?;
        self.read_at(position)
    }

    /// Reads the dtype and shape of the array `name` without its data: the
    /// zip entry is read only as far as the `.npy` header.
    ///
    /// Errors: as [`NpzReader::read`], for the header alone.
    pub fn header(&mut self, name: &str) -> Result<NpyHeader, NpzError> {
        let position = self.position(name)?;
        self.with_entry(position, |entry| read_npy_header(entry))
    }

    fn read_at(&mut self, position: usize) -> Result<Array, NpzError> {
        self.with_entry(position, |entry| read_npy(entry))
    }

    /// The index of `name`, or the error listing what the archive has.
    fn position(&self, name: &str) -> Result<usize, NpzError> {
        self.names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| NpzError::Missing {
                path: self.path.clone(),
                entry: name.to_string(),
                available: self.names.clone(),
            })
    }

    /// Runs `decode` on the zip entry at `position`, naming the file and
    /// the entry in its errors.
    fn with_entry<T>(
        &mut self,
        position: usize,
        decode: impl FnOnce(&mut zip::read::ZipFile<'_, BufReader<File>>) -> Result<T, NpyError>,
    ) -> Result<T, NpzError> {
        let name = &self.names[position];
        let mut entry = self
            .archive
            .by_index(self.indices[position])
            .map_err(|source| NpzError::ZipEntry {
                path: self.path.clone(),
                entry: name.clone(),
                source,
            })?;
        decode(&mut entry).map_err(|kind| NpzError::Entry {
            path: self.path.clone(),
            entry: name.clone(),
            kind,
        })
    }

    /// Decodes every array, in archive order.
    pub fn read_all(&mut self) -> Result<Vec<(String, Array)>, NpzError> {
        (0..self.names.len())
            .map(|k| Ok((self.names[k].clone(), self.read_at(k)?)))
            .collect()
    }
}

/// Reads every array of a `.npz` archive, in archive order, named without
/// the `.npy` suffix. See [`NpzReader`] to decode only some.
pub fn read_npz(path: impl AsRef<Path>) -> Result<Vec<(String, Array)>, NpzError> {
    NpzReader::open(path)?.read_all()
}

// ---------------------------------------------------------------------------
// writing

/// The number of elements in numeric or boolean data (`None` for byte and
/// unicode strings, whose count depends on the width).
fn element_count(data: &ArrayData) -> Option<usize> {
    Some(match data {
        ArrayData::F32(v) => v.len(),
        ArrayData::F64(v) => v.len(),
        ArrayData::I8(v) => v.len(),
        ArrayData::I16(v) => v.len(),
        ArrayData::I32(v) => v.len(),
        ArrayData::I64(v) => v.len(),
        ArrayData::U8(v) => v.len(),
        ArrayData::U16(v) => v.len(),
        ArrayData::U32(v) => v.len(),
        ArrayData::U64(v) => v.len(),
        ArrayData::Bool(v) => v.len(),
        ArrayData::Bytes { .. } | ArrayData::Unicode { .. } => return None,
    })
}

/// The `.npy` header block (magic to newline) numpy's `np.save` writes for
/// this dtype and shape: version 1.0 unless the header needs 2.0, padded
/// so the data starts on a multiple of 64 bytes.
fn header_block(element: ElementType, shape: &[usize]) -> Vec<u8> {
    let shape_text = match shape {
        [] => "()".to_string(),
        [n] => format!("({n},)"),
        dims => format!(
            "({})",
            dims.iter()
                .map(|d| d.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {shape_text}, }}",
        element.descr(false)
    );
    let mut block = Vec::with_capacity(dict.len() + 2 * ARRAY_ALIGN);
    for (version, len_bytes) in [(1u8, 2usize), (2, 4)] {
        let unpadded = MAGIC.len() + 2 + len_bytes + dict.len() + 1;
        let padded = unpadded.div_ceil(ARRAY_ALIGN) * ARRAY_ALIGN;
        let header_len = padded - MAGIC.len() - 2 - len_bytes;
        if version == 1 && header_len > usize::from(u16::MAX) {
            continue;
        }
        block.extend_from_slice(MAGIC);
        block.extend_from_slice(&[version, 0]);
        if version == 1 {
            let len = u16::try_from(header_len).expect("version 1.0 headers fit in a u16");
            block.extend_from_slice(&len.to_le_bytes());
        } else {
            let len = u32::try_from(header_len).expect("a shape's repr fits in a u32");
            block.extend_from_slice(&len.to_le_bytes());
        }
        block.extend_from_slice(dict.as_bytes());
        block.resize(padded - 1, b' ');
        block.push(b'\n');
        break;
    }
    block
}

/// Writes `values` as little-endian bytes in 64 KiB batches, so the zip
/// layer sees few large writes rather than one per element.
fn write_le<W: Write, T: Copy, const N: usize>(
    writer: &mut W,
    values: &[T],
    to_le: impl Fn(T) -> [u8; N],
) -> io::Result<()> {
    let mut buffer = Vec::with_capacity(1 << 16);
    for chunk in values.chunks((1 << 16) / N) {
        buffer.clear();
        for &value in chunk {
            buffer.extend_from_slice(&to_le(value));
        }
        writer.write_all(&buffer)?;
    }
    Ok(())
}

/// Writes `array` as a `.npy` (C order, little-endian), byte for byte as
/// `np.save` would.
///
/// Errors: [`NpyError::Inconsistent`] when the data does not fill the
/// shape; [`NpyError::Io`] from the writer.
pub fn write_npy<W: Write>(writer: &mut W, array: &Array) -> Result<(), NpyError> {
    check_consistent(array)?;
    writer.write_all(&header_block(ElementType::of(&array.data), &array.shape))?;
    match &array.data {
        ArrayData::F32(v) => write_le(writer, v, f32::to_le_bytes)?,
        ArrayData::F64(v) => write_le(writer, v, f64::to_le_bytes)?,
        ArrayData::I8(v) => write_le(writer, v, i8::to_le_bytes)?,
        ArrayData::I16(v) => write_le(writer, v, i16::to_le_bytes)?,
        ArrayData::I32(v) => write_le(writer, v, i32::to_le_bytes)?,
        ArrayData::I64(v) => write_le(writer, v, i64::to_le_bytes)?,
        ArrayData::U8(v) => writer.write_all(v)?,
        ArrayData::U16(v) => write_le(writer, v, u16::to_le_bytes)?,
        ArrayData::U32(v) => write_le(writer, v, u32::to_le_bytes)?,
        ArrayData::U64(v) => write_le(writer, v, u64::to_le_bytes)?,
        ArrayData::Bool(v) => write_le(writer, v, |b| [u8::from(b)])?,
        ArrayData::Bytes { data, .. } => writer.write_all(data)?,
        ArrayData::Unicode { data, .. } => write_le(writer, data, u32::to_le_bytes)?,
    }
    Ok(())
}

fn check_consistent(array: &Array) -> Result<(), NpyError> {
    let overflow = || NpyError::Overflow {
        shape: array.shape.clone(),
    };
    let expected = array
        .shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .ok_or_else(overflow)?;
    match (&array.data, element_count(&array.data)) {
        (ArrayData::Bytes { width, data }, _) => {
            let needed = expected.checked_mul(*width).ok_or_else(overflow)?;
            if data.len() != needed {
                return Err(NpyError::DataLength {
                    shape: array.shape.clone(),
                    dtype: ElementType::Bytes(*width).descr(false),
                    expected: needed as u64,
                    found: data.len() as u64,
                });
            }
        }
        (ArrayData::Unicode { width, data }, _) => {
            let needed = expected.checked_mul(*width).ok_or_else(overflow)?;
            if data.len() != needed {
                return Err(NpyError::DataLength {
                    shape: array.shape.clone(),
                    dtype: ElementType::Unicode(*width).descr(false),
                    expected: needed as u64 * 4,
                    found: data.len() as u64 * 4,
                });
            }
        }
        (_, Some(found)) if found != expected => {
            return Err(NpyError::Inconsistent {
                shape: array.shape.clone(),
                expected,
                found,
            })
        }
        _ => {}
    }
    Ok(())
}

/// Writes a standalone `.npy` file (temporary name beside it, then rename).
pub fn write_npy_file(path: impl AsRef<Path>, array: &Array) -> Result<(), NpzError> {
    let path = path.as_ref();
    let io_error = |source| NpzError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut temp = crate::atomic::temp_beside(path).map_err(io_error)?;
    {
        let mut writer = BufWriter::new(temp.as_file_mut());
        write_npy(&mut writer, array).map_err(|kind| NpzError::Npy {
            path: path.to_path_buf(),
            kind,
        })?;
        writer.flush().map_err(io_error)?;
    }
    temp.persist(path).map_err(|e| io_error(e.error))?;
    Ok(())
}

/// Writes a `.npz` archive one array at a time. Nothing appears at the
/// target path until [`NpzWriter::finish`]; dropping the writer unfinished
/// deletes the temporary file.
pub struct NpzWriter {
    path: PathBuf,
    zip: ZipWriter<BufWriter<tempfile::NamedTempFile>>,
    compression: Compression,
    names: HashSet<String>,
}

impl NpzWriter {
    /// Starts an archive to be renamed to `path` when finished; the
    /// temporary file lives in the same directory so the rename is atomic.
    pub fn create(path: impl AsRef<Path>, compression: Compression) -> Result<NpzWriter, NpzError> {
        let path = path.as_ref().to_path_buf();
        let temp = crate::atomic::temp_beside(&path).map_err(|source| NpzError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(NpzWriter {
            path,
            zip: ZipWriter::new(BufWriter::new(temp)),
            compression,
            names: HashSet::new(),
        })
    }

    /// Adds the array `name` (stored as `name.npy`).
    ///
    /// Errors: [`NpzError::Duplicate`] for a name already added,
    /// [`NpzError::Entry`] when the array's data does not fill its shape.
    pub fn add(&mut self, name: &str, array: &Array) -> Result<(), NpzError> {
        let entry_error = |kind| NpzError::Entry {
            path: self.path.clone(),
            entry: name.to_string(),
            kind,
        };
        check_consistent(array).map_err(entry_error)?;
        if !self.names.insert(name.to_string()) {
            return Err(NpzError::Duplicate {
                path: self.path.clone(),
                entry: name.to_string(),
            });
        }
        let item_size = ElementType::of(&array.data).item_size();
        let total_bytes = (array.len() as u64) * item_size as u64 + 256;
        let options = SimpleFileOptions::default()
            .compression_method(match self.compression {
                Compression::Stored => CompressionMethod::Stored,
                Compression::Deflated => CompressionMethod::Deflated,
            })
            // A fixed time keeps archives byte-identical run to run.
            .last_modified_time(DateTime::default())
            .large_file(total_bytes >= u64::from(u32::MAX));
        self.zip
            .start_file(format!("{name}.npy"), options)
            .map_err(|source| NpzError::ZipEntry {
                path: self.path.clone(),
                entry: name.to_string(),
                source,
            })?;
        write_npy(&mut self.zip, array).map_err(|kind| NpzError::Entry {
            path: self.path.clone(),
            entry: name.to_string(),
            kind,
        })
    }

    /// Writes the zip directory and renames the archive into place.
    pub fn finish(self) -> Result<(), NpzError> {
        let path = self.path;
        let io_error = |source| NpzError::Io {
            path: path.clone(),
            source,
        };
        let buffered = self.zip.finish().map_err(|source| match source {
            ZipError::Io(source) => io_error(source),
            source => NpzError::Zip {
                path: path.clone(),
                source,
            },
        })?;
        let temp = buffered
            .into_inner()
            .map_err(|e| io_error(e.into_error()))?;
        temp.persist(&path).map_err(|e| io_error(e.error))?;
        Ok(())
    }
}

/// Writes `entries` to a `.npz` archive at `path` that `np.load` reads
/// (temporary name beside it, then rename).
pub fn write_npz(
    path: impl AsRef<Path>,
    entries: &[(&str, &Array)],
    compression: Compression,
) -> Result<(), NpzError> {
    let mut writer = NpzWriter::create(path, compression)?;
    for (name, array) in entries {
        writer.add(name, array)?;
    }
    writer.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_testkit::shared;

    const SHOW_SAMPLE: &str = "samples/show/seth_demo_all.arrays.npz";

    fn f64s(shape: &[usize], values: Vec<f64>) -> Array {
        Array {
            shape: shape.to_vec(),
            data: ArrayData::F64(values),
        }
    }

    #[test]
    fn real_show_sample_has_the_documented_keys_dtypes_and_shapes() {
        let test = "real_show_sample_has_the_documented_keys_dtypes_and_shapes";
        let Some(path) = shared(test, SHOW_SAMPLE) else {
            return;
        };
        let entries = read_npz(&path).unwrap();
        let names: Vec<&str> = entries.iter().map(|(n, _)| n.as_str()).collect();
        // Archive order, as `python3 -c "np.load(p).files"` lists it.
        assert_eq!(
            names,
            [
                "width",
                "height",
                "center",
                "batch_size",
                "camera_transl",
                "focal_length",
                "expression",
                "jaw_pose",
                "betas",
                "global_orient",
                "transl",
                "left_hand_pose",
                "right_hand_pose",
                "leye_pose",
                "reye_pose",
                "pose_embedding",
                "mica_head_transl",
                "body_pose_axis",
                "speaker_name",
            ]
        );
        let get = |name: &str| &entries.iter().find(|(n, _)| n == name).unwrap().1;
        let expect = [
            ("width", "int64", vec![]),
            ("batch_size", "int64", vec![]),
            ("center", "float32", vec![2]),
            ("focal_length", "float32", vec![]),
            ("jaw_pose", "float32", vec![300, 3]),
            ("leye_pose", "float32", vec![300, 3]),
            ("global_orient", "float32", vec![300, 1, 3]),
            ("body_pose_axis", "float32", vec![300, 63]),
            ("left_hand_pose", "float32", vec![300, 12]),
            ("right_hand_pose", "float32", vec![300, 12]),
            ("betas", "float32", vec![1, 300]),
            ("expression", "float32", vec![300, 100]),
            ("transl", "float32", vec![300, 3]),
            ("speaker_name", "|S4", vec![]),
        ];
        for (name, dtype, shape) in expect {
            let array = get(name);
            assert_eq!(array.dtype_name(), dtype, "{name}");
            assert_eq!(array.shape, shape, "{name}");
        }
        assert_eq!(
            get("speaker_name").data,
            ArrayData::Bytes {
                width: 4,
                data: b"seth".to_vec()
            }
        );
        assert_eq!(get("width").data, ArrayData::I64(vec![1280]));
        assert_eq!(get("focal_length").data, ArrayData::F32(vec![5000.0]));
    }

    #[test]
    fn lazy_reader_decodes_one_entry_and_names_missing_ones() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("two.npz");
        let a = f64s(&[2], vec![1.0, 2.0]);
        write_npz(&path, &[("a", &a), ("b", &a)], Compression::Stored).unwrap();
        let mut reader = NpzReader::open(&path).unwrap();
        assert_eq!(reader.names(), ["a", "b"]);
        assert!(reader.contains("b"));
        assert_eq!(reader.read("b").unwrap(), a);
        let error = reader.read("c").unwrap_err();
        assert_eq!(
            error.to_string(),
            format!("{}: no entry \"c\" (entries: a, b)", path.display())
        );
    }

    #[test]
    fn header_is_padded_to_64_bytes_and_switches_to_version_2_when_long() {
        let block = header_block(ElementType::F32, &[300, 3]);
        assert_eq!(block.len() % 64, 0);
        assert_eq!(&block[6..8], &[1, 0]);
        assert_eq!(*block.last().unwrap(), b'\n');
        // 22 000 dims of "1, " make a dict over 65 535 bytes.
        let block = header_block(ElementType::F32, &vec![1; 22_000]);
        assert_eq!(&block[6..8], &[2, 0]);
        assert_eq!(block.len() % 64, 0);
        let mut reader = block.as_slice().chain(&[0u8; 4][..]);
        assert_eq!(read_npy(&mut reader).unwrap().shape.len(), 22_000);
    }

    /// Builds a `.npy` with the given header dict and data.
    fn npy_bytes(dict: &str, data: &[u8]) -> Vec<u8> {
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&[1, 0]);
        bytes.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        bytes.extend_from_slice(dict.as_bytes());
        bytes.extend_from_slice(data);
        bytes
    }

    fn npy_error(bytes: &[u8]) -> String {
        read_npy(&mut &bytes[..]).unwrap_err().to_string()
    }

    #[test]
    fn corrupt_npy_gives_exact_messages() {
        assert_eq!(
            npy_error(b"PK\x03\x04"),
            r#"not a .npy array: starts with [80, 75, 3, 4], expected b"\x93NUMPY""#
        );
        assert_eq!(
            npy_error(b"\x93NUMPY\x04\x00"),
            "unsupported .npy format version 4.0 (1.0, 2.0 and 3.0 are read)"
        );
        let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (2,), }";
        assert_eq!(
            npy_error(&npy_bytes(dict, &[0; 12])),
            "shape [2] of <f8 needs 16 data bytes, found 12"
        );
        assert_eq!(
            npy_error(&npy_bytes(dict, &[0; 17])),
            "shape [2] of <f8 needs 16 data bytes, found 17"
        );
        // Past the data, at most 1 MiB is read to say that more follows.
        let mut long = npy_bytes(dict, &[0; 16]);
        long.extend(vec![0u8; 3 << 20]);
        assert_eq!(
            npy_error(&long),
            "shape [2] of <f8 needs 16 data bytes, but more follow them (at least 1048592 in all)"
        );
        // A header claiming more than the max_array_bytes limit is refused
        // before any data is read.
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (4000000, 165), }",
                &[]
            )),
            "the data of shape [4000000, 165] of <f8 is 5280000000 bytes, above the limit \
             max_array_bytes = 2147483648 (raise it with --limit max_array_bytes=VALUE)"
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '|O', 'fortran_order': False, 'shape': (1,), }",
                &[]
            )),
            "unsupported dtype '|O': object arrays need pickle"
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<U4', 'fortran_order': False, 'shape': (), }",
                &[]
            )),
            "shape [] of <U4 needs 16 data bytes, found 0"
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<c16', 'fortran_order': False, 'shape': (), }",
                &[]
            )),
            "unsupported dtype '<c16': complex numbers are not supported"
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<M8[ns]', 'fortran_order': False, 'shape': (), }",
                &[]
            )),
            "unsupported dtype '<M8[ns]': datetimes are not supported"
        );
        // A unicode width whose byte size overflows is refused before any
        // allocation, naming the shape.
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<U4611686018427387904', 'fortran_order': False, 'shape': (2,), }",
                &[]
            )),
            "shape [2] overflows the address space"
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<U1099511627776', 'fortran_order': False, 'shape': (), }",
                b"abcd"
            )),
            "the data of shape [] of <U1099511627776 is 4398046511104 bytes, above the limit \
             max_array_bytes = 2147483648 (raise it with --limit max_array_bytes=VALUE)"
        );
        assert_eq!(
            npy_error(&npy_bytes("{'descr': '<f8', 'shape': (), }", &[])),
            r#"bad header "{'descr': '<f8', 'shape': (), }": needs the keys 'descr', 'fortran_order' and 'shape'"#
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<f8', 'fortran_order': 0, 'shape': (), }",
                &[]
            )),
            r#"bad header "{'descr': '<f8', 'fortran_order': 0, 'shape': (), }": expected True or False, found "0""#
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (-1,), }",
                &[]
            )),
            r#"bad header "{'descr': '<f8', 'fortran_order': False, 'shape': (-1,), }": shape entry "" is not a non-negative integer"#
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (), }",
                &[]
            )),
            r#"bad header "{'descr': [('a', '<f8')], 'fortran_order': False, 'shape': (), }": structured dtypes (a list descr) are not supported"#
        );
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (4294967296, 4294967296), }",
                &[]
            )),
            "shape [4294967296, 4294967296] overflows the address space"
        );
        // Zero-width strings of a vast Fortran shape hold no bytes: no
        // permutation is built for them.
        let vast = read_npy(
            &mut &npy_bytes(
                "{'descr': '|S0', 'fortran_order': True, 'shape': (65536, 65536), }",
                &[],
            )[..],
        )
        .unwrap();
        assert_eq!(
            vast.data,
            ArrayData::Bytes {
                width: 0,
                data: vec![]
            }
        );
        // A header claiming far more data than there is (within the size
        // limit) fails on the read, without allocating what it claims.
        assert_eq!(
            npy_error(&npy_bytes(
                "{'descr': '<f8', 'fortran_order': False, 'shape': (200000000,), }",
                &[0; 8]
            )),
            "shape [200000000] of <f8 needs 1600000000 data bytes, found 8"
        );
    }

    #[test]
    fn corrupt_archives_name_the_file_and_entry() {
        let dir = tempfile::tempdir().unwrap();
        let not_zip = dir.path().join("not_zip.npz");
        std::fs::write(&not_zip, b"hello").unwrap();
        let error = NpzReader::open(&not_zip).unwrap_err().to_string();
        assert!(
            error.starts_with(&format!(
                "{}: not a readable zip archive: ",
                not_zip.display()
            )),
            "{error}"
        );

        let missing = dir.path().join("missing.npz");
        let error = read_npz(&missing).unwrap_err().to_string();
        assert_eq!(
            error,
            format!(
                "{}: No such file or directory (os error 2)",
                missing.display()
            )
        );

        // A stored archive whose one entry has its data cut short: the zip
        // layer is fine, the .npy inside is not.
        let short = dir.path().join("short.npz");
        {
            let mut zip = ZipWriter::new(File::create(&short).unwrap());
            let options =
                SimpleFileOptions::default().compression_method(CompressionMethod::Stored);
            zip.start_file("poses.npy", options).unwrap();
            let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }";
            zip.write_all(&npy_bytes(dict, &[0; 20])).unwrap();
            zip.start_file("notes.txt", options).unwrap();
            zip.write_all(b"free text").unwrap();
            zip.finish().unwrap();
        }
        let mut reader = NpzReader::open(&short).unwrap();
        assert_eq!(reader.names(), ["poses", "notes.txt"]);
        assert_eq!(
            reader.read("poses").unwrap_err().to_string(),
            format!(
                "{}: entry \"poses\": shape [2, 3] of <f4 needs 24 data bytes, found 20",
                short.display()
            )
        );
        assert_eq!(
            reader.read("notes.txt").unwrap_err().to_string(),
            format!(
                "{}: entry \"notes.txt\": not a .npy array: starts with [102, 114, 101, 101, 32, 116, 101, 120], expected b\"\\x93NUMPY\"",
                short.display()
            )
        );
    }

    #[test]
    fn corrupted_data_fails_the_crc_check() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("crc.npz");
        let array = f64s(&[4], vec![1.0, 2.0, 3.0, 4.0]);
        write_npz(&path, &[("x", &array)], Compression::Stored).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        // 4.0 is 0x4010_0000_0000_0000, written little-endian, so the last
        // data byte is 0x40; flipping its sign bit makes 4.0 into -4.0.
        let header = header_block(ElementType::F64, &[4]);
        let at = bytes
            .windows(header.len())
            .position(|w| w == header.as_slice())
            .unwrap()
            + header.len()
            + 31;
        assert_eq!(bytes[at], 0x40);
        bytes[at] = 0xC0;
        std::fs::write(&path, &bytes).unwrap();
        let error = read_npz(&path).unwrap_err().to_string();
        assert!(
            error.starts_with(&format!("{}: entry \"x\": ", path.display())),
            "{error}"
        );
        assert!(error.to_lowercase().contains("checksum"), "{error}");
    }

    #[test]
    fn writer_rejects_duplicates_and_inconsistent_arrays_and_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.npz");
        let a = f64s(&[2], vec![1.0, 2.0]);
        let mut writer = NpzWriter::create(&path, Compression::Stored).unwrap();
        writer.add("a", &a).unwrap();
        assert_eq!(
            writer.add("a", &a).unwrap_err().to_string(),
            format!("{}: entry \"a\" appears twice", path.display())
        );
        let wrong = f64s(&[3], vec![1.0, 2.0]);
        assert_eq!(
            writer.add("wrong", &wrong).unwrap_err().to_string(),
            format!(
                "{}: entry \"wrong\": shape [3] holds 3 elements, but the data has 2",
                path.display()
            )
        );
        drop(writer);
        assert!(!path.exists());
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "temp file left behind"
        );
    }

    /// Issue 17: BEAT2's archives hold `model` (`<U9`) and `gender` (`<U7`)
    /// beside the arrays; an object member (`|O`, pickled) is refused only
    /// when read, and its header alone is readable without its data.
    #[test]
    fn string_members_decode_and_an_object_member_stops_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("beat2_like.npz");
        let ucs4 = |text: &str, width: usize, big: bool| -> Vec<u8> {
            let mut points: Vec<u32> = text.chars().map(u32::from).collect();
            points.resize(width, 0);
            points
                .iter()
                .flat_map(|p| {
                    if big {
                        p.to_be_bytes()
                    } else {
                        p.to_le_bytes()
                    }
                })
                .collect()
        };
        let half: Vec<u8> = [0x3C00u16, 0xB800]
            .iter()
            .flat_map(|b| b.to_le_bytes())
            .collect();
        let members: Vec<(&str, Vec<u8>)> = vec![
            (
                "model",
                npy_bytes(
                    "{'descr': '<U9', 'fortran_order': False, 'shape': (), }",
                    &ucs4("smplx2020", 9, false),
                ),
            ),
            (
                "gender",
                npy_bytes(
                    "{'descr': '>U7', 'fortran_order': False, 'shape': (), }",
                    &ucs4("neutral", 7, true),
                ),
            ),
            (
                "empty_text",
                npy_bytes(
                    "{'descr': '<U0', 'fortran_order': False, 'shape': (2,), }",
                    &[],
                ),
            ),
            (
                "speaker",
                npy_bytes(
                    "{'descr': '|S4', 'fortran_order': False, 'shape': (), }",
                    b"seth",
                ),
            ),
            (
                "flags",
                npy_bytes(
                    "{'descr': '|b1', 'fortran_order': False, 'shape': (3,), }",
                    &[1, 0, 7],
                ),
            ),
            (
                "half",
                npy_bytes(
                    "{'descr': '<f2', 'fortran_order': False, 'shape': (2,), }",
                    &half,
                ),
            ),
            (
                // A pickled list: 600 bytes the header does not describe.
                "meta",
                npy_bytes(
                    "{'descr': '|O', 'fortran_order': False, 'shape': (1,), }",
                    &[0x80; 600],
                ),
            ),
            (
                "poses",
                npy_bytes(
                    "{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }",
                    &[1.5f64.to_le_bytes(), (-0.25f64).to_le_bytes()].concat(),
                ),
            ),
        ];
        {
            let mut zip = ZipWriter::new(File::create(&path).unwrap());
            let options =
                SimpleFileOptions::default().compression_method(CompressionMethod::Deflated);
            for (name, bytes) in &members {
                zip.start_file(format!("{name}.npy"), options).unwrap();
                zip.write_all(bytes).unwrap();
            }
            zip.finish().unwrap();
        }
        let mut reader = NpzReader::open(&path).unwrap();
        let text =
            |reader: &mut NpzReader, name: &str| reader.read(name).unwrap().strings().unwrap();
        assert_eq!(text(&mut reader, "model"), ["smplx2020"]);
        assert_eq!(text(&mut reader, "gender"), ["neutral"]);
        assert_eq!(text(&mut reader, "empty_text"), ["", ""]);
        assert_eq!(text(&mut reader, "speaker"), ["seth"]);
        assert_eq!(
            reader.read("flags").unwrap().data,
            ArrayData::Bool(vec![true, false, true])
        );
        assert_eq!(
            reader.read("half").unwrap().data,
            ArrayData::F32(vec![1.0, -0.5])
        );
        assert_eq!(
            reader.read("meta").unwrap_err().to_string(),
            format!(
                "{}: entry \"meta\": unsupported dtype '|O': object arrays need pickle",
                path.display()
            )
        );
        // The object member's header reads; so does everything after it.
        assert_eq!(
            reader.header("meta").unwrap(),
            NpyHeader {
                descr: "|O".into(),
                fortran_order: false,
                shape: vec![1]
            }
        );
        assert_eq!(reader.header("model").unwrap().descr, "<U9");
        assert_eq!(
            reader.read("poses").unwrap(),
            f64s(&[1, 2], vec![1.5, -0.25])
        );
        assert_eq!(
            reader.header("nope").unwrap_err().to_string(),
            format!(
                "{}: no entry \"nope\" (entries: model, gender, empty_text, speaker, flags, half, meta, poses)",
                path.display()
            )
        );
    }

    #[test]
    fn unicode_arrays_round_trip_through_our_writer() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("text.npz");
        let mut points: Vec<u32> = "neutral".chars().map(u32::from).collect();
        points.extend([u32::from('é'), 0, 0, 0, 0, 0, 0]);
        let names = Array {
            shape: vec![2],
            data: ArrayData::Unicode {
                width: 7,
                data: points,
            },
        };
        write_npz(&path, &[("names", &names)], Compression::Stored).unwrap();
        let back = NpzReader::open(&path).unwrap().read("names").unwrap();
        assert_eq!(back, names);
        assert_eq!(back.strings().unwrap(), ["neutral", "é"]);
        // The header is numpy's: `<U7`, 2 × 7 × 4 = 56 data bytes.
        let mut bytes = Vec::new();
        write_npy(&mut bytes, &names).unwrap();
        let header = read_npy_header(&mut bytes.as_slice()).unwrap();
        assert_eq!(header.descr, "<U7");
        assert_eq!(
            bytes.len() - header_block(ElementType::Unicode(7), &[2]).len(),
            56
        );
        let short = Array {
            shape: vec![2],
            data: ArrayData::Unicode {
                width: 7,
                data: vec![0; 13],
            },
        };
        let mut sink = Vec::new();
        assert_eq!(
            write_npy(&mut sink, &short).unwrap_err().to_string(),
            "shape [2] of <U7 needs 56 data bytes, found 52"
        );
    }
}
