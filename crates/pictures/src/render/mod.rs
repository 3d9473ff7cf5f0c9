//! Animated pictures of motion clips, for looking at results and as user-study stimuli.
//!
//! This module owns turning joint positions into frames and frames into files: each clip
//! becomes a column of two square views of its 38-joint skeleton (front and side) under its
//! label, over one audio waveform strip with a playhead shared by all columns; the frames are
//! written as an animated GIF ([`write_gif`]), numbered PNGs ([`write_frames`]) or an MP4
//! through an `ffmpeg` found on PATH ([`write_mp4`]). Motion, audio and labels come from the
//! caller; anonymising labels for a study ("A", "B") is the caller's job.
//!
//! # Geometry
//!
//! Every view shows the same fixed square of the body frame, [`VIEW_SIDE_M`] = 1.8 m on a side,
//! centred [`VIEW_CENTRE_Y_M`] = 0.1 m above spine3, at `panel_px / 1.8` pixels per metre for
//! every clip and frame, so that clips compare by eye. In the canonical skeleton the shoulders
//! sit about 0.26 m above spine3, so a wrist raised straight up (≈ +0.95 m), hanging fingertips
//! (≈ −0.63 m) and an arm stretched sideways or forward (±0.9 m) all stay in view.
//!
//! * FRONT: the viewer stands in front of the character looking along −Z, as a person facing
//!   it would: the character's left hand (+X) appears on the viewer's right, so right on screen
//!   is +X; up is +Y.
//! * SIDE: seen from the character's right (viewer at −X looking along +X); right on screen is
//!   +Z (forward), up is +Y.
//!
//! [`front_pixel`] and [`side_pixel`] give the exact mapping to image pixels.
//!
//! # Picture
//!
//! With P = `panel_px`, L = the label strip height (P/10 clamped to 14..=64 px) and
//! W = `waveform_px`, an image is `clips × 2P` pixels wide and `L + P` high, plus `W` when audio
//! is given. Clip `c` occupies columns `2cP .. 2(c+1)P`: its label centred in the top strip, the
//! front view at `[2cP, 2cP + P)`, the side view at `[2cP + P, 2(c+1)P)`, rows `L .. L + P`.
//! White background; the torso (spine3–neck–shoulders) in `palette(6)` (black), the left
//! arm and hand in `palette(4)` (blue), the right in `palette(2)` (bluish green), wrists as
//! filled dots. The workspace box (if any) is a grey rectangle in each view (front: its x–y
//! extent, side: z–y); a wrist outside the box (on any of the three axes) is drawn larger and in
//! `palette(3)` (vermillion) in both views. A grey head circle above the neck (with a nose tick
//! in the side view) is a prop for orientation only; the skeleton has no head joint. Arms are
//! drawn far one first, so the nearer arm covers the farther one.
//!
//! The waveform strip spans the whole width and one time axis of
//! D = max(audio seconds, frames / fps): each pixel column shows the min and max of its samples
//! on a fixed ±1 scale (no normalisation, so loudness compares across stimuli), and a black
//! playhead marks t = frame / fps.
//!
//! Output is deterministic: the same input gives the same bytes (GIF and PNG; MP4 is up to
//! ffmpeg).

use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use plotters::coord::Shift;
use plotters::prelude::*;

use gestadapt_dataset::skeleton::{JOINT_COUNT, JOINT_NAMES};
use gestadapt_dataset::workspace::NormalisedBox;

mod draw;
mod gif_file;
mod mp4_file;
mod png_file;

pub use gif_file::{gif_delay_cs, write_gif};
pub use mp4_file::write_mp4;
pub use png_file::write_frames;

/// Side of the square of the body frame every view shows, in metres.
pub const VIEW_SIDE_M: f64 = 1.8;

/// Height above spine3 of the centre of every view, in metres.
pub const VIEW_CENTRE_Y_M: f64 = 0.1;

/// Most pixels one image may have (about 200 MB of RGB), so that a mistyped layout fails
/// instead of exhausting memory.
const MAX_PIXELS: u64 = 1 << 26;

