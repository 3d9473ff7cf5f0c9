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
        let mut preamble_lines: Option<usize> = None;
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
            // Joint names outside ASCII are rare; a line that is not UTF-8
            // is read as Latin-1 (every byte a char) rather than refused,
            // unless it holds control bytes, which text does not.
            let text = match std::str::from_utf8(&line) {
                Ok(text) => text.to_string(),
                Err(_) if line.iter().all(|&b| !is_control(b)) => {
                    line.iter().map(|&b| char::from(b)).collect()
                }
                Err(_) => return Err(parse_error(line_number, ParseError::Binary)),
            };
            let text = text.trim_start_matches('\u{feff}').trim_end();
            let is_frame_time = is_frame_time_line(text);
            // `MOTION` is followed by the two preamble lines: stop after
            // them even when the second is no `Frame Time`, so that a
            // malformed preamble never buffers the data lines.
            if let Some(after) = preamble_lines.as_mut() {
                *after += usize::from(!text.is_empty());
            } else if text.eq_ignore_ascii_case("MOTION") {
                preamble_lines = Some(0);
            }
            header_lines.push((line_number, text.to_string()));
            if is_frame_time || preamble_lines >= Some(2) || header_lines.len() > 1_000_000 {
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

/// C0 and C1 control bytes other than the blanks (tab, form feed, vertical
/// tab): in a line, a sign of binary data rather than Latin-1 text.
fn is_control(b: u8) -> bool {
    matches!(b, 0x00..=0x08 | 0x0E..=0x1F | 0x7F..=0x9F)
}

/// Whether a header line is the `Frame Time:` line, which ends the header:
/// `Frame Time`, `Frame time`, `FRAME TIME:` alike.
fn is_frame_time_line(text: &str) -> bool {
    let mut words = text.split_ascii_whitespace();
    words
        .next()
        .is_some_and(|w| w.eq_ignore_ascii_case("frame"))
        && words
            .next()
            .is_some_and(|w| w.len() >= 4 && w.as_bytes()[..4].eq_ignore_ascii_case(b"time"))
}

/// Reads one line (without its terminator) into `buf`; `Ok(false)` at end
/// of file. A line ends at `\n`, `\r\n` or a lone `\r` (classic Mac OS
/// exporters), so line numbers count the same in each.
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
        let (chunk, done, lone_cr) = match memchr::memchr2(b'\n', b'\r', available) {
            Some(end) if available[end] == b'\r' => match available.get(end + 1) {
                Some(b'\n') => (&available[..end], Some(end + 2), false),
                Some(_) => (&available[..end], Some(end + 1), false),
                // The `\r` ends the buffer: a `\n` may start the next one.
                None => (&available[..end], Some(end + 1), true),
            },
            Some(end) => (&available[..end], Some(end + 1), false),
            None => (available, None, false),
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
        if lone_cr && source.fill_buf().map_err(io_error)?.first() == Some(&b'\n') {
            source.consume(1);
        }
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

    // Issue 17: what real exporters write. Each variant below must read
    // exactly as CANONICAL does: the same joints, offsets, channels, frame
    // time and values.
    const CANONICAL: &str = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 1.5 90 -2\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Spine\n\t{\n\t\tOFFSET 0 10.25 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 5 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.05\n1 2 3 4 5 6 7 8 9\n-1 -2 -3 -4 -5 -6 -7 -8 -9.5\n";

    /// Header and every frame of `text`.
    fn read_all(text: &[u8]) -> (Header, Vec<Vec<f64>>) {
        let mut r = BvhReader::new(text, Path::new("take.bvh")).unwrap_or_else(|e| panic!("{e}"));
        let mut frames = Vec::new();
        let mut v = vec![0.0; r.header().channel_count];
        while r.read_frame(&mut v).unwrap_or_else(|e| panic!("{e}")) {
            frames.push(v.clone());
        }
        (r.header().clone(), frames)
    }

    fn reads_as_canonical(text: impl AsRef<[u8]>) {
        let (want_header, want_frames) = read_all(CANONICAL.as_bytes());
        let (header, frames) = read_all(text.as_ref());
        assert_eq!(header.joints, want_header.joints);
        assert_eq!(header.channel_count, 9);
        assert_eq!(header.frame_time_s, Some(0.05));
        assert_eq!(header.declared_frames, Some(2.0));
        assert_eq!(frames, want_frames);
        assert_eq!(frames[1][8], -9.5);
        assert_eq!(header.joints[1].offset, [0.0, 10.25, 0.0]);
        assert_eq!(header.joints[2].name, "Spine_EndSite");
    }

    /// Trinity and GENEA 2020 write `End site`; others `end site`, `END SITE`.
    #[test]
    fn end_site_in_any_case() {
        for spelling in ["End site", "end site", "END SITE", "End   Site"] {
            reads_as_canonical(CANONICAL.replace("End Site", spelling));
        }
    }

    #[test]
    fn keywords_in_any_case() {
        let text = CANONICAL
            .replace("HIERARCHY", "Hierarchy")
            .replace("ROOT", "Root")
            .replace("JOINT", "joint")
            .replace("OFFSET", "Offset")
            .replace("CHANNELS", "channels")
            .replace("MOTION", "Motion")
            .replace("Zrotation Xrotation", "ZRotation XROTATION");
        reads_as_canonical(text);
    }

    #[test]
    fn frame_time_and_frames_labels_in_any_case_and_spacing() {
        for (frames, time) in [
            ("Frames: 2", "Frame time: 0.05"),
            ("FRAMES: 2", "FRAME TIME: 0.05"),
            ("Frames:2", "Frame Time:0.05"),
            ("Frames :\t2", "Frame Time :  0.05"),
            ("Frames:\t2", "Frame\tTime:\t0.05"),
            // pymo drops colons: a file without them reads there.
            ("Frames 2", "Frame Time 0.05"),
            ("Frames: 2.0", "Frame Time: 5e-2"),
            ("Frames: 2", "Frame Time: .05"),
        ] {
            let text = CANONICAL
                .replace("Frames: 2", frames)
                .replace("Frame Time: 0.05", time);
            reads_as_canonical(text);
        }
    }

    #[test]
    fn crlf_lines() {
        reads_as_canonical(CANONICAL.replace('\n', "\r\n"));
    }

    /// Classic Mac OS line ends; line numbers still count one per line.
    #[test]
    fn lone_cr_lines() {
        reads_as_canonical(CANONICAL.replace('\n', "\r"));
        let text = CANONICAL.replace('\n', "\r").replace("-7 -8 -9.5", "-7 -8");
        let mut r = reader(&text).unwrap();
        let mut v = [0.0; 9];
        r.read_frame(&mut v).unwrap();
        assert_eq!(
            r.read_frame(&mut v).unwrap_err().to_string(),
            "take.bvh:20: data line has 8 values, expected 9 (one per channel)"
        );
    }

    /// A `\r\n` split across two buffer fills is one line end.
    #[test]
    fn crlf_split_across_buffer_fills() {
        let text = CANONICAL.replace('\n', "\r\n");
        for capacity in [1, 2, 3, 7, 64] {
            let source = std::io::BufReader::with_capacity(capacity, text.as_bytes());
            let mut r = BvhReader::new(source, Path::new("take.bvh")).unwrap();
            let mut v = [0.0; 9];
            let mut count = 0;
            while r.read_frame(&mut v).unwrap() {
                count += 1;
            }
            assert_eq!((count, r.line_number()), (2, 20), "capacity {capacity}");
        }
    }

    /// Spaces for tabs, trailing blanks on keyword lines, blank lines in the
    /// hierarchy and between frames, blank lines at the end.
    #[test]
    fn spacing_blank_lines_and_trailing_whitespace() {
        let text = CANONICAL
            .replace('\t', "  ")
            .replace("Yrotation\n", "Yrotation   \n")
            .replace("MOTION\n", "MOTION  \n\n")
            .replace("{\n", "{\n\n")
            .replace("7 8 9\n", "7 8 9  \n\n \t\n")
            + "\n  \n\t\n";
        reads_as_canonical(text);
    }

    #[test]
    fn no_newline_after_the_last_frame() {
        reads_as_canonical(CANONICAL.trim_end());
    }

    #[test]
    fn byte_order_mark() {
        reads_as_canonical(format!("\u{feff}{CANONICAL}"));
    }

    /// `ROOT Hips {`: the brace on the joint's line.
    #[test]
    fn brace_on_the_joint_line() {
        reads_as_canonical(
            CANONICAL
                .replace("ROOT Hips\n{", "ROOT Hips {")
                .replace("JOINT Spine\n\t{", "JOINT Spine {")
                .replace("End Site\n\t\t{", "End Site {"),
        );
    }

    /// Numbers as exporters print them: exponents, signed zeros, a leading
    /// `+`, no digit before or after the point.
    #[test]
    fn number_spellings() {
        let text = CANONICAL
            .replace("OFFSET 0 10.25 0", "OFFSET -0 1.025e+01 0.000000e+00")
            .replace("1 2 3 4 5 6 7 8 9", "1.0 +2 3. 4e0 5E+00 6.000000 7 8 9")
            .replace("-7 -8 -9.5", "-7 -8 -.95e1");
        let (header, frames) = read_all(text.as_bytes());
        assert_eq!(header.joints[1].offset, [0.0, 10.25, 0.0]);
        assert!(header.joints[1].offset[0].is_sign_negative());
        assert_eq!(frames[0], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(frames[1][8], -9.5);
    }

    /// Joint names are taken whole, with namespaces (`mixamorig:Hips`) and
    /// inner spaces; a name that is not UTF-8 is read as Latin-1.
    #[test]
    fn joint_names_with_namespaces_spaces_and_latin1() {
        let text = CANONICAL
            .replace("ROOT Hips", "ROOT mixamorig:Hips")
            .replace("JOINT Spine", "JOINT Spine 01");
        let (header, _) = read_all(text.as_bytes());
        assert_eq!(header.joints[0].name, "mixamorig:Hips");
        assert_eq!(header.joints[1].name, "Spine 01");
        assert_eq!(header.joints[2].name, "Spine 01_EndSite");
        let mut bytes = CANONICAL
            .replace("JOINT Spine", "JOINT Sp\u{1}ne")
            .into_bytes();
        let at = bytes.iter().position(|&b| b == 1).unwrap();
        bytes[at] = 0xEF; // Latin-1 ï, not UTF-8 on its own
        let (header, frames) = read_all(&bytes);
        assert_eq!(header.joints[1].name, "Spïne");
        assert_eq!(frames.len(), 2);
    }

    /// Two `ROOT` hierarchies (a prop beside the body): both are read, their
    /// columns in file order.
    #[test]
    fn two_roots() {
        let text = CANONICAL.replace(
            "}\nMOTION",
            "}\nROOT Prop\n{\n\tOFFSET 0 0 30\n\tCHANNELS 3 Xposition Yposition Zposition\n\tEnd Site\n\t{\n\t\tOFFSET 0 0 1\n\t}\n}\nMOTION",
        )
        .replace("7 8 9\n", "7 8 9 10 11 12\n")
        .replace("-9.5\n", "-9.5 -10 -11 -12\n");
        let (header, frames) = read_all(text.as_bytes());
        assert_eq!(header.channel_count, 12);
        assert_eq!(header.joints[3].name, "Prop");
        assert_eq!(header.joints[3].parent, None);
        assert_eq!(header.joints[3].first_column, 9);
        assert_eq!(frames[1][9..], [-10.0, -11.0, -12.0]);
    }

    /// What stays an error: a misspelt keyword names its line and what was
    /// expected.
    #[test]
    fn a_misspelt_end_site_names_its_line() {
        let text = CANONICAL.replace("End Site", "End Sight");
        assert_eq!(
            reader(&text).err().unwrap().to_string(),
            "take.bvh:10: expected `Site`, found `Sight`"
        );
        let text = CANONICAL.replace("Frame Time: 0.05", "Frame Rate: 20");
        assert_eq!(
            reader(&text).err().unwrap().to_string(),
            "take.bvh:18: expected `Frame Time:`, found `Rate`"
        );
        let text = CANONICAL.replace("Frames: 2", "Frames: 2 frames");
        assert_eq!(
            reader(&text).err().unwrap().to_string(),
            "take.bvh:17: expected `the end of the line`, found `frames`"
        );
    }
}
