//! RIFF/WAVE audio: reading a file's samples mixed down to mono, reading
//! only its header facts, and writing the formats the corpora ship.
//!
//! The corpora ship WAV in several shapes: BEAT as PCM16, PCM24 or 32-bit
//! float at 16 kHz mono, SHOW and Streamer at 22 kHz (the SHOW demos
//! stereo), Trinity and ZEGGS at rates the header must tell. [`read_wav`]
//! accepts PCM16, PCM24, PCM32 and float32 at any rate and channel count, in
//! plain or `WAVE_FORMAT_EXTENSIBLE` headers, skipping `LIST`, `fact` and
//! other chunks (odd-sized ones with their pad byte) wherever they sit; it
//! mixes the channels down while it streams the data, so a stereo file
//! never sits in memory whole. Everything else is a [`WavError`] naming the
//! file, including MP3 data with a `.wav` name. [`wav_info`] reads only the
//! header facts. [`write_wav`] writes the same formats, with the optional
//! `LIST/INFO` chunk before `data` that real BEAT and SHOW files carry, to a
//! temporary file that is renamed into place.
//!
//! Samples are `f32`, nominally in [-1, 1]: integer PCM is divided by
//! 2^(bits-1), so full-scale negative is exactly -1.0 and int16 values
//! round-trip exactly through [`to_i16`].
//!
//! Why not the `hound` crate: it read the real samples, but it cannot write
//! a `LIST` chunk, always writes float and 24-bit as `WAVE_FORMAT_EXTENSIBLE`
//! (the corpora's files have plain 16-byte `fmt` chunks), fails on an
//! odd-sized chunk before `data` (it skips no pad byte), rejects a
//! truncated data chunk only while iterating and without sizes, and calls
//! an MP3-in-RIFF "bits per sample is 0". The RIFF layer is small enough to
//! own.
//!
//! Format reference: Microsoft "Multimedia Programming Interface and Data
//! Specifications 1.0" (RIFF, `LIST/INFO`, the pad byte) and
//! `WAVEFORMATEXTENSIBLE` (mmreg.h / ksmedia.h).

use std::fs::File;
use std::io::{self, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use crate::limits::limits;

const WAVE_FORMAT_PCM: u16 = 1;
const WAVE_FORMAT_IEEE_FLOAT: u16 = 3;
const WAVE_FORMAT_EXTENSIBLE: u16 = 0xFFFE;

/// Bytes 2..16 of every `KSDATAFORMAT_SUBTYPE_*` GUID whose first two bytes
/// are a plain format tag (`{0000xxxx-0000-0010-8000-00aa00389b71}`).
const SUBTYPE_GUID_TAIL: [u8; 14] = [
    0x00, 0x00, 0x00, 0x00, 0x10, 0x00, 0x80, 0x00, 0x00, 0xAA, 0x00, 0x38, 0x9B, 0x71,
];

/// A data chunk size some streaming writers leave when they cannot seek
/// back: "to the end of the file".
const STREAMED_SIZE: u32 = u32::MAX;

/// How many frames [`read_wav`] decodes per read.
const FRAMES_PER_READ: usize = 1 << 16;

/// How a WAV file stores its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SampleFormat {
    /// Signed 16-bit little-endian integers (format tag 1).
    Pcm16,
    /// Signed 24-bit little-endian integers, packed in 3 bytes (tag 1).
    Pcm24,
    /// Signed 32-bit little-endian integers (tag 1).
    Pcm32,
    /// IEEE 754 32-bit little-endian floats (tag 3).
    Float32,
}

impl SampleFormat {
    /// Bytes per sample of one channel.
    pub fn bytes(self) -> usize {
        match self {
            SampleFormat::Pcm16 => 2,
            SampleFormat::Pcm24 => 3,
            SampleFormat::Pcm32 | SampleFormat::Float32 => 4,
        }
    }

    fn tag(self) -> u16 {
        match self {
            SampleFormat::Float32 => WAVE_FORMAT_IEEE_FLOAT,
            _ => WAVE_FORMAT_PCM,
        }
    }
}

/// A decoded WAV file: its header facts and its samples mixed down to mono
/// by averaging the channels.
#[derive(Clone, Debug, PartialEq)]
pub struct WavFile {
    pub rate_hz: u32,
    pub channels: u16,
    pub format: SampleFormat,
    /// Frames (samples per channel) in the data chunk; `mono.len()`.
    pub frames: usize,
    pub mono: Vec<f32>,
}

/// A WAV file that cannot be read or written. Every error names the file.
#[derive(Debug, thiserror::Error)]
pub enum WavError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: io::Error,
    },
    #[error(
        "{}: MP3 audio, not a RIFF/WAVE file (it starts with {marker}); convert it to WAV first",
        path.display()
    )]
    Mp3 { path: PathBuf, marker: &'static str },
    #[error("{}: not a RIFF/WAVE file (starts with \"{found}\")", path.display())]
    NotWave { path: PathBuf, found: String },
    #[error("{}: {chunk} chunk declares {declared} bytes, file has {found}", path.display())]
    Truncated {
        path: PathBuf,
        chunk: String,
        declared: u64,
        found: u64,
    },
    #[error("{}: fmt chunk is {length} bytes, expected at least {min}", path.display())]
    FmtSize {
        path: PathBuf,
        length: u32,
        min: u32,
    },
    #[error(
        "{}: unsupported WAV format tag {tag} ({name}); PCM (1) and IEEE float (3) are read",
        path.display()
    )]
    FormatTag {
        path: PathBuf,
        tag: u16,
        name: &'static str,
    },
    #[error("{}: unsupported WAVE_FORMAT_EXTENSIBLE sub-format {guid}", path.display())]
    SubFormat { path: PathBuf, guid: String },
    #[error(
        "{}: unsupported {bits}-bit {kind} samples; PCM 16, 24, 32 and 32-bit float are read",
        path.display()
    )]
    SampleWidth {
        path: PathBuf,
        kind: &'static str,
        bits: u16,
    },
    #[error("{}: WAV header declares 0 channels", path.display())]
    ZeroChannels { path: PathBuf },
    #[error("{}: WAV header declares a sample rate of 0 Hz", path.display())]
    ZeroRate { path: PathBuf },
    #[error(
        "{}: block align is {found} bytes, expected {expected} for {channels} channels of {bits}-bit samples",
        path.display()
    )]
    BlockAlign {
        path: PathBuf,
        found: u16,
        expected: usize,
        channels: u16,
        bits: u16,
    },
    #[error("{}: data chunk comes before any fmt chunk", path.display())]
    DataBeforeFmt { path: PathBuf },
    #[error("{}: no data chunk", path.display())]
    NoData { path: PathBuf },
    #[error("{}: cannot write WAV: {what}", path.display())]
    Write { path: PathBuf, what: String },
    #[error("{}: {source}", path.display())]
    Limit {
        path: PathBuf,
        source: crate::limits::LimitError,
    },
    #[error("{}: sample {frame} (of the mono mix-down) is {value}, not a finite number", path.display())]
    NonFinite {
        path: PathBuf,
        frame: usize,
        value: f32,
    },
}

