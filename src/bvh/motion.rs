//! Streaming BVH reader: the header once, then one data line at a time into a
//! caller-owned buffer, so memory stays flat whatever the take's length.

use std::fs::File;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use super::header::{parse_header, Header};
use super::number::parse_f64;
use super::{BvhError, ParseError};

/// Longest line accepted: a frame of 100 joints × 9 channels is under 20 KB,
/// so anything near this is not BVH (and must not be buffered whole).
const MAX_LINE_BYTES: usize = 4 << 20;

/// Reads a BVH file: [`BvhReader::header`], then [`BvhReader::read_frame`]
/// until it returns `Ok(false)`.
pub struct BvhReader<R> {
    source: R,
    path: PathBuf,
    header: Header,
    line: Vec<u8>,
    line_number: u64,
    frames_read: u64,
}

impl BvhReader<BufReader<File>> {
    /// Opens a file and parses its header.
    pub fn open(path: &Path) -> Result<Self, BvhError> {
        let file = File::open(path).map_err(|source| BvhError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        BvhReader::new(BufReader::with_capacity(1 << 20, file), path)
    }
}

impl<R: BufRead> BvhReader<R> {
    /// Parses the header from `source`; `path` only names the file in errors.
    pub fn new(mut source: R, path: &Path) -> Result<Self, BvhError> {
        let parse_error = |line, kind| BvhError::Parse {
            path: path.to_path_buf(),
            line,
            kind,
        };
        let mut header_lines: Vec<(u64, String)> = Vec::new();
        let mut line = Vec::new();
        let mut line_number = 0;
        // The header ends at the `Frame Time` line; stop there so that the
        // data lines are streamed, not buffered.
        loop {
            let more = read_line(&mut source, &mut line, path, line_number + 1)?;
            if !more {
                break;
            }
            line_number += 1;
            if line.contains(&0) {
                return Err(parse_error(line_number, ParseError::Binary));
            }
            let text = std::str::from_utf8(&line)
                .map_err(|_| parse_error(line_number, ParseError::Binary))?;
            let text = text.trim_start_matches('\u{feff}').trim_end();
            let is_frame_time = text.starts_with("Frame Time") || text.starts_with("Frame time");
            header_lines.push((line_number, text.to_string()));
            if is_frame_time || header_lines.len() > 1_000_000 {
                break;
            }
        }
        let mut lines = header_lines.iter().map(|(n, l)| (*n, l.as_str()));
        let header = parse_header(&mut lines).map_err(|(line, kind)| parse_error(line, kind))?;
        Ok(BvhReader {
            source,
            path: path.to_path_buf(),
            header,
            line,
            line_number,
            frames_read: 0,
        })
    }

