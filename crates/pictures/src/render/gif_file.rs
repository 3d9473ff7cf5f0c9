//! Animated GIF output with one fixed global palette.
//!
//! Per-frame NeuQuant (the `gif` crate's `Frame::from_rgb`) is slow and gives every frame its
//! own palette, so colours flicker between frames. Our pictures use few colours, so one fixed
//! 256-entry palette serves all: first every drawing colour exactly, then a 65-step grey ramp
//! (black to white in steps of 4: text, greys and their antialiasing), a 16-step ramp from each
//! of the three chromatic colours (both arms, warning) towards white (their antialiased edges),
//! and a 5×5×5 colour cube (levels 0, 64, 128, 191, 255) for anything else, such as one
//! colour's edge blended over another's. Each pixel becomes its nearest palette entry
//! (Euclidean in RGB, first entry on ties), so the quantisation error is:
//!
//! * 0 for every drawing colour at full strength (most of the picture);
//! * at most 2 per channel for greys, and at most 8 per channel for a chromatic colour blended
//!   with white (half a ramp step);
//! * in the worst case (a blend of two chromatic colours) at most the distance to the nearest
//!   cube point, 32·√3 ≈ 55.4 in RGB distance.
//!
//! Frames after the first store only the rectangle that changed since the previous frame (with
//! "keep" disposal), which shrinks files several-fold since most of a frame is still.

use std::borrow::Cow;
use std::collections::HashMap;
use std::io::{BufWriter, Write};
use std::path::Path;
use std::sync::OnceLock;

use super::{check_fps, check_frames, draw, invalid, io_error, Image, RenderError};

/// Frame delay of a GIF at `fps`, in hundredths of a second: `100 / fps` rounded (15 fps → 7 cs,
/// so a GIF plays at 14.3 fps, 5 % slow: the format cannot say 6⅔ cs), at least 2 because
/// browsers play shorter delays as 10 cs.
pub fn gif_delay_cs(fps: f64) -> u16 {
    (100.0 / fps).round().clamp(2.0, f64::from(u16::MAX)) as u16
}

/// Writes `frames` as an animated GIF at `fps` (finite, 0 < fps ≤ 1000; the delay is
/// [`gif_delay_cs`]), looping forever, through a temporary file beside `path` that is renamed
/// over it, so a failure never leaves a partial GIF (an older file survives untouched). Colours
/// are quantised to the fixed palette of this module's doc.
///
/// Errors: [`RenderError::InvalidInput`] for no frames, frames of different sizes or byte
/// counts, a side over 65 535 pixels or a bad fps; [`RenderError::Io`] and
/// [`RenderError::Encode`] for writing failures. All name `path`.
pub fn write_gif(path: &Path, frames: &[Image], fps: f64) -> Result<(), RenderError> {
    let (w, h) = check_frames(path, frames)?;
    check_fps(&path.display().to_string(), fps)?;
    if w > u32::from(u16::MAX) || h > u32::from(u16::MAX) {
        return Err(invalid(
            path.display().to_string(),
            format!("a GIF is at most 65535 pixels on a side, the frames are {w}×{h}"),
        ));
    }
    let (w16, h16) = (w as u16, h as u16);
    let delay = gif_delay_cs(fps);
    let palette = palette();
    let mut quantiser = Quantiser::new(palette);
    let encode_error = |e: gif::EncodingError| match e {
        gif::EncodingError::Io(source) => RenderError::Io {
            path: path.to_path_buf(),
            action: "writing the GIF",
            source,
        },
        other => RenderError::Encode {
            path: path.to_path_buf(),
            message: other.to_string(),
        },
    };

    let mut temp = gestadapt_formats::atomic::temp_beside(path)
        .map_err(io_error(path, "creating a temporary file beside the GIF"))?;
    {
        let flat: Vec<u8> = palette.iter().flatten().copied().collect();
        let writer = BufWriter::new(temp.as_file_mut());
        let mut encoder = gif::Encoder::new(writer, w16, h16, &flat).map_err(encode_error)?;
        encoder
            .set_repeat(gif::Repeat::Infinite)
            .map_err(encode_error)?;
        let mut previous: Option<Vec<u8>> = None;
        for image in frames {
            let indices = quantiser.indices(&image.rgb);
            let rect = match &previous {
                None => Rect { x: 0, y: 0, w, h },
                // A still frame still needs an image block: one unchanged pixel.
                Some(prev) => changed_rect(prev, &indices, w, h).unwrap_or(Rect {
                    x: 0,
                    y: 0,
                    w: 1,
                    h: 1,
                }),
            };
            let frame = gif::Frame {
                delay,
                dispose: gif::DisposalMethod::Keep,
                left: rect.x as u16,
                top: rect.y as u16,
                width: rect.w as u16,
                height: rect.h as u16,
                buffer: Cow::Owned(crop(&indices, w, rect)),
                ..gif::Frame::default()
            };
            encoder.write_frame(&frame).map_err(encode_error)?;
            previous = Some(indices);
        }
        let mut writer = encoder.into_inner().map_err(encode_error)?;
        writer.flush().map_err(io_error(path, "writing the GIF"))?;
    }
    temp.as_file()
        .sync_all()
        .map_err(io_error(path, "writing the GIF"))?;
    temp.persist(path)
        .map_err(|e| e.error)
        .map_err(io_error(path, "moving the finished GIF into place"))?;
    Ok(())
}