// ---------------------------------------------------------------------------
// reading

/// What a `fmt ` chunk says, once validated.
struct Fmt {
    channels: u16,
    rate_hz: u32,
    format: SampleFormat,
}

/// Reads a WAV file and mixes it down to mono by averaging its channels.
///
/// Accepts PCM16, PCM24, PCM32 and float32, any rate and channel count,
/// plain or `WAVE_FORMAT_EXTENSIBLE` headers, and any chunks before `data`.
/// A data size of 0xFFFFFFFF (a writer that could not seek back) means "to
/// the end of the file"; a partial last frame is dropped.
///
/// Errors: [`WavError::Mp3`] for MP3 data with a `.wav` name,
/// [`WavError::NotWave`], [`WavError::Truncated`] when a chunk declares
/// more bytes than the file holds, and the header errors
/// ([`WavError::FormatTag`], [`WavError::SampleWidth`],
/// [`WavError::ZeroChannels`], ...), each naming `path`;
/// [`WavError::Limit`] for a sample rate or duration outside the limits
/// (checked before any sample is read), and [`WavError::NonFinite`] for a
/// NaN or infinite float sample.
pub fn read_wav(path: &Path) -> Result<WavFile, WavError> {
    let (mut reader, fmt, data_len) = open_data(path)?;
    let io_error = |source| WavError::Io {
        path: path.to_path_buf(),
        source,
    };
    let block = fmt.channels as usize * fmt.format.bytes();
    let frames = (data_len / block as u64) as usize;
    let mut mono = Vec::with_capacity(frames);
    let mut buffer = vec![0u8; block * FRAMES_PER_READ];
    let mut left = frames * block;
    while left > 0 {
        let bytes = &mut buffer[..left.min(block * FRAMES_PER_READ)];
        reader.read_exact(bytes).map_err(io_error)?;
        let start = mono.len();
        mix_down(bytes, fmt.channels as usize, fmt.format, &mut mono);
        // Only float samples can be NaN or infinite; PCM never is.
        if let Some(k) = mono[start..].iter().position(|v| !v.is_finite()) {
            return Err(WavError::NonFinite {
                path: path.to_path_buf(),
                frame: start + k,
                value: mono[start + k],
            });
        }
        left -= bytes.len();
    }
    Ok(WavFile {
        rate_hz: fmt.rate_hz,
        channels: fmt.channels,
        format: fmt.format,
        frames,
        mono,
    })
}

/// A WAV file's header facts, read without its samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WavInfo {
    pub rate_hz: u32,
    pub channels: u16,
    pub format: SampleFormat,
    /// Frames (samples per channel) in the data chunk.
    pub frames: u64,
}

impl WavInfo {
    pub fn duration_s(&self) -> f64 {
        self.frames as f64 / self.rate_hz as f64
    }
}

/// Reads a WAV file's header and chunk sizes only, without its samples,
/// with the same checks and errors as [`read_wav`].
pub fn wav_info(path: &Path) -> Result<WavInfo, WavError> {
    let (_, fmt, data_len) = open_data(path)?;
    Ok(WavInfo {
        rate_hz: fmt.rate_hz,
        channels: fmt.channels,
        format: fmt.format,
        frames: data_len / (fmt.channels as u64 * fmt.format.bytes() as u64),
    })
}

/// Walks the RIFF chunks up to `data`: the reader positioned at the first
/// sample, the format, and the data length in bytes.
fn open_data(path: &Path) -> Result<(BufReader<File>, Fmt, u64), WavError> {
    let io_error = |source| WavError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(io_error)?;
    let file_len = file.metadata().map_err(io_error)?.len();
    let mut reader = BufReader::new(file);

    let mut riff = [0u8; 12];
    let got = read_up_to(&mut reader, &mut riff).map_err(io_error)?;
    check_riff(path, &riff[..got])?;

    let mut fmt: Option<Fmt> = None;
    let mut at = 12u64;
    let (fmt, data_len) = loop {
        let mut header = [0u8; 8];
        if read_up_to(&mut reader, &mut header).map_err(io_error)? < 8 {
            return Err(WavError::NoData {
                path: path.to_path_buf(),
            });
        }
        at += 8;
        let id = [header[0], header[1], header[2], header[3]];
        let declared = u32::from_le_bytes([header[4], header[5], header[6], header[7]]);
        let left = file_len.saturating_sub(at);
        if &id == b"data" {
            let Some(fmt) = fmt else {
                return Err(WavError::DataBeforeFmt {
                    path: path.to_path_buf(),
                });
            };
            let block = fmt.channels as u64 * fmt.format.bytes() as u64;
            let data_len = if declared == STREAMED_SIZE {
                left - left % block
            } else if declared as u64 > left {
                return Err(truncated(path, &id, declared, left));
            } else {
                declared as u64
            };
            let limit = |source| WavError::Limit {
                path: path.to_path_buf(),
                source,
            };
            let limits = limits();
            limits
                .check_sample_rate("the sample rate", fmt.rate_hz)
                .map_err(limit)?;
            let seconds = (data_len / block) as f64 / f64::from(fmt.rate_hz);
            limits.check_duration("the audio", seconds).map_err(limit)?;
            break (fmt, data_len);
        }
        if declared as u64 > left {
            return Err(truncated(path, &id, declared, left));
        }
        if &id == b"fmt " {
            fmt = Some(read_fmt(path, &mut reader, declared)?);
        } else {
            reader.seek_relative(declared as i64).map_err(io_error)?;
        }
        // RIFF pads an odd-sized chunk with a byte its size does not count
        // (missing when the chunk ends the file).
        let pad = declared as u64 & 1;
        if pad == 1 && (declared as u64) < left {
            reader.seek_relative(1).map_err(io_error)?;
        }
        at += declared as u64 + pad;
    };
    Ok((reader, fmt, data_len))
}

