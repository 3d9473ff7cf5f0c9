//! Speech audio: reading and writing RIFF/WAVE files, mixing down to mono,
//! resampling to the dataset's 16 kHz, int16 conversion and the silence
//! measure the dataset filter uses.
//!
//! The corpora ship WAV in several shapes: BEAT as PCM16, PCM24 or 32-bit float at 16 kHz mono, SHOW and
//! Streamer at 22 kHz (the SHOW demos stereo), Trinity and ZEGGS at rates
//! the header must tell. [`read_wav`] accepts PCM16, PCM24, PCM32 and
//! float32 at any rate and channel count, in plain or
//! `WAVE_FORMAT_EXTENSIBLE` headers, skipping `LIST`, `fact` and other
//! chunks (odd-sized ones with their pad byte) wherever they sit; everything
//! else is an [`AudioError`] naming the file, including BEAT's MP3 with a
//! `.wav` name. [`resample`] is rubato's FFT resampler, a band-limited
//! synchronous converter that keeps the signal's timing exactly;
//! [`load_16k`] chains the two. [`wav_info`] reads only the header facts
//! (for `gestadapt scan`). TED-Expressive exports carry their audio as
//! arrays inside the clip's `.npz`: [`read_embedded`] and
//! [`load_embedded_16k`] read it. [`write_wav`] writes the same formats, with
//! the optional `LIST/INFO` chunk before `data` that real BEAT and SHOW
//! files carry, to a temporary file that is renamed into place.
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

use rubato::audioadapter_buffers::direct::InterleavedSlice;
use rubato::{Fft, FixedSync, Indexing, Resampler, WindowFunction};

/// The dataset's audio rate (docs/data-contract.md "Audio").
pub const DATASET_RATE_HZ: u32 = 16_000;

/// The frame length [`voiced_fraction`] is meant to be called with.
pub const VOICED_FRAME_MS: u32 = 20;

/// The default RMS threshold of a voiced frame: -40 dBFS, a common
/// energy-VAD threshold, well above the near-digital silence of recorded
/// pauses and well below normal speech levels.
pub const VOICED_THRESHOLD_DBFS: f32 = -40.0;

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

/// The highest rate [`resample`] accepts, the top rate of audio
/// interfaces; it bounds the FFT size a bogus header can ask for.
const MAX_RATE_HZ: u32 = 768_000;

/// The smallest FFT block [`resample`] uses on the lower-rate side: rubato's
/// BlackmanHarris2 cutoff there is 97% of that side's Nyquist frequency.
const MIN_FFT_FRAMES: usize = 512;

/// Mono audio at a known rate; samples nominally in [-1, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct Audio {
    pub rate_hz: u32,
    pub samples: Vec<f32>,
}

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