/// The fixed global palette of this module's doc, at most 256 entries, drawing colours first.
pub(super) fn palette() -> &'static [[u8; 3]] {
    static PALETTE: OnceLock<Vec<[u8; 3]>> = OnceLock::new();
    PALETTE.get_or_init(|| {
        let mut all = draw::drawing_colours();
        all.extend((0..=63).map(|k| [(k * 4) as u8; 3]));
        all.push([255; 3]);
        for c in draw::chromatic_colours() {
            for k in 1..16 {
                all.push(c.map(|v| {
                    let v = f64::from(v);
                    (v + (255.0 - v) * f64::from(k) / 16.0).round() as u8
                }));
            }
        }
        const CUBE: [u8; 5] = [0, 64, 128, 191, 255];
        for r in CUBE {
            for g in CUBE {
                for b in CUBE {
                    all.push([r, g, b]);
                }
            }
        }
        let mut seen = std::collections::HashSet::new();
        all.retain(|c| seen.insert(*c));
        // Held to 256 by a test; truncating keeps a GIF valid should a colour be added.
        all.truncate(256);
        all
    })
}

/// Nearest-palette-entry lookup with a cache: the pictures have a few thousand distinct
/// colours at most, and runs of one colour skip even the cache.
struct Quantiser<'p> {
    palette: &'p [[u8; 3]],
    cache: HashMap<[u8; 3], u8>,
}

impl<'p> Quantiser<'p> {
    fn new(palette: &'p [[u8; 3]]) -> Self {
        Quantiser {
            palette,
            cache: HashMap::new(),
        }
    }

    fn nearest(&mut self, c: [u8; 3]) -> u8 {
        let palette = self.palette;
        *self.cache.entry(c).or_insert_with(|| nearest(palette, c))
    }

    fn indices(&mut self, rgb: &[u8]) -> Vec<u8> {
        let mut out = Vec::with_capacity(rgb.len() / 3);
        let mut last: Option<([u8; 3], u8)> = None;
        for px in rgb.chunks_exact(3) {
            let c = [px[0], px[1], px[2]];
            let index = match last {
                Some((prev, i)) if prev == c => i,
                _ => self.nearest(c),
            };
            last = Some((c, index));
            out.push(index);
        }
        out
    }
}

pub(super) fn nearest(palette: &[[u8; 3]], c: [u8; 3]) -> u8 {
    let distance = |p: &[u8; 3]| -> i32 {
        (0..3)
            .map(|k| (i32::from(p[k]) - i32::from(c[k])).pow(2))
            .sum()
    };
    let mut best = (0usize, i32::MAX);
    for (i, p) in palette.iter().enumerate() {
        let d = distance(p);
        if d < best.1 {
            best = (i, d);
        }
    }
    best.0 as u8
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x: u32,
    y: u32,
    w: u32,
    h: u32,
}

/// The smallest rectangle holding every pixel that differs between two index images.
fn changed_rect(a: &[u8], b: &[u8], w: u32, h: u32) -> Option<Rect> {
    let (w, h) = (w as usize, h as usize);
    let row = |y: usize| (&a[y * w..(y + 1) * w], &b[y * w..(y + 1) * w]);
    let y0 = (0..h).find(|&y| row(y).0 != row(y).1)?;
    let y1 = (y0..h).rev().find(|&y| row(y).0 != row(y).1)?;
    let (mut x0, mut x1) = (w, 0);
    for y in y0..=y1 {
        let (ra, rb) = row(y);
        if let Some(first) = (0..w).find(|&x| ra[x] != rb[x]) {
            x0 = x0.min(first);
            let last = (first..w).rev().find(|&x| ra[x] != rb[x]).unwrap_or(first);
            x1 = x1.max(last);
        }
    }
    Some(Rect {
        x: x0 as u32,
        y: y0 as u32,
        w: (x1 - x0 + 1) as u32,
        h: (y1 - y0 + 1) as u32,
    })
}