/// Reads into `buf` until it is full or the file ends; returns the count.
fn read_up_to(reader: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

fn truncated(path: &Path, id: &[u8; 4], declared: u32, found: u64) -> WavError {
    WavError::Truncated {
        path: path.to_path_buf(),
        chunk: id.escape_ascii().to_string(),
        declared: declared as u64,
        found,
    }
}

/// Checks the 12-byte `RIFF....WAVE` preamble, naming MP3 data apart.
fn check_riff(path: &Path, start: &[u8]) -> Result<(), WavError> {
    if start.len() == 12 && &start[..4] == b"RIFF" && &start[8..] == b"WAVE" {
        return Ok(());
    }
    let marker = if start.starts_with(b"ID3") {
        Some("an ID3 tag")
    } else if start.len() >= 2 && start[0] == 0xFF && start[1] & 0xE0 == 0xE0 {
        // The 11-bit frame sync of an MPEG audio frame.
        Some("an MPEG audio frame header")
    } else {
        None
    };
    Err(match marker {
        Some(marker) => WavError::Mp3 {
            path: path.to_path_buf(),
            marker,
        },
        None => WavError::NotWave {
            path: path.to_path_buf(),
            found: start.escape_ascii().to_string(),
        },
    })
}

/// Reads and validates a `fmt ` chunk of `length` bytes (its pad byte is
/// the caller's).
fn read_fmt(path: &Path, reader: &mut BufReader<File>, length: u32) -> Result<Fmt, WavError> {
    let path_buf = || path.to_path_buf();
    if length < 16 {
        return Err(WavError::FmtSize {
            path: path_buf(),
            length,
            min: 16,
        });
    }
    // WAVEFORMATEXTENSIBLE is 40 bytes; anything beyond is skipped.
    let mut fmt = [0u8; 40];
    let kept = (length as usize).min(fmt.len());
    let io_error = |source| WavError::Io {
        path: path_buf(),
        source,
    };
    reader.read_exact(&mut fmt[..kept]).map_err(io_error)?;
    reader
        .seek_relative(length as i64 - kept as i64)
        .map_err(io_error)?;
    let u16_at = |i: usize| u16::from_le_bytes([fmt[i], fmt[i + 1]]);
    let mut tag = u16_at(0);
    let channels = u16_at(2);
    let rate_hz = u32::from_le_bytes([fmt[4], fmt[5], fmt[6], fmt[7]]);
    let block_align = u16_at(12);
    let bits = u16_at(14);

    if tag == WAVE_FORMAT_EXTENSIBLE {
        if length < 40 {
            return Err(WavError::FmtSize {
                path: path_buf(),
                length,
                min: 40,
            });
        }
        // Bytes 18..24 hold cbSize, the valid bits and the channel mask;
        // the valid bits may be fewer than the container's, but samples are
        // left-justified, so decoding the whole container is right.
        if fmt[26..40] != SUBTYPE_GUID_TAIL {
            return Err(WavError::SubFormat {
                path: path_buf(),
                guid: guid_string(&fmt[24..40]),
            });
        }
        tag = u16_at(24);
    }
    let format = match (tag, bits) {
        (WAVE_FORMAT_PCM, 16) => SampleFormat::Pcm16,
        (WAVE_FORMAT_PCM, 24) => SampleFormat::Pcm24,
        (WAVE_FORMAT_PCM, 32) => SampleFormat::Pcm32,
        (WAVE_FORMAT_IEEE_FLOAT, 32) => SampleFormat::Float32,
        (WAVE_FORMAT_PCM | WAVE_FORMAT_IEEE_FLOAT, bits) => {
            return Err(WavError::SampleWidth {
                path: path_buf(),
                kind: if tag == WAVE_FORMAT_PCM {
                    "PCM"
                } else {
                    "IEEE float"
                },
                bits,
            })
        }
        (tag, _) => {
            return Err(WavError::FormatTag {
                path: path_buf(),
                tag,
                name: format_tag_name(tag),
            })
        }
    };
    if channels == 0 {
        return Err(WavError::ZeroChannels { path: path_buf() });
    }
    if rate_hz == 0 {
        return Err(WavError::ZeroRate { path: path_buf() });
    }
    let expected = channels as usize * format.bytes();
    if block_align as usize != expected {
        return Err(WavError::BlockAlign {
            path: path_buf(),
            found: block_align,
            expected,
            channels,
            bits,
        });
    }
    Ok(Fmt {
        channels,
        rate_hz,
        format,
    })
}

/// Names the format tags met in the wild (mmreg.h), so an error says what
/// the file is.
fn format_tag_name(tag: u16) -> &'static str {
    match tag {
        0x0002 => "Microsoft ADPCM",
        0x0006 => "A-law",
        0x0007 => "mu-law",
        0x0011 => "IMA ADPCM",
        0x0031 => "GSM 6.10",
        0x0050 => "MPEG",
        0x0055 => "MP3",
        0x0160..=0x0163 => "Windows Media Audio",
        0x00FF | 0x1610 => "AAC",
        0xF1AC => "FLAC",
        _ => "unknown",
    }
}

