//! MP4 output through an external `ffmpeg`: H.264 (libx264, yuv420p, CRF 18) and, when audio
//! is given, AAC muxed from a temporary 16-bit WAV.
//!
//! The raw RGB frames reach ffmpeg's standard input from an unlinked temporary file rather
//! than through a pipe: `main` restores the default SIGPIPE action, so a pipe write after
//! ffmpeg exits early (an unknown encoder, a full disk) would kill the whole process silently
//! instead of returning ffmpeg's message.

use std::ffi::OsStr;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use super::{check_audio, check_fps, check_frames, invalid, io_error, Image, RenderError};

/// How much of ffmpeg's stderr an error keeps (its end, where the reason is).
const STDERR_TAIL_CHARS: usize = 2000;

/// Writes `frames` as an MP4 at `fps` (H.264, yuv420p; an odd width or height is padded with
/// one white row or column, as yuv420p needs even sides) through the `ffmpeg` found on PATH.
/// `audio` (mono samples in [−1, 1] and their rate in Hz) is muxed as AAC; a track longer or
/// shorter than the video is kept whole. ffmpeg writes to a temporary file beside `path`,
/// which is renamed over it only once ffmpeg has succeeded.
///
/// Errors: [`RenderError::NoFfmpeg`] when no `ffmpeg` is on PATH (checked before any work);
/// [`RenderError::InvalidInput`] for no frames, frames of different sizes, a bad fps, audio at
/// 0 Hz, a non-finite sample or audio over 4 GiB of WAV; [`RenderError::Ffmpeg`] with the end of
/// its stderr when ffmpeg fails; [`RenderError::Io`] for file system failures. All name `path`.
pub fn write_mp4(
    path: &Path,
    frames: &[Image],
    fps: f64,
    audio: Option<(&[f32], u32)>,
) -> Result<(), RenderError> {
    let what = path.display().to_string();
    let (w, h) = check_frames(path, frames)?;
    check_fps(&what, fps)?;
    if let Some((samples, rate)) = audio {
        check_audio(&what, samples, rate)?;
        if samples.len() as u64 * 2 + 36 > u64::from(u32::MAX) {
            return Err(invalid(
                what,
                format!("{} samples do not fit a WAV file", samples.len()),
            ));
        }
    }
    let ffmpeg = find_on_path(OsStr::new("ffmpeg")).ok_or_else(|| RenderError::NoFfmpeg {
        path: path.to_path_buf(),
    })?;

    let target = gestadapt_formats::atomic::temp_beside(path)
        .map_err(io_error(path, "creating a temporary file beside the MP4"))?;
    let mut raw = tempfile::tempfile().map_err(io_error(path, "buffering the raw frames"))?;
    {
        let mut writer = BufWriter::new(&mut raw);
        for frame in frames {
            writer
                .write_all(&frame.rgb)
                .map_err(io_error(path, "buffering the raw frames"))?;
        }
        writer
            .flush()
            .map_err(io_error(path, "buffering the raw frames"))?;
    }
    raw.seek(SeekFrom::Start(0))
        .map_err(io_error(path, "buffering the raw frames"))?;
    let wav = match audio {
        Some((samples, rate)) => {
            let file = tempfile::Builder::new()
                .prefix(".gestadapt-audio-")
                .suffix(".wav")
                .tempfile()
                .map_err(io_error(path, "writing the temporary WAV"))?;
            std::fs::write(file.path(), wav_bytes(samples, rate))
                .map_err(io_error(path, "writing the temporary WAV"))?;
            Some(file)
        }
        None => None,
    };

    let mut command = Command::new(&ffmpeg);
    command
        .args(["-hide_banner", "-loglevel", "error", "-y"])
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
        .arg("-video_size")
        .arg(format!("{w}x{h}"))
        .arg("-framerate")
        .arg(format!("{fps}"))
        .args(["-i", "pipe:0"]);
    if let Some(wav) = &wav {
        command.arg("-i").arg(wav.path());
    }
    command.args(["-map", "0:v:0"]);
    if wav.is_some() {
        command.args(["-map", "1:a:0", "-c:a", "aac", "-b:a", "128k"]);
    }
    command
        .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:0:0:white"])
        .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "18"])
        .args(["-movflags", "+faststart", "-f", "mp4"])
        .arg(target.path())
        .stdin(Stdio::from(raw))
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let output = match command.output() {
        Ok(output) => output,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(RenderError::NoFfmpeg {
                path: path.to_path_buf(),
            })
        }
        Err(e) => return Err(io_error(path, "starting ffmpeg")(e)),
    };
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let stderr = stderr.trim();
        let skip = stderr.chars().count().saturating_sub(STDERR_TAIL_CHARS);
        return Err(RenderError::Ffmpeg {
            path: path.to_path_buf(),
            status: output.status.to_string(),
            stderr: stderr.chars().skip(skip).collect(),
        });
    }
    // ffmpeg reopened the temporary file by name; sync what it wrote before the rename.
    std::fs::File::open(target.path())
        .and_then(|f| f.sync_all())
        .map_err(io_error(path, "writing the MP4"))?;
    target
        .persist(path)
        .map_err(|e| e.error)
        .map_err(io_error(path, "moving the finished MP4 into place"))?;
    Ok(())
}