fn crop(indices: &[u8], w: u32, r: Rect) -> Vec<u8> {
    let mut out = Vec::with_capacity(r.w as usize * r.h as usize);
    for y in r.y..r.y + r.h {
        let start = (y * w + r.x) as usize;
        out.extend_from_slice(&indices[start..start + r.w as usize]);
    }
    out
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    /// Decodes a GIF into its full RGB frames (compositing sub-rectangles over the previous
    /// frame, as "keep" disposal says) and returns them with the repeat setting.
    pub(crate) fn decode(path: &Path) -> (Vec<Image>, gif::Repeat) {
        let mut options = gif::DecodeOptions::new();
        options.set_color_output(gif::ColorOutput::Indexed);
        let mut decoder = options
            .read_info(std::fs::File::open(path).unwrap())
            .unwrap();
        let (w, h) = (u32::from(decoder.width()), u32::from(decoder.height()));
        let global = decoder.global_palette().unwrap().to_vec();
        let mut canvas = vec![0u8; w as usize * h as usize];
        let mut frames = Vec::new();
        while let Some(frame) = decoder.read_next_frame().unwrap() {
            assert_eq!(frame.dispose, gif::DisposalMethod::Keep);
            for y in 0..u32::from(frame.height) {
                for x in 0..u32::from(frame.width) {
                    let src = (y * u32::from(frame.width) + x) as usize;
                    let dst = ((y + u32::from(frame.top)) * w + x + u32::from(frame.left)) as usize;
                    canvas[dst] = frame.buffer[src];
                }
            }
            let rgb = canvas
                .iter()
                .flat_map(|&i| {
                    let i = usize::from(i) * 3;
                    [global[i], global[i + 1], global[i + 2]]
                })
                .collect();
            frames.push(Image {
                width: w,
                height: h,
                rgb,
            });
        }
        let repeat = decoder.repeat();
        (frames, repeat)
    }

    #[test]
    fn palette_fits_and_holds_every_drawing_colour_exactly() {
        let p = palette();
        assert!(p.len() <= 256, "{} entries", p.len());
        // 14 drawing colours, 65 greys, 45 ramp shades, 125 cube points, less repeats.
        assert!(p.len() > 200, "{} entries", p.len());
        for c in draw::drawing_colours() {
            assert_eq!(p[usize::from(nearest(p, c))], c);
        }
    }

    #[test]
    fn quantisation_error_is_within_the_documented_bounds() {
        let p = palette();
        let err = |c: [u8; 3]| {
            let q = p[usize::from(nearest(p, c))];
            (0..3)
                .map(|k| (i32::from(q[k]) - i32::from(c[k])).abs())
                .max()
                .unwrap()
        };
        let dist = |c: [u8; 3]| {
            let q = p[usize::from(nearest(p, c))];
            (0..3)
                .map(|k| f64::from((i32::from(q[k]) - i32::from(c[k])).pow(2)))
                .sum::<f64>()
                .sqrt()
        };
        for v in 0..=255u8 {
            assert!(err([v; 3]) <= 2, "grey {v}");
        }
        for c in draw::chromatic_colours() {
            for a in 0..=100 {
                let t = f64::from(a) / 100.0;
                let blend = c.map(|v| (f64::from(v) * t + 255.0 * (1.0 - t)).round() as u8);
                assert!(err(blend) <= 8, "{c:?} at {t}: {blend:?}");
            }
        }
        // Any colour at all: a coarse sweep of the cube.
        for r in (0..=255).step_by(5) {
            for g in (0..=255).step_by(5) {
                for b in (0..=255).step_by(5) {
                    let c = [r as u8, g as u8, b as u8];
                    assert!(dist(c) <= 32.0 * 3f64.sqrt() + 1e-9, "{c:?}");
                }
            }
        }
    }

    #[test]
    fn changed_rect_bounds_the_differences() {
        let a = vec![0u8; 6 * 4];
        let mut b = a.clone();
        assert_eq!(changed_rect(&a, &b, 6, 4), None);
        b[6 + 4] = 1; // (4, 1)
        b[3 * 6 + 1] = 2; // (1, 3)
        let r = changed_rect(&a, &b, 6, 4).unwrap();
        assert_eq!(
            r,
            Rect {
                x: 1,
                y: 1,
                w: 4,
                h: 3
            }
        );
        assert_eq!(crop(&b, 6, r), [0, 0, 0, 1, 0, 0, 0, 0, 2, 0, 0, 0]);
    }

    #[test]
    fn delays_round_and_stay_playable() {
        assert_eq!(gif_delay_cs(15.0), 7);
        assert_eq!(gif_delay_cs(25.0), 4);
        assert_eq!(gif_delay_cs(10.0), 10);
        assert_eq!(gif_delay_cs(100.0), 2);
        assert_eq!(gif_delay_cs(0.001), u16::MAX);
    }
}