/// Formats a GUID stored little-endian as in mmreg.h.
fn guid_string(b: &[u8]) -> String {
    format!(
        "{{{:08x}-{:04x}-{:04x}-{}-{}}}",
        u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        u16::from_le_bytes([b[4], b[5]]),
        u16::from_le_bytes([b[6], b[7]]),
        hex(&b[8..10]),
        hex(&b[10..16]),
    )
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Decodes whole frames of `bytes` and appends each frame's channel mean.
fn mix_down(bytes: &[u8], channels: usize, format: SampleFormat, out: &mut Vec<f32>) {
    // Integer PCM divides by 2^(bits-1). PCM24 is shifted into the top of
    // an i32 so one scale serves it and PCM32; both are exact in f32 for
    // 24-bit values.
    match format {
        SampleFormat::Pcm16 => mix(
            bytes,
            channels,
            |b: &[u8; 2]| i16::from_le_bytes(*b) as f32 / 32_768.0,
            out,
        ),
        SampleFormat::Pcm24 => mix(
            bytes,
            channels,
            |b: &[u8; 3]| i32::from_le_bytes([0, b[0], b[1], b[2]]) as f32 / 2_147_483_648.0,
            out,
        ),
        SampleFormat::Pcm32 => mix(
            bytes,
            channels,
            |b: &[u8; 4]| i32::from_le_bytes(*b) as f32 / 2_147_483_648.0,
            out,
        ),
        SampleFormat::Float32 => mix(bytes, channels, |b: &[u8; 4]| f32::from_le_bytes(*b), out),
    }
}

fn mix<const WIDTH: usize>(
    bytes: &[u8],
    channels: usize,
    sample: impl Fn(&[u8; WIDTH]) -> f32,
    out: &mut Vec<f32>,
) {
    let decode = |b: &[u8]| sample(b.try_into().expect("chunks_exact yields WIDTH bytes"));
    if channels == 1 {
        out.extend(bytes.chunks_exact(WIDTH).map(decode));
        return;
    }
    out.extend(
        bytes
            .chunks_exact(channels * WIDTH)
            .map(|frame| frame.chunks_exact(WIDTH).map(decode).sum::<f32>() / channels as f32),
    );
}

// ---------------------------------------------------------------------------
// quantising

/// Converts samples to int16 as [`write_wav`] stores PCM16: x·32768,
/// rounded half away from zero and clamped to [-32768, 32767]; NaN becomes 0.
pub fn to_i16(samples: &[f32]) -> Vec<i16> {
    samples
        .iter()
        .map(|&x| quantise(x, 32_768.0) as i16)
        .collect()
}

/// x·scale rounded half away from zero and clamped to the signed range of
/// `scale` = 2^(bits-1). In f64, x·scale and x·scale ± 0.5 are exact (an
/// f32 has 24 significant bits; with a fraction, |x·scale| < 2^24), so
/// truncating the shifted value rounds exactly, without a libm `round`
/// call (which was 2.5 % of a build).
fn quantise(x: f32, scale: f64) -> i64 {
    let v = x as f64 * scale;
    // `as` truncates toward zero and maps NaN to 0.
    ((v + 0.5f64.copysign(v)) as i64).clamp(-scale as i64, scale as i64 - 1)
}

// ---------------------------------------------------------------------------
// writing

/// Writes `interleaved` samples (frame after frame, `channels` per frame)
/// as a WAV file in `format`, with an optional `LIST/INFO` chunk of
/// `(id, text)` pairs (ids of four ASCII letters or digits such as `ISFT`)
/// placed before the `data` chunk, as in the real BEAT and SHOW files.
///
/// Mono and stereo get the plain 16-byte `fmt` chunk the corpora's files
/// have; more channels get `WAVE_FORMAT_EXTENSIBLE`, which the format
/// requires. Integer formats quantise x·2^(bits-1), rounded and clamped.
/// The file is written under a temporary name beside `path` and renamed
/// into place, so a failed write leaves no partial file.
///
/// Errors: [`WavError::Write`] for 0 channels, a rate of 0 Hz, a sample
/// count that is not a whole number of frames, a bad `LIST` entry or data
/// over the 4 GiB RIFF limit; [`WavError::Io`].
pub fn write_wav(
    path: &Path,
    rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    interleaved: &[f32],
    list_chunk: Option<&[(&str, &str)]>,
) -> Result<(), WavError> {
    let refuse = |what: String| WavError::Write {
        path: path.to_path_buf(),
        what,
    };
    if channels == 0 {
        return Err(refuse("0 channels".into()));
    }
    if rate_hz == 0 {
        return Err(refuse("a sample rate of 0 Hz".into()));
    }
    if !interleaved.len().is_multiple_of(channels as usize) {
        return Err(refuse(format!(
            "{} samples are not a whole number of {channels}-channel frames",
            interleaved.len()
        )));
    }
    let block = channels as usize * format.bytes();
    let block_align = u16::try_from(block)
        .map_err(|_| refuse(format!("{channels} channels make a frame over 65535 bytes")))?;
    let byte_rate = rate_hz
        .checked_mul(block_align as u32)
        .ok_or_else(|| refuse(format!("{rate_hz} Hz overflows the byte rate")))?;

    let bits = 8 * format.bytes() as u16;
    let mut fmt = Vec::with_capacity(40);
    let extensible = channels > 2;
    let tag = if extensible {
        WAVE_FORMAT_EXTENSIBLE
    } else {
        format.tag()
    };
    fmt.extend(tag.to_le_bytes());
    fmt.extend(channels.to_le_bytes());
    fmt.extend(rate_hz.to_le_bytes());
    fmt.extend(byte_rate.to_le_bytes());
    fmt.extend(block_align.to_le_bytes());
    fmt.extend(bits.to_le_bytes());
    if extensible {
        fmt.extend(22u16.to_le_bytes()); // cbSize
        fmt.extend(bits.to_le_bytes()); // valid bits
        fmt.extend(0u32.to_le_bytes()); // channel mask: no speaker positions
        fmt.extend(format.tag().to_le_bytes());
        fmt.extend(SUBTYPE_GUID_TAIL);
    }
    let list = list_chunk.map(info_chunk).transpose().map_err(refuse)?;

    let data_len = interleaved.len() as u64 * format.bytes() as u64;
    let padded = |len: u64| 8 + len + (len & 1);
    let riff_len = 4
        + padded(fmt.len() as u64)
        + list.as_ref().map_or(0, |l| padded(l.len() as u64))
        + padded(data_len);
    let riff_len = u32::try_from(riff_len)
        .map_err(|_| refuse(format!("{data_len} data bytes exceed the 4 GiB RIFF limit")))?;

    let io_error = |source| WavError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut temp = crate::atomic::temp_beside(path).map_err(io_error)?;
    {
        let mut out = BufWriter::new(temp.as_file_mut());
        out.write_all(b"RIFF").map_err(io_error)?;
        out.write_all(&riff_len.to_le_bytes()).map_err(io_error)?;
        out.write_all(b"WAVE").map_err(io_error)?;
        write_chunk(&mut out, b"fmt ", &fmt).map_err(io_error)?;
        if let Some(list) = &list {
            write_chunk(&mut out, b"LIST", list).map_err(io_error)?;
        }
        out.write_all(b"data").map_err(io_error)?;
        out.write_all(&(data_len as u32).to_le_bytes())
            .map_err(io_error)?;
        for &x in interleaved {
            let result = match format {
                SampleFormat::Pcm16 => out.write_all(&(quantise(x, 32_768.0) as i16).to_le_bytes()),
                SampleFormat::Pcm24 => {
                    out.write_all(&(quantise(x, 8_388_608.0) as i32).to_le_bytes()[..3])
                }
                SampleFormat::Pcm32 => {
                    out.write_all(&(quantise(x, 2_147_483_648.0) as i32).to_le_bytes())
                }
                SampleFormat::Float32 => out.write_all(&x.to_le_bytes()),
            };
            result.map_err(io_error)?;
        }
        if data_len % 2 == 1 {
            out.write_all(&[0]).map_err(io_error)?;
        }
        out.flush().map_err(io_error)?;
    }
    temp.persist(path).map_err(|e| io_error(e.error))?;
    Ok(())
}

/// The body of a `LIST` chunk of type `INFO`: each entry is an id, a size
/// and NUL-terminated text, padded to an even size.
fn info_chunk(entries: &[(&str, &str)]) -> Result<Vec<u8>, String> {
    let mut body = b"INFO".to_vec();
    for &(id, text) in entries {
        if id.len() != 4 || !id.bytes().all(|b| b.is_ascii_alphanumeric()) {
            return Err(format!(
                "LIST/INFO id {id:?} is not four ASCII letters or digits"
            ));
        }
        if text.contains('\0') {
            return Err(format!("LIST/INFO {id} text contains a NUL byte"));
        }
        let len = text.len() + 1;
        body.extend(id.as_bytes());
        body.extend((len as u32).to_le_bytes());
        body.extend(text.as_bytes());
        body.push(0);
        if len % 2 == 1 {
            body.push(0);
        }
    }
    Ok(body)
}

fn write_chunk(out: &mut impl Write, id: &[u8; 4], body: &[u8]) -> io::Result<()> {
    out.write_all(id)?;
    out.write_all(&(body.len() as u32).to_le_bytes())?;
    out.write_all(body)?;
    if body.len() % 2 == 1 {
        out.write_all(&[0])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use gestadapt_testkit::shared;

    /// Chunk ids of a RIFF file, in order.
    fn chunk_ids(bytes: &[u8]) -> Vec<String> {
        let mut ids = Vec::new();
        let mut at = 12;
        while at + 8 <= bytes.len() {
            ids.push(bytes[at..at + 4].escape_ascii().to_string());
            let len = u32::from_le_bytes(bytes[at + 4..at + 8].try_into().unwrap()) as usize;
            at += 8 + len + (len & 1);
        }
        ids
    }

    // Hand-built fixtures for what write_wav does not write.

    fn chunk(id: &[u8; 4], body: &[u8]) -> Vec<u8> {
        let mut out = id.to_vec();
        out.extend((body.len() as u32).to_le_bytes());
        out.extend(body);
        if body.len() % 2 == 1 {
            out.push(0);
        }
        out
    }

    fn fmt_body(tag: u16, channels: u16, rate_hz: u32, bits: u16) -> Vec<u8> {
        let block = channels * bits / 8;
        let mut body = Vec::new();
        body.extend(tag.to_le_bytes());
        body.extend(channels.to_le_bytes());
        body.extend(rate_hz.to_le_bytes());
        body.extend((rate_hz * block as u32).to_le_bytes());
        body.extend(block.to_le_bytes());
        body.extend(bits.to_le_bytes());
        body
    }

    fn extensible_body(tag: u16, channels: u16, rate_hz: u32, bits: u16, valid: u16) -> Vec<u8> {
        let mut body = fmt_body(WAVE_FORMAT_EXTENSIBLE, channels, rate_hz, bits);
        body.extend(22u16.to_le_bytes());
        body.extend(valid.to_le_bytes());
        body.extend(4u32.to_le_bytes());
        body.extend(tag.to_le_bytes());
        body.extend(SUBTYPE_GUID_TAIL);
        body
    }

    fn riff(chunks: &[Vec<u8>]) -> Vec<u8> {
        let body = chunks.concat();
        let mut out = b"RIFF".to_vec();
        out.extend((body.len() as u32 + 4).to_le_bytes());
        out.extend(b"WAVE");
        out.extend(body);
        out
    }

    fn pcm16_bytes(values: &[i16]) -> Vec<u8> {
        values.iter().flat_map(|v| v.to_le_bytes()).collect()
    }

    fn fixture(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    fn read_error(path: &Path) -> String {
        read_wav(path).unwrap_err().to_string()
    }

    const LIST: &[(&str, &str)] = &[("ISFT", "Lavf58.76.100"), ("INAM", "take 1")];

    /// What reading back `x` written in `format` gives: the quantised value
    /// over 2^(bits-1), or `x` itself for float.
    fn stored(x: f32, format: SampleFormat) -> f32 {
        match format {
            SampleFormat::Pcm16 => quantise(x, 32_768.0) as f32 / 32_768.0,
            SampleFormat::Pcm24 => (quantise(x, 8_388_608.0) << 8) as i32 as f32 / 2_147_483_648.0,
            SampleFormat::Pcm32 => quantise(x, 2_147_483_648.0) as i32 as f32 / 2_147_483_648.0,
            SampleFormat::Float32 => x,
        }
    }

    /// Real BEAT files, one float and one PCM16: their header facts, every
    /// sample inside [-1, 1], and the header-only read agreeing.
    #[test]
    fn real_beat_samples_read_with_their_header_facts() {
        for (relative, format, frames) in [
            (
                "samples/beat/2_scott_0_1_1.wav",
                SampleFormat::Float32,
                1_025_558,
            ),
            (
                "samples/beat/2_scott_0_3_3.wav",
                SampleFormat::Pcm16,
                1_088_000,
            ),
        ] {
            let Some(path) = shared("real_beat_samples_read_with_their_header_facts", relative)
            else {
                return;
            };
            let wav = read_wav(&path).unwrap();
            assert_eq!(
                (wav.rate_hz, wav.channels, wav.format, wav.frames),
                (16_000, 1, format, frames)
            );
            assert_eq!(wav.mono.len(), frames);
            assert!(
                wav.mono.iter().all(|x| (-1.0..=1.0).contains(x)),
                "{relative}: a sample outside [-1, 1]"
            );
            let info = wav_info(&path).unwrap();
            assert_eq!(
                (info.rate_hz, info.channels, info.format, info.frames),
                (16_000, 1, format, frames as u64),
                "{relative}: header-only read"
            );
        }
    }

    #[test]
    fn every_format_reads_back_what_was_written() {
        let dir = tempfile::tempdir().unwrap();
        // A length that is odd, so PCM24 mono needs a pad byte; values that
        // cover full scale, beyond it (clamped) and fractions of a step.
        let frames = 301;
        for format in [
            SampleFormat::Pcm16,
            SampleFormat::Pcm24,
            SampleFormat::Pcm32,
            SampleFormat::Float32,
        ] {
            for channels in [1u16, 2] {
                for list in [None, Some(LIST)] {
                    let name = format!("{format:?}-{channels}-{}.wav", list.is_some());
                    let path = dir.path().join(&name);
                    let signal: Vec<f32> = (0..frames * channels as usize)
                        .map(|i| ((i as f32 * 0.37).sin() * 1.1).clamp(-1.05, 1.0))
                        .collect();
                    write_wav(&path, 22_050, channels, format, &signal, list).unwrap();
                    let bytes = std::fs::read(&path).unwrap();
                    match list {
                        Some(_) => {
                            assert_eq!(chunk_ids(&bytes), ["fmt ", "LIST", "data"], "{name}")
                        }
                        None => assert_eq!(chunk_ids(&bytes), ["fmt ", "data"], "{name}"),
                    }
                    let wav = read_wav(&path).unwrap();
                    assert_eq!(
                        (wav.rate_hz, wav.channels, wav.format, wav.frames),
                        (22_050, channels, format, frames),
                        "{name}"
                    );
                    let info = wav_info(&path).unwrap();
                    assert_eq!(
                        (info.rate_hz, info.channels, info.format, info.frames),
                        (22_050, channels, format, frames as u64),
                        "{name}: header-only read"
                    );
                    let expected: Vec<f32> = signal
                        .chunks(channels as usize)
                        .map(|frame| {
                            frame.iter().map(|&x| stored(x, format)).sum::<f32>() / channels as f32
                        })
                        .collect();
                    assert_eq!(wav.mono, expected, "{name}");
                }
            }
        }
    }

    /// A 1 Hz WAV (which would resample to gigabytes at 16 kHz), a 1 MHz
    /// one and a NaN float sample are refused before or while reading,
    /// each naming the file and the value. (The duration limit needs a
    /// file hours long; the command-line tests lower it with `--limit`.)
    #[test]
    fn sample_rates_outside_the_limits_and_non_finite_samples_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let samples = chunk(b"data", &pcm16_bytes(&[1, 2, 3, 4]));
        let slow = fixture(
            d,
            "slow.wav",
            &riff(&[chunk(b"fmt ", &fmt_body(1, 1, 1, 16)), samples.clone()]),
        );
        let message = read_error(&slow);
        assert!(
            message.starts_with(&format!(
                "{}: the sample rate is 1 Hz, below the limit min_sample_rate = 4000",
                slow.display()
            )),
            "{message}"
        );
        assert_eq!(
            wav_info(&slow).unwrap_err().to_string(),
            message,
            "header-only read"
        );
        let fast = fixture(
            d,
            "fast.wav",
            &riff(&[chunk(b"fmt ", &fmt_body(1, 1, 1_000_000, 16)), samples]),
        );
        assert!(read_error(&fast)
            .contains("the sample rate is 1000000 Hz, above the limit max_sample_rate = 384000"));
        let path = d.join("nan.wav");
        write_wav(
            &path,
            16_000,
            1,
            SampleFormat::Float32,
            &[0.0, 0.5, f32::NAN, 0.25],
            None,
        )
        .unwrap();
        assert_eq!(
            read_error(&path),
            format!(
                "{}: sample 2 (of the mono mix-down) is NaN, not a finite number",
                path.display()
            )
        );
        write_wav(
            &path,
            16_000,
            2,
            SampleFormat::Float32,
            &[0.0, 0.5, 0.1, f32::INFINITY],
            None,
        )
        .unwrap();
        assert!(read_error(&path)
            .ends_with("sample 1 (of the mono mix-down) is inf, not a finite number"));
    }

    #[test]
    fn bad_input_is_named_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let fmt16 = chunk(b"fmt ", &fmt_body(1, 1, 16_000, 16));
        let data4 = chunk(b"data", &pcm16_bytes(&[1, 2, 3, 4]));
        let cases: Vec<(&str, Vec<u8>, String)> = vec![
            ("text.wav", b"hello world!\n".to_vec(), r#"not a RIFF/WAVE file (starts with "hello world!")"#.into()),
            ("short.wav", b"RIFF".to_vec(), r#"not a RIFF/WAVE file (starts with "RIFF")"#.into()),
            ("empty.wav", Vec::new(), r#"not a RIFF/WAVE file (starts with "")"#.into()),
            (
                "id3.wav",
                b"ID3\x04\x00\x00\x00\x00\x00\x21\xff\xfb\x90\x64".to_vec(),
                "MP3 audio, not a RIFF/WAVE file (it starts with an ID3 tag); convert it to WAV first".into(),
            ),
            (
                "mpeg.wav",
                b"\xff\xfb\x90\x64\x00\x00\x00\x00\x00\x00\x00\x00".to_vec(),
                "MP3 audio, not a RIFF/WAVE file (it starts with an MPEG audio frame header); convert it to WAV first".into(),
            ),
            (
                "avi.wav",
                b"RIFF\x04\x00\x00\x00AVI ".to_vec(),
                r#"not a RIFF/WAVE file (starts with "RIFF\x04\x00\x00\x00AVI ")"#.into(),
            ),
            (
                "truncated.wav",
                {
                    let mut bytes = riff(&[fmt16.clone(), b"data".to_vec(), 2000u32.to_le_bytes().to_vec()]);
                    bytes.extend(vec![0u8; 1000]);
                    bytes
                },
                "data chunk declares 2000 bytes, file has 1000".into(),
            ),
            (
                "truncated-list.wav",
                riff(&[fmt16.clone(), b"LIST".to_vec(), 64u32.to_le_bytes().to_vec(), b"INFO".to_vec()]),
                "LIST chunk declares 64 bytes, file has 4".into(),
            ),
            (
                "zero-channels.wav",
                riff(&[chunk(b"fmt ", &fmt_body(1, 0, 16_000, 16)), data4.clone()]),
                "WAV header declares 0 channels".into(),
            ),
            (
                "zero-rate.wav",
                riff(&[chunk(b"fmt ", &fmt_body(1, 1, 0, 16)), data4.clone()]),
                "WAV header declares a sample rate of 0 Hz".into(),
            ),
            (
                "mp3-in-riff.wav",
                riff(&[chunk(b"fmt ", &fmt_body(0x55, 1, 16_000, 0)), data4.clone()]),
                "unsupported WAV format tag 85 (MP3); PCM (1) and IEEE float (3) are read".into(),
            ),
            (
                "alaw.wav",
                riff(&[chunk(b"fmt ", &fmt_body(6, 1, 8_000, 8)), data4.clone()]),
                "unsupported WAV format tag 6 (A-law); PCM (1) and IEEE float (3) are read".into(),
            ),
            (
                "pcm8.wav",
                riff(&[chunk(b"fmt ", &fmt_body(1, 1, 16_000, 8)), data4.clone()]),
                "unsupported 8-bit PCM samples; PCM 16, 24, 32 and 32-bit float are read".into(),
            ),
            (
                "float64.wav",
                riff(&[chunk(b"fmt ", &fmt_body(3, 1, 16_000, 64)), data4.clone()]),
                "unsupported 64-bit IEEE float samples; PCM 16, 24, 32 and 32-bit float are read".into(),
            ),
            (
                "ambisonic.wav",
                {
                    let mut body = extensible_body(1, 4, 48_000, 16, 16);
                    // KSDATAFORMAT_SUBTYPE_AMBISONIC_B_FORMAT_PCM, stored little-endian.
                    body[26..40].copy_from_slice(&[0x00, 0x00, 0x21, 0x07, 0xd3, 0x11, 0x86, 0x44, 0xc8, 0xc1, 0xca, 0x00, 0x00, 0x00]);
                    riff(&[chunk(b"fmt ", &body), data4.clone()])
                },
                "unsupported WAVE_FORMAT_EXTENSIBLE sub-format {00000001-0721-11d3-8644-c8c1ca000000}".into(),
            ),
            (
                "short-fmt.wav",
                riff(&[chunk(b"fmt ", &fmt_body(1, 1, 16_000, 16)[..14]), data4.clone()]),
                "fmt chunk is 14 bytes, expected at least 16".into(),
            ),
            (
                "short-extensible.wav",
                riff(&[chunk(b"fmt ", &fmt_body(WAVE_FORMAT_EXTENSIBLE, 1, 16_000, 16)), data4.clone()]),
                "fmt chunk is 16 bytes, expected at least 40".into(),
            ),
            (
                "block-align.wav",
                {
                    let mut body = fmt_body(1, 2, 16_000, 16);
                    body[12] = 2;
                    riff(&[chunk(b"fmt ", &body), data4.clone()])
                },
                "block align is 2 bytes, expected 4 for 2 channels of 16-bit samples".into(),
            ),
            ("data-first.wav", riff(&[data4.clone(), fmt16.clone()]), "data chunk comes before any fmt chunk".into()),
            ("no-data.wav", riff(std::slice::from_ref(&fmt16)), "no data chunk".into()),
        ];
        for (name, bytes, message) in cases {
            let path = fixture(d, name, &bytes);
            assert_eq!(
                read_error(&path),
                format!("{}: {message}", path.display()),
                "{name}"
            );
        }
        let missing = d.join("missing.wav");
        assert!(read_error(&missing).starts_with(&format!("{}: ", missing.display())));
    }

    #[test]
    fn tolerated_oddities_read_correctly() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let fmt16 = chunk(b"fmt ", &fmt_body(1, 1, 16_000, 16));
        let values = [1000i16, -2000, 3000, -32768, 32767];
        let expected: Vec<f32> = values.iter().map(|&v| v as f32 / 32_768.0).collect();
        let data = chunk(b"data", &pcm16_bytes(&values));

        // An odd-sized LIST chunk before data, with its pad byte (hound 3.5
        // fails here), and chunks after data.
        let list = chunk(
            b"LIST",
            b"INFOISFT\x06\x00\x00\x00Lavf5\x00ICMT\x01\x00\x00\x00\x00",
        );
        assert_eq!(list.len() % 2, 0);
        let path = fixture(
            d,
            "odd-list.wav",
            &riff(&[fmt16.clone(), list, data.clone(), chunk(b"id3 ", b"xyz")]),
        );
        assert_eq!(read_wav(&path).unwrap().mono, expected);

        // A chunk before fmt and a streamed (0xFFFFFFFF) data size with a
        // partial last frame.
        let mut streamed = riff(&[chunk(b"JUNK", &[0; 28]), fmt16.clone(), data.clone()]);
        let data_at = streamed.len() - data.len();
        streamed[data_at + 4..data_at + 8].copy_from_slice(&u32::MAX.to_le_bytes());
        streamed.push(0x7f); // half a frame
        let path = fixture(d, "streamed.wav", &streamed);
        assert_eq!(read_wav(&path).unwrap().mono, expected);

        // WAVE_FORMAT_EXTENSIBLE PCM24 (20 valid bits) with a fact chunk.
        let pcm24: Vec<u8> = [0x10_0000i32, -0x10_0000, 0x7F_FFF0, -0x80_0000]
            .iter()
            .flat_map(|v| v.to_le_bytes()[..3].to_vec())
            .collect();
        let path = fixture(
            d,
            "extensible24.wav",
            &riff(&[
                chunk(b"fmt ", &extensible_body(1, 2, 48_000, 24, 20)),
                chunk(b"fact", &2u32.to_le_bytes()),
                chunk(b"data", &pcm24),
            ]),
        );
        let wav = read_wav(&path).unwrap();
        assert_eq!(
            (wav.rate_hz, wav.channels, wav.format, wav.frames),
            (48_000, 2, SampleFormat::Pcm24, 2)
        );
        assert_eq!(
            wav.mono,
            [0.0, (0x7F_FFF0 as f32 - 8_388_608.0) / 2.0 / 8_388_608.0]
        );

        // WAVE_FORMAT_EXTENSIBLE float, 18-byte-extended: extra fmt bytes skipped.
        let mut body = extensible_body(3, 1, 22_050, 32, 32);
        body.extend([0xAB, 0xCD]);
        let floats: Vec<u8> = [0.5f32, -0.25]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let path = fixture(
            d,
            "extensible-float.wav",
            &riff(&[chunk(b"fmt ", &body), chunk(b"data", &floats)]),
        );
        let wav = read_wav(&path).unwrap();
        assert_eq!(
            (wav.format, wav.mono.as_slice()),
            (SampleFormat::Float32, &[0.5f32, -0.25][..])
        );
    }

    #[test]
    fn any_channel_count_mixes_to_the_mean() {
        let dir = tempfile::tempdir().unwrap();
        for channels in [3u16, 6] {
            // Frame k holds k/100 + c/1000 on channel c; the mean is
            // k/100 + (channels-1)/2000.
            let frames = 50;
            let interleaved: Vec<f32> = (0..frames)
                .flat_map(|k| (0..channels).map(move |c| k as f32 / 100.0 + c as f32 / 1000.0))
                .collect();
            let path = dir.path().join(format!("{channels}ch.wav"));
            write_wav(
                &path,
                44_100,
                channels,
                SampleFormat::Float32,
                &interleaved,
                None,
            )
            .unwrap();
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(
                u16::from_le_bytes([bytes[20], bytes[21]]),
                WAVE_FORMAT_EXTENSIBLE
            );
            let wav = read_wav(&path).unwrap();
            assert_eq!((wav.channels, wav.frames), (channels, frames));
            for (k, &x) in wav.mono.iter().enumerate() {
                let mean = k as f64 / 100.0 + (channels - 1) as f64 / 2000.0;
                assert!(
                    (x as f64 - mean).abs() < 1e-6,
                    "{channels} channels, frame {k}: {x} vs {mean}"
                );
            }
        }
    }

    #[test]
    fn writing_pads_odd_chunks_and_refuses_bad_arguments() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("odd.wav");
        // 3 PCM24 mono frames are 9 data bytes: one pad byte follows; the
        // LIST text "abcd" + NUL is 5 bytes: one pad byte too.
        write_wav(
            &path,
            16_000,
            1,
            SampleFormat::Pcm24,
            &[0.5, -0.5, 1.0],
            Some(&[("ICMT", "abcd")]),
        )
        .unwrap();
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(chunk_ids(&bytes), ["fmt ", "LIST", "data"]);
        assert_eq!(bytes.len() % 2, 0);
        assert_eq!(
            u32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize,
            bytes.len() - 8
        );
        assert_eq!(
            &bytes[bytes.len() - 10..],
            [0x00, 0x00, 0x40, 0x00, 0x00, 0xC0, 0xFF, 0xFF, 0x7F, 0x00]
        );
        let wav = read_wav(&path).unwrap();
        assert_eq!(wav.mono, [0.5, -0.5, 8_388_607.0 / 8_388_608.0]);

        // Overwriting replaces the file and leaves no temporary behind.
        write_wav(&path, 16_000, 1, SampleFormat::Pcm16, &[0.25], None).unwrap();
        assert_eq!(read_wav(&path).unwrap().mono, [0.25]);
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["odd.wav"]);

        let refused = |channels, rate_hz, samples: &[f32], list: Option<&[(&str, &str)]>| {
            let bad = dir.path().join("bad.wav");
            let error =
                write_wav(&bad, rate_hz, channels, SampleFormat::Pcm16, samples, list).unwrap_err();
            assert!(!bad.exists(), "a refused write left a file");
            error
                .to_string()
                .replace(&format!("{}: ", bad.display()), "")
        };
        assert_eq!(
            refused(0, 16_000, &[0.0], None),
            "cannot write WAV: 0 channels"
        );
        assert_eq!(
            refused(1, 0, &[0.0], None),
            "cannot write WAV: a sample rate of 0 Hz"
        );
        assert_eq!(
            refused(2, 16_000, &[0.0; 3], None),
            "cannot write WAV: 3 samples are not a whole number of 2-channel frames"
        );
        assert_eq!(
            refused(1, 16_000, &[0.0], Some(&[("ISOFT", "x")])),
            r#"cannot write WAV: LIST/INFO id "ISOFT" is not four ASCII letters or digits"#
        );
        assert_eq!(
            refused(1, 16_000, &[0.0], Some(&[("INAM", "a\0b")])),
            "cannot write WAV: LIST/INFO INAM text contains a NUL byte"
        );
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["odd.wav"], "a refused write left a temporary file");
    }

    #[test]
    fn to_i16_rounds_and_clamps_as_pcm16_stores_samples() {
        let step = 1.0 / 32_768.0;
        assert_eq!(
            to_i16(&[
                0.0,
                0.5,
                -1.0,
                1.0,
                1.5,
                -1.5,
                0.49 * step,
                0.5 * step,
                -0.5 * step,
                2.6 * step,
                f32::NAN
            ]),
            [0, 16_384, -32_768, 32_767, 32_767, -32_768, 0, 1, -1, 3, 0]
        );
        // Every int16 value survives v/32768 -> to_i16, as PCM16 read-back does.
        let all: Vec<i16> = (i16::MIN..=i16::MAX).collect();
        let floats: Vec<f32> = all.iter().map(|&v| v as f32 / 32_768.0).collect();
        assert_eq!(to_i16(&floats), all);
    }
}