/// Why frames could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// The caller's input cannot be drawn or written (no clips, an empty clip, a non-finite
    /// joint or sample, a bad box, layout or fps, frames of different sizes). `what` is the
    /// target path for the writers, or the offending clip, audio or layout for [`render`];
    /// nothing was written.
    #[error("{what}: invalid input: {message}")]
    InvalidInput { what: String, message: String },
    /// plotters failed or panicked while drawing `what` (the labels, or a frame).
    #[error("{what}: drawing failed: {message}")]
    Draw { what: String, message: String },
    /// The GIF encoder rejected the frames; nothing was written at `path`.
    #[error("{path}: encoding failed: {message}")]
    Encode { path: PathBuf, message: String },
    /// A file system step failed; nothing was written at `path`.
    #[error("{path}: {action}: {source}")]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// `ffmpeg` is not on PATH; nothing was written at `path`.
    #[error("{path}: ffmpeg was not found on PATH; install it to write MP4 (or write a GIF or PNG frames instead)")]
    NoFfmpeg { path: PathBuf },
    /// ffmpeg ran but failed; `stderr` is the end of what it printed. Nothing was written.
    #[error("{path}: ffmpeg failed ({status}): {stderr}")]
    Ffmpeg {
        path: PathBuf,
        status: String,
        stderr: String,
    },
}

/// One motion to draw: frames of 38 joint positions (m, body frame: spine3 at the origin, +Y
/// up, facing +Z, +X the character's left), at [`Layout::fps`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Clip {
    /// Text at the top of the clip's column (DejaVu Sans; clipped to the column).
    pub label: String,
    /// One entry per frame, joints in [`gestadapt_dataset::skeleton::JOINT_NAMES`] order; at least one
    /// frame, every coordinate finite.
    pub joints: Vec<[[f64; 3]; JOINT_COUNT]>,
    /// Workspace box `[lx, ux, ly, uy, lz, uz]` in arm lengths
    /// ([`gestadapt_dataset::skeleton::ARM_LENGTH_M`]), same frame as the joints; finite, lower ≤ upper.
    pub workspace: Option<[f64; 6]>,
}

/// Sizes and rate of the picture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    /// Side of one square view in pixels, 32..=4096 (default 320: 178 px per metre).
    pub panel_px: u32,
    /// Height of the waveform strip in pixels, 0..=4096 (default 80); 0 or no audio: no strip.
    pub waveform_px: u32,
    /// Frames per second of the motion, finite and in (0, 1000] (default 15).
    pub fps: f64,
}

impl Default for Layout {
    fn default() -> Self {
        Layout {
            panel_px: 320,
            waveform_px: 80,
            fps: 15.0,
        }
    }
}

impl Layout {
    /// Height of the label strip above the views: P/10 clamped to 14..=64 px (32 at P = 320).
    pub fn label_px(&self) -> u32 {
        (self.panel_px / 10).clamp(14, 64)
    }

    /// Width of one clip's column (two views), in pixels.
    pub fn column_px(&self) -> u32 {
        2 * self.panel_px
    }
}

/// An RGB image: `rgb` holds `width × height × 3` bytes, row-major, top row first.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgb: Vec<u8>,
}

#[cfg(test)]
impl Image {
    fn px(&self, x: u32, y: u32) -> [u8; 3] {
        let i = (y as usize * self.width as usize + x as usize) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}

/// Every frame of the clip grid (see the module doc for the picture). The frame count is the
/// longest clip's; shorter clips hold their last pose. `audio` (mono, in [−1, 1], at
/// `audio_rate` Hz, which is ignored without audio) adds the waveform strip (none when
/// `layout.waveform_px` is 0).
///
/// All frames are held in memory (frames × width × height × 3 bytes: 66 MB for two clips of
/// 8 s at the default layout); [`Renderer`] draws them one at a time instead.
///
/// Errors: [`RenderError::InvalidInput`] for no clips, a clip without frames, a non-finite
/// joint, a bad box, layout or audio (rate 0, a non-finite sample) or an image over 2^26
/// pixels; [`RenderError::Draw`] if plotters fails.
pub fn render(
    clips: &[Clip],
    audio: Option<&[f32]>,
    audio_rate: u32,
    layout: &Layout,
) -> Result<Vec<Image>, RenderError> {
    let renderer = Renderer::new(clips, audio, audio_rate, layout)?;
    (0..renderer.frame_count())
        .map(|i| renderer.frame(i))
        .collect()
}

/// Where point `p` (m, body frame) lands in the full image, in pixels (x right, y down), in the
/// front view of clip `clip_index`'s column. Points outside the view map outside it.
pub fn front_pixel(layout: &Layout, clip_index: usize, p: [f64; 3]) -> (i32, i32) {
    View::Front.image_pixel(layout, clip_index, p)
}

/// As [`front_pixel`], for the side view (seen from the character's right).
pub fn side_pixel(layout: &Layout, clip_index: usize, p: [f64; 3]) -> (i32, i32) {
    View::Side.image_pixel(layout, clip_index, p)
}

/// The two views of a clip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum View {
    Front,
    Side,
}