/// A WAV file that cannot be read or written, or audio that cannot be
/// resampled. Every file error names the file.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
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
    #[error("{}: audio arrays: {what}", path.display())]
    Embedded { path: PathBuf, what: String },
    #[error("{}: cannot write WAV: {what}", path.display())]
    Write { path: PathBuf, what: String },
    #[error("cannot resample {from_hz} Hz to {to_hz} Hz: {reason}")]
    Resample {
        from_hz: u32,
        to_hz: u32,
        reason: String,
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

/// Audio stored as arrays of an `.npz` motion file, as TED-Expressive
/// exports carry it: `samples` of shape (N,) (mono) and `rate`, a scalar in
/// Hz. At its own rate.
pub fn read_embedded(path: &Path, samples: &str, rate: &str) -> Result<Audio, AudioError> {
    let embedded = |what: String| AudioError::Embedded {
        path: path.to_path_buf(),
        what,
    };
    let mut npz =
        gestadapt_formats::npz::NpzReader::open(path).map_err(|e| embedded(e.to_string()))?;
    let rate_array = npz.read(rate).map_err(|e| embedded(e.to_string()))?;
    let rate_hz = match rate_array.to_f64().as_deref() {
        Some([r]) if r.fract() == 0.0 && *r >= 1.0 && *r <= u32::MAX as f64 => *r as u32,
        _ => {
            return Err(embedded(format!(
                "`{rate}` is not one positive whole rate in Hz"
            )))
        }
    };
    let array = npz.read(samples).map_err(|e| embedded(e.to_string()))?;
    if array.shape.len() != 1 {
        return Err(embedded(format!(
            "`{samples}` has shape {:?}, expected (N,) mono samples",
            array.shape
        )));
    }
    let values = array.to_f64().ok_or_else(|| {
        embedded(format!(
            "`{samples}` holds {}, not numbers",
            array.dtype_name()
        ))
    })?;
    if values.iter().any(|v| !v.is_finite()) {
        return Err(embedded(format!("`{samples}` has non-finite samples")));
    }
    Ok(Audio {
        rate_hz,
        samples: values.into_iter().map(|v| v as f32).collect(),
    })
}

/// [`read_embedded`], resampled to 16 kHz.
pub fn load_embedded_16k(path: &Path, samples: &str, rate: &str) -> Result<Audio, AudioError> {
    let audio = read_embedded(path, samples, rate)?;
    Ok(Audio {
        rate_hz: DATASET_RATE_HZ,
        samples: resample(&audio.samples, audio.rate_hz, DATASET_RATE_HZ)?,
    })
}

/// Reads a WAV file and mixes it down to mono by averaging its channels.
///
/// Accepts PCM16, PCM24, PCM32 and float32, any rate and channel count,
/// plain or `WAVE_FORMAT_EXTENSIBLE` headers, and any chunks before `data`.
/// A data size of 0xFFFFFFFF (a writer that could not seek back) means "to
/// the end of the file"; a partial last frame is dropped.
///
/// Errors: [`AudioError::Mp3`] for MP3 data with a `.wav` name,
/// [`AudioError::NotWave`], [`AudioError::Truncated`] when a chunk declares
/// more bytes than the file holds, and the header errors
/// ([`AudioError::FormatTag`], [`AudioError::SampleWidth`],
/// [`AudioError::ZeroChannels`], ...), each naming `path`.
pub fn read_wav(path: &Path) -> Result<WavFile, AudioError> {
    let (mut reader, fmt, data_len) = open_data(path)?;
    let io_error = |source| AudioError::Io {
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
        mix_down(bytes, fmt.channels as usize, fmt.format, &mut mono);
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

/// Reads a WAV file's header and chunk sizes only (what `gestadapt scan`
/// needs), with the same checks and errors as [`read_wav`].
pub fn wav_info(path: &Path) -> Result<WavInfo, AudioError> {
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
fn open_data(path: &Path) -> Result<(BufReader<File>, Fmt, u64), AudioError> {
    let io_error = |source| AudioError::Io {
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
            return Err(AudioError::NoData {
                path: path.to_path_buf(),
            });
        }
        at += 8;
        let id = [header[0], header[1], header[2], header[3]];
        let declared = u32::from_le_bytes([header[4], header[5], header[6], header[7]]);
        let left = file_len.saturating_sub(at);
        if &id == b"data" {
            let Some(fmt) = fmt else {
                return Err(AudioError::DataBeforeFmt {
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

fn truncated(path: &Path, id: &[u8; 4], declared: u32, found: u64) -> AudioError {
    AudioError::Truncated {
        path: path.to_path_buf(),
        chunk: id.escape_ascii().to_string(),
        declared: declared as u64,
        found,
    }
}

/// Checks the 12-byte `RIFF....WAVE` preamble, naming MP3 data apart.
fn check_riff(path: &Path, start: &[u8]) -> Result<(), AudioError> {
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
        Some(marker) => AudioError::Mp3 {
            path: path.to_path_buf(),
            marker,
        },
        None => AudioError::NotWave {
            path: path.to_path_buf(),
            found: start.escape_ascii().to_string(),
        },
    })
}

/// Reads and validates a `fmt ` chunk of `length` bytes (its pad byte is
/// the caller's).
fn read_fmt(path: &Path, reader: &mut BufReader<File>, length: u32) -> Result<Fmt, AudioError> {
    let path_buf = || path.to_path_buf();
    if length < 16 {
        return Err(AudioError::FmtSize {
            path: path_buf(),
            length,
            min: 16,
        });
    }
    // WAVEFORMATEXTENSIBLE is 40 bytes; anything beyond is skipped.
    let mut fmt = [0u8; 40];
    let kept = (length as usize).min(fmt.len());
    let io_error = |source| AudioError::Io {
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
            return Err(AudioError::FmtSize {
                path: path_buf(),
                length,
                min: 40,
            });
        }
        // Bytes 18..24 hold cbSize, the valid bits and the channel mask;
        // the valid bits may be fewer than the container's, but samples are
        // left-justified, so decoding the whole container is right.
        if fmt[26..40] != SUBTYPE_GUID_TAIL {
            return Err(AudioError::SubFormat {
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
            return Err(AudioError::SampleWidth {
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
            return Err(AudioError::FormatTag {
                path: path_buf(),
                tag,
                name: format_tag_name(tag),
            })
        }
    };
    if channels == 0 {
        return Err(AudioError::ZeroChannels { path: path_buf() });
    }
    if rate_hz == 0 {
        return Err(AudioError::ZeroRate { path: path_buf() });
    }
    let expected = channels as usize * format.bytes();
    if block_align as usize != expected {
        return Err(AudioError::BlockAlign {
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
        crate::checksum::hex(&b[8..10]),
        crate::checksum::hex(&b[10..16]),
    )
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
// resampling

/// Resamples mono `audio` from `from_hz` to `to_hz` with rubato's FFT
/// resampler (band-limited, BlackmanHarris2 anti-aliasing window, cutoff at
/// 97% of the lower Nyquist frequency or above). The output holds
/// round(n·to/from) samples (halves round up), and output sample k is the
/// band-limited input at time k/to_hz: the resampler's delay is removed
/// exactly. The first and last few milliseconds show the filter's ringing
/// when the audio starts or stops abruptly. Equal rates return a copy.
///
/// Errors: [`AudioError::Resample`] for a rate of 0 Hz or above 768 kHz.
pub fn resample(audio: &[f32], from_hz: u32, to_hz: u32) -> Result<Vec<f32>, AudioError> {
    let resample_error = |reason: String| AudioError::Resample {
        from_hz,
        to_hz,
        reason,
    };
    if from_hz == 0 || to_hz == 0 {
        return Err(resample_error("sample rates must be positive".into()));
    }
    if from_hz.max(to_hz) > MAX_RATE_HZ {
        return Err(resample_error(format!(
            "rates above {MAX_RATE_HZ} Hz are not supported"
        )));
    }
    if from_hz == to_hz {
        return Ok(audio.to_vec());
    }
    let target =
        ((audio.len() as u128 * to_hz as u128 + from_hz as u128 / 2) / from_hz as u128) as usize;
    if target == 0 {
        return Ok(Vec::new());
    }

    // rubato 4.0's FFT blocks are multiples of rate/gcd frames on each side.
    // Its reported delay (half the output block) is exact only when both
    // blocks are even: with an odd input block the filter centre falls half
    // an input frame early (0.36 output frames for 22,050 -> 16,000 Hz,
    // measured). So the block is an even multiple, large enough for a sharp
    // cutoff.
    let (from, to) = (from_hz as usize, to_hz as usize);
    let divisor = gcd(from, to);
    let smaller_block = (from / divisor).min(to / divisor);
    let multiple = 2 * MIN_FFT_FRAMES.div_ceil(2 * smaller_block);
    let mut resampler = Fft::<f32>::new_custom(
        from,
        to,
        multiple * (from / divisor),
        1,
        1,
        WindowFunction::BlackmanHarris2,
        FixedSync::Input,
    )
    .map_err(|e| resample_error(e.to_string()))?;

    // Resampler::process_all in rubato 4.0.0 moves only `delay` frames of
    // the first chunk when trimming the delay, corrupting the start; this
    // loop trims it itself. Past the end of the input, empty partial chunks
    // feed the zeros that flush the filter.
    let delay = resampler.output_delay();
    let mut out = Vec::with_capacity(delay + target + resampler.output_frames_max());
    let mut chunk = vec![0.0f32; resampler.output_frames_max()];
    let mut consumed = 0;
    while out.len() < delay + target {
        let take = (audio.len() - consumed).min(resampler.input_frames_next());
        let input = InterleavedSlice::new(&audio[consumed..consumed + take], 1, take)
            .expect("the slice holds `take` mono frames");
        let frames = chunk.len();
        let mut output = InterleavedSlice::new_mut(&mut chunk[..], 1, frames)
            .expect("the buffer holds output_frames_max mono frames");
        let indexing = Indexing {
            partial_len: Some(take),
            ..Indexing::default()
        };
        let (_, written) = resampler
            .process_into_buffer(&input, &mut output, Some(&indexing))
            .map_err(|e| resample_error(e.to_string()))?;
        out.extend_from_slice(&chunk[..written]);
        consumed += take;
    }
    out.drain(..delay);
    out.truncate(target);
    Ok(out)
}

fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Reads a WAV file, mixes it down to mono and resamples it to 16 kHz.
///
/// Errors: those of [`read_wav`], and [`AudioError::Resample`] for a file
/// above 768 kHz.
pub fn load_16k(path: &Path) -> Result<Audio, AudioError> {
    let wav = read_wav(path)?;
    Ok(Audio {
        rate_hz: DATASET_RATE_HZ,
        samples: resample(&wav.mono, wav.rate_hz, DATASET_RATE_HZ)?,
    })
}

/// Converts samples to int16 as shards store them: x·32768, rounded half
/// away from zero and clamped to [-32768, 32767]; NaN becomes 0.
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

/// Share of the whole `frame_ms` frames of 16 kHz mono audio whose RMS
/// exceeds `threshold_dbfs`, in [0, 1]; 0 when the audio is shorter than a
/// frame. dBFS here is 20·log10(RMS) with 1.0 as full scale (a full-scale
/// sine is -3 dBFS). Call it with [`VOICED_FRAME_MS`] and
/// [`VOICED_THRESHOLD_DBFS`] unless a spec says otherwise.
pub fn voiced_fraction(audio_16k: &[f32], frame_ms: u32, threshold_dbfs: f32) -> f64 {
    let frame_len = (DATASET_RATE_HZ as usize * frame_ms as usize / 1000).max(1);
    let frames = audio_16k.len() / frame_len;
    if frames == 0 {
        return 0.0;
    }
    // Compare mean squares, not logarithms: RMS > 10^(dB/20) <=> MS > 10^(dB/10).
    let threshold = 10f64.powf(threshold_dbfs as f64 / 10.0);
    let voiced = audio_16k
        .chunks_exact(frame_len)
        .filter(|frame| {
            let mean_square =
                frame.iter().map(|&x| x as f64 * x as f64).sum::<f64>() / frame_len as f64;
            mean_square > threshold
        })
        .count();
    voiced as f64 / frames as f64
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
/// Errors: [`AudioError::Write`] for 0 channels, a rate of 0 Hz, a sample
/// count that is not a whole number of frames, a bad `LIST` entry or data
/// over the 4 GiB RIFF limit; [`AudioError::Io`].
pub fn write_wav(
    path: &Path,
    rate_hz: u32,
    channels: u16,
    format: SampleFormat,
    interleaved: &[f32],
    list_chunk: Option<&[(&str, &str)]>,
) -> Result<(), AudioError> {
    let refuse = |what: String| AudioError::Write {
        path: path.to_path_buf(),
        what,
    };
    if channels == 0 {
        return Err(refuse("0 channels".into()));
    }
    if rate_hz == 0 {
        return Err(refuse("a sample rate of 0 Hz".into()));
    }
    if interleaved.len() % channels as usize != 0 {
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

    let io_error = |source| AudioError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut temp = gestadapt_formats::atomic::temp_beside(path).map_err(io_error)?;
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
    use gestadapt_testkit::{python, python_has, shared};
    use std::f64::consts::TAU;

    const BEAT_FLOAT: &str = "samples/beat/2_scott_0_1_1.wav";
    const BEAT_PCM16: &str = "samples/beat/2_scott_0_3_3.wav";

    /// Three tones well inside the 8 kHz band, faded in and out over 40 ms
    /// with a raised cosine so the signal is band-limited at its edges too
    /// (an abrupt start would ring in any resampler). Peak below 0.9.
    fn speechlike(t: f64, duration_s: f64) -> f64 {
        let fade_s = 0.04;
        let ramp = |u: f64| 0.5 - 0.5 * (std::f64::consts::PI * (u / fade_s).clamp(0.0, 1.0)).cos();
        let envelope = ramp(t) * ramp(duration_s - t);
        envelope
            * (0.4 * (TAU * 220.0 * t).sin()
                + 0.3 * (TAU * 1000.0 * t + 0.3).sin()
                + 0.2 * (TAU * 3100.0 * t + 1.0).sin())
    }

    /// The stereo difference signal: left = s + d, right = s - d, so the
    /// mix-down is s again. |s ± d| < 0.95, so nothing clips.
    fn side(t: f64) -> f64 {
        0.05 * (TAU * 470.0 * t).sin()
    }

    fn render(rate_hz: u32, frames: usize, duration_s: f64, channels: u16) -> Vec<f32> {
        let mut out = Vec::with_capacity(frames * channels as usize);
        for i in 0..frames {
            let t = i as f64 / rate_hz as f64;
            let s = speechlike(t, duration_s);
            match channels {
                1 => out.push(s as f32),
                _ => {
                    out.push((s + side(t)) as f32);
                    out.push((s - side(t)) as f32);
                }
            }
        }
        out
    }

    fn round_len(n: usize, from_hz: u32, to_hz: u32) -> usize {
        ((n as u64 * to_hz as u64 + from_hz as u64 / 2) / from_hz as u64) as usize
    }

    fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(&x, &y)| (x as f64 - y as f64).abs())
            .fold(0.0, f64::max)
    }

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

    /// The largest L1 norm of the resampler's kernel over output samples:
    /// sum over input p of |resample(unit impulse at p)[k]|, maximised over
    /// k. It bounds how much per-sample input error (quantisation) can
    /// grow: |error out| <= norm · max |error in|.
    fn kernel_l1_norm(from_hz: u32, to_hz: u32) -> f64 {
        let n = 2048;
        let mut l1 = vec![0.0f64; round_len(n, from_hz, to_hz)];
        let mut impulse = vec![0.0f32; n];
        for p in 0..n {
            impulse[p] = 1.0;
            let response = resample(&impulse, from_hz, to_hz).unwrap();
            for (sum, y) in l1.iter_mut().zip(response) {
                *sum += (y as f64).abs();
            }
            impulse[p] = 0.0;
        }
        l1.into_iter().fold(0.0, f64::max)
    }

    const LIST: &[(&str, &str)] = &[("ISFT", "Lavf58.76.100"), ("INAM", "take 1")];

    #[test]
    fn every_variant_round_trips_through_load_16k() {
        // Tolerances, per sample, of load_16k(write_wav(s)) against s at
        // 16 kHz. Writing rounds x·2^(b-1), so an integer format is off by
        // at most half a step q = 0.5/2^(b-1): 1.53e-5 for PCM16, 6.0e-8 for
        // PCM24, 2.3e-10 for PCM32 (then 3e-8 from i32 -> f32); the stereo
        // mean of two such values is off by no more. f32 rounding of the
        // signal and the mean adds ~1e-7. Resampling is linear, so at
        // 22,050 Hz the rounding errors reach the output weighted by the
        // resampler's kernel: at most q times its L1 norm, measured below
        // (2.96). The resampler's own error on this signal (tones far below
        // the cutoff, fades keeping it band-limited) is measured at 6.6e-7
        // and bounded here by 2e-6.
        let f32_rounding = 2e-7;
        let resampler = 2e-6;
        let gain = kernel_l1_norm(22_050, DATASET_RATE_HZ);
        eprintln!("resampler kernel L1 norm, 22,050 -> 16,000 Hz: {gain:.3}");
        assert!((1.0..4.0).contains(&gain), "kernel L1 norm {gain}");
        let duration_s = 0.5;
        let mut worst = Vec::new();
        let dir = tempfile::tempdir().unwrap();
        for format in [
            SampleFormat::Pcm16,
            SampleFormat::Pcm24,
            SampleFormat::Pcm32,
            SampleFormat::Float32,
        ] {
            let quantisation = match format {
                SampleFormat::Pcm16 => 0.5 / 32_768.0,
                SampleFormat::Pcm24 => 0.5 / 8_388_608.0,
                SampleFormat::Pcm32 => 0.5 / 2_147_483_648.0,
                SampleFormat::Float32 => 0.0,
            };
            for rate_hz in [16_000, 22_050] {
                // A length that is no round number, so the output length rounds.
                let frames = (duration_s * rate_hz as f64) as usize + 7;
                let expected_len = round_len(frames, rate_hz, DATASET_RATE_HZ);
                let reference = render(DATASET_RATE_HZ, expected_len, duration_s, 1);
                for channels in [1, 2] {
                    for list in [None, Some(LIST)] {
                        let name =
                            format!("{format:?}-{rate_hz}-{channels}-{}.wav", list.is_some());
                        let path = dir.path().join(&name);
                        let signal = render(rate_hz, frames, duration_s, channels);
                        write_wav(&path, rate_hz, channels, format, &signal, list).unwrap();

                        let bytes = std::fs::read(&path).unwrap();
                        let ids = chunk_ids(&bytes);
                        match list {
                            Some(_) => assert_eq!(ids, ["fmt ", "LIST", "data"], "{name}"),
                            None => assert_eq!(ids, ["fmt ", "data"], "{name}"),
                        }
                        let wav = read_wav(&path).unwrap();
                        assert_eq!(
                            (wav.rate_hz, wav.channels, wav.format, wav.frames),
                            (rate_hz, channels, format, frames),
                            "{name}"
                        );
                        let info = wav_info(&path).unwrap();
                        assert_eq!(
                            (info.rate_hz, info.channels, info.format, info.frames),
                            (rate_hz, channels, format, frames as u64),
                            "{name}: header-only read"
                        );

                        let audio = load_16k(&path).unwrap();
                        assert_eq!(audio.rate_hz, DATASET_RATE_HZ);
                        let error = max_abs_diff(&audio.samples, &reference);
                        let tolerance = if rate_hz == DATASET_RATE_HZ {
                            quantisation + f32_rounding
                        } else {
                            quantisation * gain + f32_rounding + resampler
                        };
                        assert!(
                            error <= tolerance,
                            "{name}: error {error:.3e} > {tolerance:.3e}"
                        );
                        worst.push((name, error));
                    }
                }
            }
        }
        for (name, error) in worst {
            eprintln!("{name}: max error {error:.3e}");
        }
    }

    /// Goertzel power of `x` at `freq_hz`.
    fn goertzel(x: &[f32], rate_hz: u32, freq_hz: f64) -> f64 {
        let coefficient = 2.0 * (TAU * freq_hz / rate_hz as f64).cos();
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        for &v in x {
            (s1, s2) = (v as f64 + coefficient * s1 - s2, s1);
        }
        s1 * s1 + s2 * s2 - coefficient * s1 * s2
    }

    #[test]
    fn audio_inside_an_export_decodes_as_the_same_audio_in_a_wav() {
        use gestadapt_formats::array::{Array, ArrayData};
        use gestadapt_formats::npz::{write_npz, Compression};
        let dir = tempfile::tempdir().unwrap();
        let signal = render(22_050, 11_111, 0.5, 1);
        let npz = dir.path().join("0000.npz");
        let samples = Array {
            shape: vec![signal.len()],
            data: ArrayData::F32(signal.clone()),
        };
        let rate = Array {
            shape: vec![],
            data: ArrayData::I32(vec![22_050]),
        };
        write_npz(
            &npz,
            &[("audio_raw", &samples), ("audio_rate", &rate)],
            Compression::Stored,
        )
        .unwrap();
        let wav = dir.path().join("same.wav");
        write_wav(&wav, 22_050, 1, SampleFormat::Float32, &signal, None).unwrap();
        // The same f32 samples through the same resampler: bit for bit.
        assert_eq!(
            load_embedded_16k(&npz, "audio_raw", "audio_rate").unwrap(),
            load_16k(&wav).unwrap()
        );
        let native = read_embedded(&npz, "audio_raw", "audio_rate").unwrap();
        assert_eq!((native.rate_hz, native.samples), (22_050, signal));

        let stereo = Array {
            shape: vec![2, 4],
            data: ArrayData::F32(vec![0.0; 8]),
        };
        write_npz(
            &npz,
            &[("audio_raw", &stereo), ("audio_rate", &rate)],
            Compression::Stored,
        )
        .unwrap();
        let err = read_embedded(&npz, "audio_raw", "audio_rate")
            .unwrap_err()
            .to_string();
        assert_eq!(
            err,
            format!(
                "{}: audio arrays: `audio_raw` has shape [2, 4], expected (N,) mono samples",
                npz.display()
            )
        );
        let err = read_embedded(&npz, "audio", "audio_rate")
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with(&npz.display().to_string()) && err.contains("audio"),
            "{err}"
        );
    }

    #[test]
    fn tone_keeps_its_frequency_and_length() {
        let frames = 22_050 + 11;
        let tone: Vec<f32> = (0..frames)
            .map(|i| (0.5 * (TAU * 1000.0 * i as f64 / 22_050.0).sin()) as f32)
            .collect();
        let out = resample(&tone, 22_050, 16_000).unwrap();
        // round(22061 · 16000 / 22050) = round(16007.98) = 16008.
        assert_eq!(out.len(), 16_008);

        let at_1k = goertzel(&out, 16_000, 1000.0);
        for neighbour in [900.0, 950.0, 1050.0, 1100.0, 2000.0] {
            let ratio = at_1k / goertzel(&out, 16_000, neighbour);
            assert!(
                ratio > 1e4,
                "1 kHz only {ratio:.1}x the power at {neighbour} Hz"
            );
        }
        // 1 kHz crosses zero 2000 times a second: 16008 samples hold
        // 2001 crossings, give or take one at each end.
        let crossings = out
            .windows(2)
            .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
            .count();
        assert!(
            (2000..=2002).contains(&crossings),
            "{crossings} zero crossings"
        );
    }

    #[test]
    fn resampling_is_aligned_at_every_rate() {
        // An odd FFT block in rubato 4.0 shifts the output by a fraction of
        // a sample; 3.1 kHz at amplitude 0.2 turns a 0.36-sample shift into
        // an error near 0.09. Aligned, the error measures 3e-7 to 2e-6, and
        // 3.6e-6 from 8 kHz, whose 4 kHz Nyquist frequency puts the 3.1 kHz
        // tone where the anti-aliasing filter starts to roll off; 1e-5
        // bounds them all.
        let duration_s = 0.5;
        for from_hz in [
            8_000, 11_025, 22_050, 24_000, 32_000, 44_100, 44_056, 48_000,
        ] {
            let frames = (duration_s * from_hz as f64) as usize + 3;
            let input = render(from_hz, frames, duration_s, 1);
            let out = resample(&input, from_hz, DATASET_RATE_HZ).unwrap();
            let reference = render(
                DATASET_RATE_HZ,
                round_len(frames, from_hz, 16_000),
                duration_s,
                1,
            );
            let error = max_abs_diff(&out, &reference);
            assert!(error < 1e-5, "{from_hz} Hz: error {error:.3e}");
        }
    }

    #[test]
    fn resampled_lengths_round_and_equal_rates_copy() {
        // A fixed-seed LCG picks lengths; every length must give round(n·to/from).
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1);
            (state >> 33) as usize
        };
        for (from_hz, to_hz) in [
            (22_050, 16_000),
            (48_000, 16_000),
            (8_000, 16_000),
            (44_100, 22_050),
        ] {
            for n in (0..8).chain((0..20).map(|_| next() % 30_000)) {
                let audio = vec![0.25f32; n];
                let out = resample(&audio, from_hz, to_hz).unwrap();
                assert_eq!(
                    out.len(),
                    round_len(n, from_hz, to_hz),
                    "{n} samples, {from_hz} -> {to_hz}"
                );
            }
        }
        let audio: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.01).sin()).collect();
        assert_eq!(resample(&audio, 16_000, 16_000).unwrap(), audio);
        assert_eq!(
            resample(&audio, 0, 16_000).unwrap_err().to_string(),
            "cannot resample 0 Hz to 16000 Hz: sample rates must be positive"
        );
        assert_eq!(
            resample(&audio, 4_000_000_000, 16_000)
                .unwrap_err()
                .to_string(),
            "cannot resample 4000000000 Hz to 16000 Hz: rates above 768000 Hz are not supported"
        );
    }

    #[test]
    fn real_beat_samples_read_with_their_header_facts() {
        for (relative, format, frames) in [
            (BEAT_FLOAT, SampleFormat::Float32, 1_025_558),
            (BEAT_PCM16, SampleFormat::Pcm16, 1_088_000),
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
            let audio = load_16k(&path).unwrap();
            assert_eq!(
                audio.samples, wav.mono,
                "{relative}: 16 kHz audio is not copied unchanged"
            );
            // A speech take: mostly voiced, with pauses.
            let voiced = voiced_fraction(&audio.samples, VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS);
            assert!(
                (0.5..0.99).contains(&voiced),
                "{relative}: voiced fraction {voiced}"
            );
        }
    }

    #[test]
    fn scipy_reads_what_we_write_and_we_read_what_scipy_writes() {
        let test = "scipy_reads_what_we_write_and_we_read_what_scipy_writes";
        if !python_has(test, &["numpy"]) || !python_has(test, &["scipy.io.wavfile"]) {
            return;
        }
        let dir = tempfile::tempdir().unwrap();
        let ours_pcm24 = dir.path().join("ours_pcm24.wav");
        let ours_float = dir.path().join("ours_float.wav");
        let theirs_float = dir.path().join("theirs_float.wav");
        let theirs_pcm16 = dir.path().join("theirs_pcm16.wav");
        let stereo = render(22_050, 301, 301.0 / 22_050.0, 2);
        let mono = render(16_000, 301, 301.0 / 16_000.0, 1);
        write_wav(
            &ours_pcm24,
            22_050,
            2,
            SampleFormat::Pcm24,
            &stereo,
            Some(LIST),
        )
        .unwrap();
        write_wav(
            &ours_float,
            16_000,
            1,
            SampleFormat::Float32,
            &mono,
            Some(LIST),
        )
        .unwrap();

        // scipy returns 24-bit PCM left-justified in int32.
        let code = r#"
import json, sys
import numpy as np
from scipy.io import wavfile
out = {}
for key, name in (("pcm24", sys.argv[1]), ("float", sys.argv[2])):
    rate, x = wavfile.read(name)
    # Exact integers: 24-bit values, or float32 bit patterns.
    values = x >> 8 if x.dtype == np.int32 else x.view(np.uint32)
    out[key] = {"rate": int(rate), "dtype": x.dtype.name, "shape": list(x.shape),
                "values": values.reshape(-1).tolist()}
t = np.arange(300) / 22050
stereo = np.stack([0.5 * np.sin(2 * np.pi * 440 * t), 0.3 * np.cos(2 * np.pi * 700 * t)], axis=1)
wavfile.write(sys.argv[3], 22050, stereo.astype(np.float32))
wavfile.write(sys.argv[4], 22050, np.round(stereo * 32767).astype(np.int16))
out["theirs_float"] = stereo.astype(np.float32).view(np.uint32).reshape(-1).tolist()
out["theirs_pcm16"] = np.round(stereo * 32767).astype(np.int16).reshape(-1).tolist()
print(json.dumps(out))
"#;
        let printed = python(
            code,
            &[&ours_pcm24, &ours_float, &theirs_float, &theirs_pcm16],
        );
        let json: serde_json::Value = serde_json::from_str(&printed).unwrap();
        let integers = |v: &serde_json::Value| -> Vec<i64> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_i64().unwrap())
                .collect()
        };
        let bits_to_f32 = |v: &serde_json::Value| -> Vec<f32> {
            integers(v)
                .into_iter()
                .map(|b| f32::from_bits(b as u32))
                .collect()
        };

        assert_eq!(json["pcm24"]["rate"], 22_050);
        assert_eq!(json["pcm24"]["shape"], serde_json::json!([301, 2]));
        let expected: Vec<i64> = stereo.iter().map(|&x| quantise(x, 8_388_608.0)).collect();
        assert_eq!(integers(&json["pcm24"]["values"]), expected);
        assert_eq!(json["float"]["rate"], 16_000);
        assert_eq!(json["float"]["dtype"], "float32");
        assert_eq!(json["float"]["shape"], serde_json::json!([301]));
        assert_eq!(bits_to_f32(&json["float"]["values"]), mono);

        // scipy writes float with an 18-byte fmt chunk and a fact chunk.
        let wav = read_wav(&theirs_float).unwrap();
        assert_eq!(
            (wav.rate_hz, wav.channels, wav.format, wav.frames),
            (22_050, 2, SampleFormat::Float32, 300)
        );
        let theirs = bits_to_f32(&json["theirs_float"]);
        let mean: Vec<f32> = theirs.chunks(2).map(|f| (f[0] + f[1]) / 2.0).collect();
        assert_eq!(wav.mono, mean);
        let wav = read_wav(&theirs_pcm16).unwrap();
        assert_eq!(
            (wav.channels, wav.format, wav.frames),
            (2, SampleFormat::Pcm16, 300)
        );
        let theirs = integers(&json["theirs_pcm16"]);
        let mean: Vec<f32> = theirs
            .chunks(2)
            .map(|f| (f[0] as f32 / 32_768.0 + f[1] as f32 / 32_768.0) / 2.0)
            .collect();
        assert_eq!(wav.mono, mean);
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
            assert!(load_16k(&path).is_err(), "{name}");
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
    fn to_i16_rounds_and_clamps_as_shards_store_audio() {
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

    #[test]
    fn voiced_fraction_counts_loud_frames() {
        // 20 ms at 16 kHz is 320 samples. RMS of a sine of amplitude a is
        // a/√2: 0.028 gives -34 dBFS (voiced), 0.007 gives -46 dBFS (not).
        let sine = |amplitude: f64, frames: usize| -> Vec<f32> {
            (0..frames * 320)
                .map(|i| (amplitude * (TAU * 440.0 * i as f64 / 16_000.0).sin()) as f32)
                .collect()
        };
        let mut audio = sine(0.028, 30);
        audio.extend(sine(0.007, 10));
        audio.extend(vec![0.0; 20 * 320]);
        audio.extend(vec![0.5; 100]); // a partial frame is not counted
        assert_eq!(
            voiced_fraction(&audio, VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.5
        );
        assert_eq!(voiced_fraction(&audio, VOICED_FRAME_MS, -60.0), 40.0 / 60.0);
        assert_eq!(
            voiced_fraction(&audio[..319], VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.0
        );
        assert_eq!(
            voiced_fraction(&[], VOICED_FRAME_MS, VOICED_THRESHOLD_DBFS),
            0.0
        );
    }
}