/// The first executable file called `name` in a directory of PATH.
pub(super) fn find_on_path(name: &OsStr) -> Option<PathBuf> {
    let dirs = std::env::var_os("PATH")?;
    std::env::split_paths(&dirs)
        .map(|dir| dir.join(name))
        .find(|candidate| is_executable(candidate))
}

fn is_executable(path: &Path) -> bool {
    let Ok(meta) = std::fs::metadata(path) else {
        return false;
    };
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        meta.is_file() && meta.permissions().mode() & 0o111 != 0
    }
    #[cfg(not(unix))]
    {
        meta.is_file()
    }
}

/// A mono 16-bit PCM WAV file of `samples` (clamped to [−1, 1]) at `rate` Hz.
fn wav_bytes(samples: &[f32], rate: u32) -> Vec<u8> {
    let data_len = samples.len() as u32 * 2;
    let mut out = Vec::with_capacity(44 + data_len as usize);
    out.extend_from_slice(b"RIFF");
    out.extend_from_slice(&(36 + data_len).to_le_bytes());
    out.extend_from_slice(b"WAVEfmt ");
    out.extend_from_slice(&16u32.to_le_bytes());
    out.extend_from_slice(&1u16.to_le_bytes()); // PCM
    out.extend_from_slice(&1u16.to_le_bytes()); // mono
    out.extend_from_slice(&rate.to_le_bytes());
    out.extend_from_slice(&(rate * 2).to_le_bytes()); // bytes per second
    out.extend_from_slice(&2u16.to_le_bytes()); // bytes per frame
    out.extend_from_slice(&16u16.to_le_bytes()); // bits per sample
    out.extend_from_slice(b"data");
    out.extend_from_slice(&data_len.to_le_bytes());
    for s in samples {
        let v = (s.clamp(-1.0, 1.0) * 32767.0).round() as i16;
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wav_header_describes_the_samples() {
        let bytes = wav_bytes(&[0.0, 1.0, -1.0, 2.0, 0.5], 16_000);
        assert_eq!(bytes.len(), 44 + 10);
        assert_eq!(&bytes[0..4], b"RIFF");
        assert_eq!(u32::from_le_bytes(bytes[4..8].try_into().unwrap()), 36 + 10);
        assert_eq!(&bytes[8..16], b"WAVEfmt ");
        assert_eq!(
            u32::from_le_bytes(bytes[24..28].try_into().unwrap()),
            16_000
        );
        assert_eq!(
            u32::from_le_bytes(bytes[28..32].try_into().unwrap()),
            32_000
        );
        assert_eq!(&bytes[36..40], b"data");
        let samples: Vec<i16> = bytes[44..]
            .chunks_exact(2)
            .map(|b| i16::from_le_bytes([b[0], b[1]]))
            .collect();
        assert_eq!(samples, [0, 32767, -32767, 32767, 16384]);
    }

    #[test]
    fn path_lookup_finds_only_executables() {
        assert!(find_on_path(OsStr::new("gestadapt-no-such-program")).is_none());
        // `sh` is on every unix PATH.
        #[cfg(unix)]
        assert!(find_on_path(OsStr::new("sh")).is_some());
    }
}