impl View {
    const BOTH: [View; 2] = [View::Front, View::Side];

    /// The body-frame coordinate that runs to the right on screen.
    fn horizontal(self, p: [f64; 3]) -> f64 {
        match self {
            View::Front => p[0],
            View::Side => p[2],
        }
    }

    /// Point `p` in panel pixels (not rounded): the panel's top-left corner is (0, 0).
    fn local(self, layout: &Layout, p: [f64; 3]) -> (f64, f64) {
        let side = f64::from(layout.panel_px);
        let scale = side / VIEW_SIDE_M;
        (
            side / 2.0 + scale * self.horizontal(p),
            side / 2.0 - scale * (p[1] - VIEW_CENTRE_Y_M),
        )
    }

    /// Top-left corner of this view of clip `clip_index` in the image.
    fn origin(self, layout: &Layout, clip_index: usize) -> (i64, i64) {
        let p = i64::from(layout.panel_px);
        let x = clip_index as i64 * 2 * p + if self == View::Side { p } else { 0 };
        (x, i64::from(layout.label_px()))
    }

    /// Drawing rounds panel coordinates exactly like this, so the two agree to the pixel.
    /// Saturates at the ends of `i32` for points (or clip indices) far out.
    fn image_pixel(self, layout: &Layout, clip_index: usize, p: [f64; 3]) -> (i32, i32) {
        let (x, y) = round_px(self.local(layout, p));
        let side = i128::from(layout.panel_px);
        let ox = clip_index as i128 * 2 * side + if self == View::Side { side } else { 0 };
        let oy = i128::from(layout.label_px());
        let clamp = |v: i128| v.clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32;
        (clamp(ox + i128::from(x)), clamp(oy + i128::from(y)))
    }
}

/// Rounds to the nearest pixel; `as` saturates, so far-off points stay far off.
fn round_px((x, y): (f64, f64)) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

/// The waveform strip's place and time axis.
#[derive(Debug, Clone, Copy)]
struct Strip {
    /// First row of the strip.
    y0: u32,
    height: u32,
    /// Seconds the full width stands for.
    duration_s: f64,
}

impl Strip {
    /// Pixel column of time `t_s` on a strip `width` pixels wide.
    fn column(&self, t_s: f64, width: u32) -> u32 {
        let x = (t_s / self.duration_s * f64::from(width)).floor();
        (x.max(0.0) as u32).min(width - 1)
    }
}

/// Draws the frames of [`render`] one at a time, for callers that stream them: the labels,
/// boxes and waveform are drawn once, in [`Renderer::new`].
pub struct Renderer<'a> {
    clips: &'a [Clip],
    layout: Layout,
    frames: usize,
    width: u32,
    height: u32,
    /// Everything that does not move: labels, captions, boxes, separators, waveform.
    background: Vec<u8>,
    strip: Option<Strip>,
}

impl std::fmt::Debug for Renderer<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("clips", &self.clips.len())
            .field("layout", &self.layout)
            .field("frames", &self.frames)
            .field("size", &(self.width, self.height))
            .field("strip", &self.strip)
            .finish_non_exhaustive()
    }
}