    pub fn header(&self) -> &Header {
        &self.header
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Data lines read so far.
    pub fn frames_read(&self) -> u64 {
        self.frames_read
    }

    /// Line number of the last line read (1-based).
    pub fn line_number(&self) -> u64 {
        self.line_number
    }

    /// Reads the next data line into `values` (length [`Header::channel_count`]).
    /// Blank lines are skipped. `Ok(false)` at the end of the file; an error
    /// when the MOTION section has no data line at all.
    pub fn read_frame(&mut self, values: &mut [f64]) -> Result<bool, BvhError> {
        assert_eq!(
            values.len(),
            self.header.channel_count,
            "read_frame needs one slot per channel"
        );
        loop {
            if !read_line(
                &mut self.source,
                &mut self.line,
                &self.path,
                self.line_number + 1,
            )? {
                if self.frames_read == 0 {
                    return Err(self.error_at(self.header.motion_line, ParseError::EmptyMotion));
                }
                return Ok(false);
            }
            self.line_number += 1;
            if self.line.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            parse_values(&self.line, values, &self.header)
                .map_err(|kind| self.error_at(self.line_number, kind))?;
            self.frames_read += 1;
            return Ok(true);
        }
    }

    fn error_at(&self, line: u64, kind: ParseError) -> BvhError {
        BvhError::Parse {
            path: self.path.clone(),
            line,
            kind,
        }
    }
}

/// Reads one line (without its `\n`) into `buf`; `Ok(false)` at end of file.
fn read_line(
    source: &mut impl BufRead,
    buf: &mut Vec<u8>,
    path: &Path,
    line_number: u64,
) -> Result<bool, BvhError> {
    buf.clear();
    let io_error = |source| BvhError::Io {
        path: path.to_path_buf(),
        source,
    };
    loop {
        let available = source.fill_buf().map_err(io_error)?;
        if available.is_empty() {
            return Ok(!buf.is_empty());
        }
        let (chunk, done) = match memchr::memchr(b'\n', available) {
            Some(end) => (&available[..end], Some(end + 1)),
            None => (available, None),
        };
        if buf.len() + chunk.len() > MAX_LINE_BYTES {
            return Err(BvhError::Parse {
                path: path.to_path_buf(),
                line: line_number,
                kind: ParseError::LineTooLong {
                    max_bytes: MAX_LINE_BYTES,
                },
            });
        }
        buf.extend_from_slice(chunk);
        let used = done.unwrap_or(available.len());
        source.consume(used);
        if done.is_some() {
            return Ok(true);
        }
    }
}

fn is_blank(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\r' | b'\x0c' | b'\x0b')
}

/// Parses the whitespace-separated numbers of a data line into `values`.
fn parse_values(line: &[u8], values: &mut [f64], header: &Header) -> Result<(), ParseError> {
    let expected = values.len();
    let mut column = 0;
    let mut i = 0;
    let n = line.len();
    while i < n {
        while i < n && is_blank(line[i]) {
            i += 1;
        }
        if i == n {
            break;
        }
        let start = i;
        while i < n && !is_blank(line[i]) {
            i += 1;
        }
        if column < expected {
            let token = &line[start..i];
            let value = parse_f64(token).ok_or_else(|| ParseError::BadValue {
                column: column + 1,
                channel: header.column_name(column),
                token: String::from_utf8_lossy(token).chars().take(40).collect(),
            })?;
            if !value.is_finite() {
                return Err(ParseError::NonFinite {
                    column: column + 1,
                    channel: header.column_name(column),
                    token: String::from_utf8_lossy(token).into_owned(),
                });
            }
            values[column] = value;
        }
        column += 1;
    }
    if column != expected {
        return Err(ParseError::ValueCount {
            expected,
            found: column,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "HIERARCHY\r\nROOT Hips\r\n{\r\n\tOFFSET 0 0 0\r\n\tCHANNELS 3 Xposition Yposition Zposition \r\n\tEnd Site\r\n\t{\r\n\t\tOFFSET 0 1 0\r\n\t}\r\n}\r\nMOTION\r\nFrames: 5\r\nFrame Time: 0.5\r\n1 2 3\r\n 4.0e+00\t5 6 \r\n\r\n";

    fn reader(text: &str) -> Result<BvhReader<&[u8]>, BvhError> {
        BvhReader::new(text.as_bytes(), Path::new("take.bvh"))
    }

    #[test]
    fn reads_crlf_lines_and_trusts_data_over_the_frame_count() {
        let mut r = reader(TEXT).unwrap();
        let mut v = [0.0; 3];
        assert!(r.read_frame(&mut v).unwrap());
        assert_eq!(v, [1.0, 2.0, 3.0]);
        assert!(r.read_frame(&mut v).unwrap());
        assert_eq!(v, [4.0, 5.0, 6.0]);
        assert!(!r.read_frame(&mut v).unwrap());
        assert_eq!(r.frames_read(), 2);
        assert_eq!(r.header().declared_frames, Some(5.0));
    }

    #[test]
    fn short_line_is_an_error_naming_file_and_line() {
        let text = TEXT.replace(" 4.0e+00\t5 6", "4 5");
        let mut r = reader(&text).unwrap();
        let mut v = [0.0; 3];
        r.read_frame(&mut v).unwrap();
        assert_eq!(
            r.read_frame(&mut v).unwrap_err().to_string(),
            "take.bvh:15: data line has 2 values, expected 3 (one per channel)"
        );
    }

    #[test]
    fn nan_names_its_channel() {
        let text = TEXT.replace("1 2 3", "1 nan 3");
        let mut r = reader(&text).unwrap();
        let mut v = [0.0; 3];
        assert_eq!(
            r.read_frame(&mut v).unwrap_err().to_string(),
            "take.bvh:14: value 2 (channel Hips.Yposition) is `nan`: not a finite number"
        );
    }

    #[test]
    fn empty_motion_points_at_the_motion_line() {
        let text = &TEXT[..TEXT.find("1 2 3").unwrap()];
        let mut r = reader(text).unwrap();
        assert_eq!(
            r.read_frame(&mut [0.0; 3]).unwrap_err().to_string(),
            "take.bvh:11: MOTION section has no data lines"
        );
    }
}