impl<'a> Renderer<'a> {
    /// Checks the input and draws the still parts. Errors as for [`render`].
    pub fn new(
        clips: &'a [Clip],
        audio: Option<&[f32]>,
        audio_rate: u32,
        layout: &Layout,
    ) -> Result<Self, RenderError> {
        check_layout(layout)?;
        check_clips(clips)?;
        if let Some(samples) = audio {
            check_audio("audio", samples, audio_rate)?;
        }
        let frames = clips.iter().map(|c| c.joints.len()).max().unwrap_or(0);
        let width = u64::from(layout.column_px()) * clips.len() as u64;
        let with_strip = audio.is_some() && layout.waveform_px > 0;
        let height = u64::from(layout.label_px() + layout.panel_px)
            + if with_strip {
                u64::from(layout.waveform_px)
            } else {
                0
            };
        if width * height > MAX_PIXELS {
            return Err(invalid(
                "layout",
                format!(
                    "{} clips at panel_px {} make a {width}×{height} image, over the {MAX_PIXELS}-pixel limit",
                    clips.len(),
                    layout.panel_px
                ),
            ));
        }
        let (width, height) = (width as u32, height as u32);
        let strip = match audio {
            Some(samples) if with_strip => Some(Strip {
                y0: layout.label_px() + layout.panel_px,
                height: layout.waveform_px,
                duration_s: (samples.len() as f64 / f64::from(audio_rate))
                    .max(frames as f64 / layout.fps),
            }),
            _ => None,
        };
        crate::plot::ensure_font(Path::new("render")).map_err(|e| RenderError::Draw {
            what: "labels".into(),
            message: e.to_string(),
        })?;
        let mut background = vec![255u8; width as usize * height as usize * 3];
        for (c, clip) in clips.iter().enumerate() {
            draw::column_background(&mut background, width, layout, c, clip)?;
        }
        if let (Some(strip), Some(samples)) = (strip, audio) {
            draw::waveform(&mut background, width, strip, samples, audio_rate);
        }
        Ok(Renderer {
            clips,
            layout: *layout,
            frames,
            width,
            height,
            background,
            strip,
        })
    }

    /// Number of frames: the longest clip's.
    pub fn frame_count(&self) -> usize {
        self.frames
    }

    /// Width and height of every frame, in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Frame `index` (0-based; shorter clips hold their last pose). Errors:
    /// [`RenderError::InvalidInput`] for an index past the end, [`RenderError::Draw`] if
    /// plotters fails.
    pub fn frame(&self, index: usize) -> Result<Image, RenderError> {
        if index >= self.frames {
            return Err(invalid(
                "frame",
                format!("index {index} is past the last frame {}", self.frames - 1),
            ));
        }
        let mut rgb = self.background.clone();
        let side = self.layout.panel_px;
        let mut panel = vec![0u8; side as usize * side as usize * 3];
        for (c, clip) in self.clips.iter().enumerate() {
            let pose = &clip.joints[index.min(clip.joints.len() - 1)];
            let box_m = clip
                .workspace
                .map(|b| b.map(|v| v * gestadapt_dataset::skeleton::ARM_LENGTH_M));
            for view in View::BOTH {
                let (x0, y0) = view.origin(&self.layout, c);
                let (x0, y0) = (x0 as u32, y0 as u32);
                copy_rect(&rgb, self.width, (x0, y0), (side, side), &mut panel);
                draw_with_plotters(
                    &mut panel,
                    (side, side),
                    || format!("frame {index}, clip {c} ({:?})", clip.label),
                    |area| draw::pose(area, &self.layout, view, pose, box_m),
                )?;
                paste_rect(&mut rgb, self.width, (x0, y0), (side, side), &panel);
            }
        }
        if let Some(strip) = self.strip {
            let t_s = index as f64 / self.layout.fps;
            draw::playhead(&mut rgb, self.width, strip, strip.column(t_s, self.width));
        }
        Ok(Image {
            width: self.width,
            height: self.height,
            rgb,
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Checks shared by the renderer and the writers.

fn invalid(what: impl Into<String>, message: String) -> RenderError {
    RenderError::InvalidInput {
        what: what.into(),
        message,
    }
}

fn check_layout(layout: &Layout) -> Result<(), RenderError> {
    if !(32..=4096).contains(&layout.panel_px) {
        return Err(invalid(
            "layout",
            format!("panel_px is {}, expected 32..=4096", layout.panel_px),
        ));
    }
    if layout.waveform_px > 4096 {
        return Err(invalid(
            "layout",
            format!("waveform_px is {}, expected 0..=4096", layout.waveform_px),
        ));
    }
    check_fps("layout", layout.fps)
}

fn check_fps(what: &str, fps: f64) -> Result<(), RenderError> {
    if !(fps.is_finite() && fps > 0.0 && fps <= 1000.0) {
        return Err(invalid(
            what,
            format!("fps is {fps}, expected 0 < fps <= 1000"),
        ));
    }
    Ok(())
}

fn check_clips(clips: &[Clip]) -> Result<(), RenderError> {
    if clips.is_empty() {
        return Err(invalid("clips", "no clips to draw".into()));
    }
    for (c, clip) in clips.iter().enumerate() {
        let what = || format!("clip {c} ({:?})", clip.label);
        if clip.joints.is_empty() {
            return Err(invalid(what(), "has no frames".into()));
        }
        for (f, pose) in clip.joints.iter().enumerate() {
            for (j, p) in pose.iter().enumerate() {
                if !p.iter().all(|v| v.is_finite()) {
                    return Err(invalid(
                        what(),
                        format!(
                            "frame {f}, joint {j} ({}) is not finite: {p:?}",
                            JOINT_NAMES[j]
                        ),
                    ));
                }
            }
        }
        if let Some(b) = clip.workspace {
            NormalisedBox::new(b).map_err(|e| invalid(what(), e.to_string()))?;
        }
    }
    Ok(())
}

fn check_audio(what: &str, samples: &[f32], rate: u32) -> Result<(), RenderError> {
    if rate == 0 {
        return Err(invalid(what, "sample rate is 0 Hz".into()));
    }
    if let Some(i) = samples.iter().position(|s| !s.is_finite()) {
        return Err(invalid(
            what,
            format!("sample {i} is {} (not finite)", samples[i]),
        ));
    }
    Ok(())
}

/// Frames to write: at least one, all the same non-zero size, each with the right byte count.
/// Returns (width, height).
fn check_frames(path: &Path, frames: &[Image]) -> Result<(u32, u32), RenderError> {
    let what = || path.display().to_string();
    let Some(first) = frames.first() else {
        return Err(invalid(what(), "no frames to write".into()));
    };
    let (w, h) = (first.width, first.height);
    if w == 0 || h == 0 {
        return Err(invalid(what(), format!("frame 0 is {w}×{h} pixels")));
    }
    for (i, f) in frames.iter().enumerate() {
        if (f.width, f.height) != (w, h) {
            return Err(invalid(
                what(),
                format!(
                    "frame {i} is {}×{} pixels, frame 0 is {w}×{h}",
                    f.width, f.height
                ),
            ));
        }
        let expected = u64::from(w) * u64::from(h) * 3;
        if f.rgb.len() as u64 != expected {
            return Err(invalid(
                what(),
                format!(
                    "frame {i} has {} bytes, expected {expected} for {w}×{h} RGB",
                    f.rgb.len()
                ),
            ));
        }
    }
    Ok((w, h))
}

fn io_error<'a>(
    path: &'a Path,
    action: &'static str,
) -> impl FnOnce(std::io::Error) -> RenderError + 'a {
    move |source| RenderError::Io {
        path: path.to_path_buf(),
        action,
        source,
    }
}

// ---------------------------------------------------------------------------------------------
// Buffers.

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult = Result<(), Box<dyn std::error::Error>>;

/// Runs `draw` on a plotters area over `buf` (`size`, RGB). The backend drops pixels outside
/// the buffer, which is what clips every view to its own panel. A panic inside plotters (it
/// asserts in a few places) becomes this frame's error instead of ending the caller's run.
fn draw_with_plotters(
    buf: &mut [u8],
    size: (u32, u32),
    what: impl Fn() -> String,
    draw: impl FnOnce(&Area<'_>) -> DrawResult,
) -> Result<(), RenderError> {
    let drawn = panic::catch_unwind(AssertUnwindSafe(|| -> Result<(), String> {
        let root = BitMapBackend::with_buffer(buf, size).into_drawing_area();
        draw(&root).map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }));
    let message = match drawn {
        Ok(Ok(())) => return Ok(()),
        Ok(Err(message)) => message,
        Err(payload) => {
            let text = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            format!("plotters panicked: {text}")
        }
    };
    Err(RenderError::Draw {
        what: what(),
        message,
    })
}

/// Copies the `size` rectangle at `at` of an image `width` pixels wide into `out`.
fn copy_rect(src: &[u8], width: u32, at: (u32, u32), size: (u32, u32), out: &mut [u8]) {
    let row = size.0 as usize * 3;
    for y in 0..size.1 as usize {
        let start = ((at.1 as usize + y) * width as usize + at.0 as usize) * 3;
        out[y * row..(y + 1) * row].copy_from_slice(&src[start..start + row]);
    }
}

/// Writes `rect` (`size`, RGB) into an image `width` pixels wide at `at`.
fn paste_rect(dst: &mut [u8], width: u32, at: (u32, u32), size: (u32, u32), rect: &[u8]) {
    let row = size.0 as usize * 3;
    for y in 0..size.1 as usize {
        let start = ((at.1 as usize + y) * width as usize + at.0 as usize) * 3;
        dst[start..start + row].copy_from_slice(&rect[y * row..(y + 1) * row]);
    }
}

#[cfg(test)]
mod tests;
