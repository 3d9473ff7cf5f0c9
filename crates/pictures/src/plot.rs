//! PNG figures for the statistics report and the retargeting: scatter plots, heatmaps with contour outlines,
//! stacked bar charts and overlaid histograms. Owns drawing only; the numbers come from the
//! caller.
//!
//! Every figure is drawn into an in-memory RGB buffer first and only then encoded, to a hidden
//! sibling file that is renamed over the target, so a failure never leaves a half-written PNG at
//! the caller's path (an older file there survives untouched). Text uses DejaVu Sans embedded in
//! the binary, so figures render identically on a bare machine without system fonts or
//! fontconfig.
//!
//! Non-finite input (NaN or infinite points, values, grid geometry) is rejected with
//! [`PlotError::InvalidInput`] rather than skipped: a NaN reaching a report figure is a bug
//! upstream, and silently dropping it would make the figure disagree with the report's tables.

use std::error::Error;
use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use gestadapt_formats::atomic;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
use tempfile::NamedTempFile;

/// Why a figure could not be written. Every variant names the target path.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The caller's data cannot be drawn (shape mismatch, non-finite value, empty range, ...);
    /// nothing was written.
    #[error("{path}: invalid input: {message}")]
    InvalidInput {
        /// The figure that was to be written.
        path: PathBuf,
        /// What is wrong with the input, naming the offending series, row or field.
        message: String,
    },
    /// Drawing or PNG encoding failed (including the embedded font failing to load);
    /// nothing was written at `path`.
    #[error("{path}: {message}")]
    Draw {
        /// The figure that was to be written.
        path: PathBuf,
        /// plotters' or the encoder's description of the failure.
        message: String,
    },
    /// Moving the finished PNG into place failed; nothing was written at `path`.
    #[error("{path}: {action}: {source}")]
    Io {
        /// The figure that was to be written.
        path: PathBuf,
        /// The step that failed.
        action: &'static str,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// The Okabe-Ito colours, reordered so that the first six (one per corpus) all contrast well with
/// a white background; black and the pale yellow come last.
const OKABE_ITO: [RGBColor; 8] = [
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 114, 178),   // blue
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(0, 0, 0),       // black
    RGBColor(240, 228, 66),  // yellow
];

/// Fixed categorical palette (colour-blind safe, Okabe-Ito), so that a corpus keeps its colour
/// across figures: `palette(i)` for the i-th corpus. It has 8 colours and wraps around
/// (`palette(i) == palette(i % 8)`).
pub fn palette(i: usize) -> RGBColor {
    OKABE_ITO[i % OKABE_ITO.len()]
}

/// One labelled point set for [`scatter`]; `points` are `[x, y]` in the caller's axis units.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// `[x, y]` pairs; every coordinate must be finite.
    pub points: Vec<[f32; 2]>,
}

/// A 2-D grid of counts: cell (i, j) covers x in [x0 + i*cell, x0 + (i+1)*cell), y likewise;
/// `counts[j * nx + i]` (row j = y index). `x0`, `y0` and `cell` are in metres; `cell > 0`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Grid {
    /// Left edge of column 0, in metres.
    pub x0: f64,
    /// Bottom edge of row 0, in metres.
    pub y0: f64,
    /// Side of a (square) cell, in metres; finite and > 0.
    pub cell: f64,
    /// Number of columns (x direction); > 0.
    pub nx: usize,
    /// Number of rows (y direction); > 0.
    pub ny: usize,
    /// `nx * ny` counts, row-major with row j = y index: `counts[j * nx + i]`.
    pub counts: Vec<u32>,
}

/// An outline to draw over a heatmap: cells where `mask[j * nx + i]` is true form the region
/// (`mask.len() == nx * ny` of the grid); the outline is every cell edge between a true and a
/// false (or outside) cell, drawn in the palette colour `palette(colour)`, with a legend entry.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Outline {
    /// Legend text.
    pub label: String,
    /// Palette index: the outline is drawn in `palette(colour)`.
    pub colour: usize,
    /// `nx * ny` flags laid out like [`Grid::counts`]; true cells form the region.
    pub mask: Vec<bool>,
}

/// Data for [`stacked_bars`]: `values[category][segment]` is a non-negative count, so `values`
/// has `categories.len()` rows of `segments.len()` entries each. Segment `s` is drawn in
/// `palette(s)`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bars {
    /// One bar per category, drawn top to bottom in this order, labelled on the y axis.
    pub categories: Vec<String>,
    /// Segment names, stacked left to right in this order and listed in the legend.
    pub segments: Vec<String>,
    /// `values[category][segment]`: finite counts >= 0.
    pub values: Vec<Vec<f64>>,
}

/// Size of the scatter, bar and histogram figures in pixels.
const FIGURE: (u32, u32) = (900, 700);
/// Size of the heatmap figure: a little taller, since its square-ish plot shares the width with
/// the colour bar.
const HEATMAP_FIGURE: (u32, u32) = (900, 760);

pub(crate) const FAMILY: &str = "sans-serif";
const TITLE_PX: u32 = 24;
const AXIS_DESC_PX: u32 = 18;
const TICK_PX: u32 = 15;
const LEGEND_PX: u32 = 16;
/// Vertical space reserved for the title at the top of every figure.
const TITLE_AREA: i32 = 50;
const X_LABEL_AREA: i32 = 60;
/// Most tick labels per axis.
const TICKS: usize = 8;
const Y_LABEL_AREA: i32 = 80;

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult<T> = Result<T, Box<dyn Error>>;

/// Scatter of several labelled point sets, each its own palette colour (`palette(k)` for
/// `series[k]`), small translucent dots (more transparent the more points there are, so dense
/// regions stay readable), a legend in the plot corner that hides the fewest points, axis
/// labels and a title. Empty series are listed in the legend but draw nothing. Axis ranges cover
/// all points with a 5 % margin (0..1 on both axes when there are no points).
///
/// Writes a 900x700 PNG atomically. Errors: [`PlotError::InvalidInput`] for a non-finite
/// coordinate (nothing is written), [`PlotError::Draw`]/[`PlotError::Io`] for drawing or
/// writing failures.
pub fn scatter(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<(), PlotError> {
    scatter_frame(path, title, x_label, y_label, series).map(|_| ())
}

/// Heatmap of `grid.counts`: 0 is left white, counts >= 1 follow a viridis approximation,
/// linearly in the count or, with `log`, in its logarithm (counts 1 .. max). A colour bar shows
/// the count scale; axes are in metres (labels from the caller, e.g. "x (m)") with equal aspect
/// (one metre is as long on both axes). Outlines are drawn on top with a white halo so they stay
/// visible over any cell colour, and listed in a legend placed in the plot corner that hides the
/// least data.
///
/// Writes a 900x760 PNG atomically. Errors: [`PlotError::InvalidInput`] (nothing is written)
/// when `nx` or `ny` is 0, `counts.len() != nx * ny`, an outline's `mask.len() != nx * ny`, or
/// `x0`, `y0`, `cell` are not finite or `cell <= 0`; [`PlotError::Draw`]/[`PlotError::Io`] for
/// drawing or writing failures.
pub fn heatmap(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    grid: &Grid,
    outlines: &[Outline],
    log: bool,
) -> Result<(), PlotError> {
    heatmap_frame(path, title, x_label, y_label, grid, outlines, log).map(|_| ())
}

/// Horizontal stacked bars: one bar per category (top to bottom in the given order), segments
/// left to right in the given order, segment `s` in `palette(s)`, with a legend row above the
/// plot. Values are counts; the x axis runs from 0 to the largest total (0..1 when all are 0).
///
/// Writes a 900x700 PNG atomically. Errors: [`PlotError::InvalidInput`] (nothing is written)
/// when `values` does not have `categories.len()` rows of `segments.len()` entries or holds a
/// negative or non-finite value; [`PlotError::Draw`]/[`PlotError::Io`] for drawing or writing
/// failures.
pub fn stacked_bars(path: &Path, title: &str, x_label: &str, bars: &Bars) -> Result<(), PlotError> {
    bars_frame(path, title, x_label, bars).map(|_| ())
}

/// Overlaid histograms of several samples (translucent fill under a step outline), sample `k` in
/// `palette(k)`, with a legend; all share `bins` equal bins over `range = (lo, hi)` (x in the
/// caller's unit, e.g. cm; y is the count per bin). As with numpy, values outside `range` are
/// not counted and the last bin is closed (`hi` falls into it).
///
/// Writes a 900x700 PNG atomically. Errors: [`PlotError::InvalidInput`] (nothing is written)
/// when `bins` is 0 or above 10 000, `range` is not finite with `lo < hi`, or a sample holds a non-finite value;
/// [`PlotError::Draw`]/[`PlotError::Io`] for drawing or writing failures.
pub fn histograms(
    path: &Path,
    title: &str,
    x_label: &str,
    samples: &[(String, Vec<f64>)],
    range: (f64, f64),
    bins: usize,
) -> Result<(), PlotError> {
    histograms_frame(path, title, x_label, samples, range, bins).map(|_| ())
}

// ---------------------------------------------------------------------------------------------
// Layout: where the data lands in pixels (also what the tests use to find it).

/// The plot area of a finished figure and the data range it shows. Mirrors plotters' own
/// mapping of `RangedCoordf64` onto a Cartesian plot area, so pixel-space drawing (outlines,
/// legend placement) lines up exactly with what plotters drew in data space.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    /// Leftmost and rightmost pixel column of the plot area (inclusive).
    px_x: (i32, i32),
    /// Bottom and top pixel row of the plot area (inclusive; bottom > top).
    px_y: (i32, i32),
    x: (f64, f64),
    y: (f64, f64),
}

impl Frame {
    fn from_area<X: Ranged, Y: Ranged>(
        area: &DrawingArea<BitMapBackend<'_>, Cartesian2d<X, Y>>,
        x: (f64, f64),
        y: (f64, f64),
    ) -> Self {
        let (xr, yr) = area.get_pixel_range();
        Frame {
            px_x: (xr.start, xr.end - 1),
            px_y: (yr.end - 1, yr.start),
            x,
            y,
        }
    }

    /// Pixel of data point (x, y), rounded exactly as plotters rounds it.
    fn to_px(self, x: f64, y: f64) -> (i32, i32) {
        (
            map_axis(x, self.x, self.px_x),
            map_axis(y, self.y, self.px_y),
        )
    }

    /// The plot area as a pixel rectangle (x0, y0, x1, y1), inclusive.
    fn rect(self) -> PxRect {
        PxRect {
            x0: self.px_x.0,
            y0: self.px_y.1,
            x1: self.px_x.1,
            y1: self.px_y.0,
        }
    }
}

/// plotters' `RangedCoordf64::map`: floor towards the start of the pixel range.
fn map_axis(v: f64, (lo, hi): (f64, f64), (p0, p1): (i32, i32)) -> i32 {
    let t = (v - lo) / (hi - lo);
    let len = f64::from(p1 - p0);
    if p1 >= p0 {
        p0 + (len * t + 1e-3).floor() as i32
    } else {
        p0 + (len * t - 1e-3).ceil() as i32
    }
}

/// An inclusive pixel rectangle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PxRect {
    x0: i32,
    y0: i32,
    x1: i32,
    y1: i32,
}

impl PxRect {
    fn around(x: i32, y: i32, r: i32) -> Self {
        PxRect {
            x0: x - r,
            y0: y - r,
            x1: x + r,
            y1: y + r,
        }
    }

    fn spanning((xa, ya): (i32, i32), (xb, yb): (i32, i32)) -> Self {
        PxRect {
            x0: xa.min(xb),
            y0: ya.min(yb),
            x1: xa.max(xb),
            y1: ya.max(yb),
        }
    }

    fn overlap(&self, o: &PxRect) -> i64 {
        let w = i64::from(self.x1.min(o.x1)) - i64::from(self.x0.max(o.x0)) + 1;
        let h = i64::from(self.y1.min(o.y1)) - i64::from(self.y0.max(o.y0)) + 1;
        if w > 0 && h > 0 {
            w * h
        } else {
            0
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Rendering and atomic writing.

/// Registers the embedded font once per process; every later call sees the first outcome.
pub(crate) fn ensure_font(path: &Path) -> Result<(), PlotError> {
    static FONT: OnceLock<Result<(), String>> = OnceLock::new();
    FONT.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, dejavu::sans::regular())
            .map_err(|_| "the embedded DejaVu Sans font could not be parsed".to_string())
    })
    .clone()
    .map_err(|message| PlotError::Draw {
        path: path.to_path_buf(),
        message,
    })
}

/// Draws with `draw` into a white in-memory bitmap of `size`, then writes it to `path` as a PNG
/// atomically. Returns whatever layout `draw` reports.
fn render<T>(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&Area<'_>) -> DrawResult<T>,
) -> Result<T, PlotError> {
    // Checked before drawing so that a bad path fails fast.
    let tmp = temp_sibling(path)?;
    ensure_font(path)?;
    let draw_error = |message: String| PlotError::Draw {
        path: path.to_path_buf(),
        message,
    };
    let mut buf = vec![255u8; size.0 as usize * size.1 as usize * 3];
    // A report run draws dozens of figures; a panic inside plotters (it asserts in a few
    // places) must become this figure's error rather than end the run.
    let drawn = panic::catch_unwind(AssertUnwindSafe(|| -> Result<T, String> {
        let root = BitMapBackend::with_buffer(&mut buf, size).into_drawing_area();
        let out = draw(&root).map_err(|e| format!("drawing failed: {e}"))?;
        root.present().map_err(|e| format!("drawing failed: {e}"))?;
        Ok(out)
    }));
    let out = match drawn {
        Ok(r) => r.map_err(draw_error)?,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            return Err(draw_error(format!("drawing panicked: {what}")));
        }
    };
    write_png_atomically(path, tmp, &buf, size)?;
    Ok(out)
}

/// A temporary file beside `path` for the PNG to be encoded into
/// ([`atomic::temp_beside`]). Its name ends in `.png` because plotters'
/// encoder picks the format from the extension.
fn temp_sibling(path: &Path) -> Result<NamedTempFile, PlotError> {
    if path.file_name().is_none() {
        return Err(invalid(path, "the path has no file name".into()));
    }
    // A PNG that cannot be started is a failed drawing, as one that cannot
    // be encoded is; only the final rename is an I/O error of its own.
    atomic::temp_beside_with_suffix(path, ".png").map_err(|e| PlotError::Draw {
        path: path.to_path_buf(),
        message: format!("creating a temporary file beside it: {e}"),
    })
}

/// Encodes `rgb` into `tmp`, syncs it, then renames it over `path`; `tmp`
/// is removed on any failure (it is a [`NamedTempFile`]).
fn write_png_atomically(
    path: &Path,
    tmp: NamedTempFile,
    rgb: &[u8],
    (w, h): (u32, u32),
) -> Result<(), PlotError> {
    let encoded = {
        let mut backend = BitMapBackend::new(tmp.path(), (w, h));
        let r = backend
            .blit_bitmap((0, 0), (w, h), rgb)
            .and_then(|()| backend.present());
        // On failure the backend's Drop retries the write; `tmp` goes below.
        drop(backend);
        r
    };
    if let Err(e) = encoded {
        return Err(PlotError::Draw {
            path: path.to_path_buf(),
            message: format!("encoding the PNG to {} failed: {e}", tmp.path().display()),
        });
    }
    let io_error = |action| {
        move |source| PlotError::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    };
    tmp.as_file()
        .sync_all()
        .map_err(io_error("syncing the finished PNG"))?;
    tmp.persist(path)
        .map_err(|e| io_error("moving the finished PNG into place")(e.error))?;
    Ok(())
}

fn invalid(path: &Path, message: String) -> PlotError {
    PlotError::InvalidInput {
        path: path.to_path_buf(),
        message,
    }
}

// ---------------------------------------------------------------------------------------------
// Shared drawing pieces.

fn font(px: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, px).into_font()).color(&BLACK)
}

fn draw_title(root: &Area<'_>, title: &str) -> DrawResult<()> {
    let (w, _) = root.dim_in_pixel();
    let style = font(TITLE_PX).pos(Pos::new(HPos::Center, VPos::Top));
    root.draw(&Text::new(title.to_string(), (w as i32 / 2, 14), style))?;
    Ok(())
}

/// Axes, ticks, light grid and a closed box around the plot area.
fn draw_axes(
    chart: &mut ChartContext<'_, BitMapBackend<'_>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x_label: &str,
    y_label: &str,
) -> DrawResult<()> {
    // Fewer labels on a short or narrow axis (an extreme heatmap aspect) so they never collide.
    let (px_w, px_h) = chart.plotting_area().dim_in_pixel();
    let x_ticks = (px_w as usize / 80).clamp(2, TICKS);
    let y_ticks = (px_h as usize / 45).clamp(2, TICKS);
    let (xs, ys) = {
        let (x, y) = (chart.x_range(), chart.y_range());
        (
            tick_format((x.start, x.end), x_ticks),
            tick_format((y.start, y.end), y_ticks),
        )
    };
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .axis_desc_style(font(AXIS_DESC_PX))
        .label_style(font(TICK_PX))
        .bold_line_style(BLACK.mix(0.08))
        .light_line_style(TRANSPARENT)
        .x_labels(x_ticks)
        .y_labels(y_ticks)
        .x_label_formatter(&xs)
        .y_label_formatter(&ys)
        .draw()?;
    let (xr, yr) = chart.plotting_area().get_pixel_range();
    chart
        .plotting_area()
        .strip_coord_spec()
        .draw(&Rectangle::new(
            [(0, 0), (xr.end - xr.start - 1, yr.end - yr.start - 1)],
            BLACK.stroke_width(1),
        ))?;
    Ok(())
}

/// Tick label formatter for an axis over `range` with `count` labels: the fewest decimals that
/// show every tick plotters will place there exactly, the same for all ticks of the axis
/// ("0.5, 1.0, 1.5"; plotters' default prints "5000.0").
fn tick_format((lo, hi): (f64, f64), count: usize) -> impl Fn(&f64) -> String {
    let ticks = RangedCoordf64::from(lo..hi).key_points(count);
    let tolerance = 1e-9 * (hi - lo).abs().max(f64::MIN_POSITIVE);
    let digits = (0..=12)
        .find(|&d| {
            let scale = 10f64.powi(d);
            ticks
                .iter()
                .all(|t| ((t * scale).round() / scale - t).abs() <= tolerance)
        })
        .unwrap_or(12) as usize;
    move |v: &f64| {
        let s = format!("{v:.digits$}");
        // "-0.0" for a tick that is zero up to rounding noise.
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

/// 5 % margin around [lo, hi]; a degenerate or missing range gets a sensible width.
fn padded_range(lo: f64, hi: f64) -> (f64, f64) {
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= f64::EPSILON * lo.abs().max(hi.abs()) {
        let half = if lo == 0.0 { 0.5 } else { lo.abs() * 0.05 };
        return (lo - half, hi + half);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

#[derive(Debug, Clone, Copy)]
enum Swatch {
    /// A filled dot (scatter).
    Dot(RGBColor),
    /// A thick line (outline).
    Line(RGBColor),
    /// A solid block (bar segment).
    Block(RGBColor),
    /// A translucent block with a solid border (histogram).
    Patch(RGBColor),
}

const LEGEND_ROW: i32 = 24;
const LEGEND_PAD: i32 = 8;
const SWATCH_W: i32 = 24;
const SWATCH_GAP: i32 = 8;

fn text_width(root: &Area<'_>, text: &str, px: u32) -> DrawResult<i32> {
    if text.is_empty() {
        return Ok(0);
    }
    Ok(root.estimate_text_size(text, &font(px))?.0 as i32)
}

fn draw_swatch(root: &Area<'_>, swatch: Swatch, x: i32, cy: i32) -> DrawResult<()> {
    match swatch {
        Swatch::Dot(c) => {
            root.draw(&Circle::new((x + SWATCH_W / 2, cy), 5, c.filled()))?;
        }
        Swatch::Line(c) => {
            root.draw(&Rectangle::new(
                [(x, cy - 1), (x + SWATCH_W, cy + 1)],
                c.filled(),
            ))?;
        }
        Swatch::Block(c) => {
            root.draw(&Rectangle::new(
                [(x, cy - 7), (x + SWATCH_W, cy + 7)],
                c.filled(),
            ))?;
        }
        Swatch::Patch(c) => {
            root.draw(&Rectangle::new(
                [(x, cy - 7), (x + SWATCH_W, cy + 7)],
                c.mix(0.25).filled(),
            ))?;
            root.draw(&Rectangle::new(
                [(x, cy - 7), (x + SWATCH_W, cy + 7)],
                c.stroke_width(2),
            ))?;
        }
    }
    Ok(())
}

/// Size of a one-column boxed legend.
fn legend_size(root: &Area<'_>, entries: &[(&str, Swatch)]) -> DrawResult<(i32, i32)> {
    let mut text_w = 0;
    for (label, _) in entries {
        text_w = text_w.max(text_width(root, label, LEGEND_PX)?);
    }
    Ok((
        2 * LEGEND_PAD + SWATCH_W + SWATCH_GAP + text_w,
        2 * LEGEND_PAD + entries.len() as i32 * LEGEND_ROW,
    ))
}

/// A one-column legend in a slightly translucent box, top-left corner at `at`.
fn draw_legend(root: &Area<'_>, entries: &[(&str, Swatch)], at: (i32, i32)) -> DrawResult<()> {
    let (w, h) = legend_size(root, entries)?;
    let (x, y) = at;
    root.draw(&Rectangle::new(
        [(x, y), (x + w, y + h)],
        WHITE.mix(0.85).filled(),
    ))?;
    root.draw(&Rectangle::new(
        [(x, y), (x + w, y + h)],
        RGBColor(160, 160, 160).stroke_width(1),
    ))?;
    let style = font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center));
    for (k, (label, swatch)) in entries.iter().enumerate() {
        let cy = y + LEGEND_PAD + k as i32 * LEGEND_ROW + LEGEND_ROW / 2;
        draw_swatch(root, *swatch, x + LEGEND_PAD, cy)?;
        root.draw(&Text::new(
            label.to_string(),
            (x + LEGEND_PAD + SWATCH_W + SWATCH_GAP, cy),
            style.clone(),
        ))?;
    }
    Ok(())
}

/// Top-left corner for a legend of `size` inside `plot`: the corner (upper right, upper left,
/// lower left, lower right, first wins ties) whose box overlaps the least of `occupied`, like
/// matplotlib's "best".
fn best_corner(plot: PxRect, size: (i32, i32), occupied: &[PxRect]) -> (i32, i32) {
    const INSET: i32 = 10;
    let (w, h) = size;
    let left = plot.x0 + INSET;
    let right = plot.x1 - INSET - w;
    let top = plot.y0 + INSET;
    let bottom = plot.y1 - INSET - h;
    let corners = [(right, top), (left, top), (left, bottom), (right, bottom)];
    let mut best = corners[0];
    let mut best_cost = i64::MAX;
    for &(x, y) in &corners {
        let bx = PxRect {
            x0: x,
            y0: y,
            x1: x + w,
            y1: y + h,
        };
        let cost: i64 = occupied.iter().map(|r| bx.overlap(r)).sum();
        if cost < best_cost {
            best_cost = cost;
            best = (x, y);
        }
    }
    best
}

// ---------------------------------------------------------------------------------------------
// Scatter.

/// Dot opacity for `n` points in total: opaque enough to see a few dots, transparent enough that
/// dense clouds show their density (0.8 up to 1 000 points, 0.15 from 100 000, log-linear).
fn dot_alpha(n: usize) -> f64 {
    let decades = ((n.max(1) as f64).log10() - 3.0).clamp(0.0, 2.0);
    0.8 - decades / 2.0 * 0.65
}

fn scatter_frame(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
) -> Result<Frame, PlotError> {
    let (mut x_lo, mut x_hi, mut y_lo, mut y_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let mut total = 0usize;
    for s in series {
        for (k, p) in s.points.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(invalid(
                    path,
                    format!(
                        "series {:?} point {k} is not finite ({}, {})",
                        s.label, p[0], p[1]
                    ),
                ));
            }
            let (x, y) = (f64::from(p[0]), f64::from(p[1]));
            x_lo = x_lo.min(x);
            x_hi = x_hi.max(x);
            y_lo = y_lo.min(y);
            y_hi = y_hi.max(y);
        }
        total += s.points.len();
    }
    let xr = padded_range(x_lo, x_hi);
    let yr = padded_range(y_lo, y_hi);
    let alpha = dot_alpha(total);

    render(path, FIGURE, |root| {
        draw_title(root, title)?;
        let body = root.margin(TITLE_AREA, 10, 10, 25);
        let mut chart = ChartBuilder::on(&body)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        draw_axes(&mut chart, x_label, y_label)?;
        let frame = Frame::from_area(chart.plotting_area(), xr, yr);

        let mut occupied = Vec::with_capacity(total);
        for (k, s) in series.iter().enumerate() {
            let style = palette(k).mix(alpha).filled();
            chart.draw_series(
                s.points
                    .iter()
                    .map(|p| Circle::new((f64::from(p[0]), f64::from(p[1])), 2, style)),
            )?;
            occupied.extend(s.points.iter().map(|p| {
                let (px, py) = frame.to_px(f64::from(p[0]), f64::from(p[1]));
                PxRect::around(px, py, 2)
            }));
        }
        if !series.is_empty() {
            let entries: Vec<_> = series
                .iter()
                .enumerate()
                .map(|(k, s)| (s.label.as_str(), Swatch::Dot(palette(k))))
                .collect();
            let size = legend_size(root, &entries)?;
            draw_legend(root, &entries, best_corner(frame.rect(), size, &occupied))?;
        }
        Ok(frame)
    })
}

// ---------------------------------------------------------------------------------------------
// Heatmap.

/// Viridis sampled at eighths (matplotlib's table), linearly interpolated in between: close
/// enough to the perceptual original for a report figure, and dark at the low end so that even
/// a count of 1 stands out from the white background.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 45, 123),
    (59, 82, 139),
    (44, 114, 142),
    (33, 145, 140),
    (40, 174, 128),
    (94, 201, 98),
    (173, 220, 48),
    (253, 231, 37),
];

/// Viridis colour for `t` in [0, 1] (clamped).
fn viridis(t: f64) -> RGBColor {
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let pos = t * (VIRIDIS.len() - 1) as f64;
    let k = (pos.floor() as usize).min(VIRIDIS.len() - 2);
    let f = pos - k as f64;
    let lerp = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    let (a, b) = (VIRIDIS[k], VIRIDIS[k + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// How counts map onto the colour map: the top of the scale and linear or log.
#[derive(Debug, Clone, Copy)]
struct CountScale {
    max: f64,
    log: bool,
}

impl CountScale {
    fn new(max_count: u32, log: bool) -> Self {
        // A log scale needs at least one decade fraction above 1 to have any extent.
        let floor = if log { 2.0 } else { 1.0 };
        CountScale {
            max: f64::from(max_count).max(floor),
            log,
        }
    }

    /// Position of count `v` on the scale, 0 .. 1 (linear: 0 .. max; log: 1 .. max).
    fn t(&self, v: f64) -> f64 {
        if self.log {
            v.max(1.0).ln() / self.max.ln()
        } else {
            v / self.max
        }
    }

    /// Tick values for a colour bar `len_px` pixels long, at least ~30 px apart.
    fn ticks(&self, len_px: i32) -> Vec<f64> {
        let most = (len_px / 30).clamp(2, 6);
        if self.log {
            let mut ticks = Vec::new();
            let decades = self.max.log10().floor() as i32;
            // 1-2-5 within each decade while few decades leave room; else every k-th decade.
            let mults: &[f64] = if 3 * (decades + 1) <= most {
                &[1.0, 2.0, 5.0]
            } else {
                &[1.0]
            };
            let every = (decades + most) / most;
            for d in (0..=decades).step_by(every.max(1) as usize) {
                for &m in mults {
                    let v = m * 10f64.powi(d);
                    if v <= self.max * (1.0 + 1e-9) {
                        ticks.push(v);
                    }
                }
            }
            ticks
        } else {
            let step = nice_step(self.max / f64::from(most)).max(1.0);
            (0..)
                .map(|k| k as f64 * step)
                .take_while(|v| *v <= self.max * (1.0 + 1e-9))
                .collect()
        }
    }
}

/// 1, 2 or 5 times a power of ten, at least `raw`.
fn nice_step(raw: f64) -> f64 {
    if !(raw.is_finite() && raw > 0.0) {
        return 1.0;
    }
    let mag = 10f64.powf(raw.log10().floor());
    for m in [1.0, 2.0, 5.0, 10.0] {
        if m * mag >= raw {
            return m * mag;
        }
    }
    10.0 * mag
}

fn format_count(v: f64) -> String {
    if v >= 1e6 {
        let exp = v.log10().floor();
        let mant = v / 10f64.powf(exp);
        if (mant - mant.round()).abs() < 1e-9 {
            format!("{}e{}", mant.round(), exp)
        } else {
            format!("{mant:.1}e{exp}")
        }
    } else if (v - v.round()).abs() < 1e-9 {
        format!("{}", v.round())
    } else {
        format!("{v:.1}")
    }
}

fn validate_grid(path: &Path, grid: &Grid, outlines: &[Outline]) -> Result<usize, PlotError> {
    if grid.nx == 0 || grid.ny == 0 {
        return Err(invalid(
            path,
            format!("grid is {}x{} cells; both must be > 0", grid.nx, grid.ny),
        ));
    }
    let Some(n) = grid.nx.checked_mul(grid.ny) else {
        return Err(invalid(
            path,
            format!("grid {}x{} overflows", grid.nx, grid.ny),
        ));
    };
    if grid.counts.len() != n {
        return Err(invalid(
            path,
            format!(
                "grid counts has {} entries, expected nx*ny = {}*{} = {n}",
                grid.counts.len(),
                grid.nx,
                grid.ny
            ),
        ));
    }
    if !(grid.x0.is_finite() && grid.y0.is_finite() && grid.cell.is_finite() && grid.cell > 0.0) {
        return Err(invalid(
            path,
            format!(
                "grid origin ({}, {}) and cell {} must be finite with cell > 0",
                grid.x0, grid.y0, grid.cell
            ),
        ));
    }
    let (x1, y1) = (
        grid.x0 + grid.nx as f64 * grid.cell,
        grid.y0 + grid.ny as f64 * grid.cell,
    );
    // A cell too small to change x0 in f64 leaves no extent to map onto pixels.
    if !(x1.is_finite() && y1.is_finite() && x1 > grid.x0 && y1 > grid.y0) {
        return Err(invalid(
            path,
            format!(
                "grid extent x {}..{x1}, y {}..{y1} is empty or not finite",
                grid.x0, grid.y0
            ),
        ));
    }
    for o in outlines {
        if o.mask.len() != n {
            return Err(invalid(
                path,
                format!(
                    "outline {:?} mask has {} entries, expected nx*ny = {n}",
                    o.label,
                    o.mask.len()
                ),
            ));
        }
    }
    Ok(n)
}

/// Maximal straight runs of cell edges separating the region from the rest, in grid vertex
/// coordinates ((i, j) is the corner at x0 + i*cell, y0 + j*cell); merging runs keeps the
/// element count low and avoids joints inside straight edges.
fn outline_runs(mask: &[bool], nx: usize, ny: usize) -> Vec<((usize, usize), (usize, usize))> {
    let inside = |i: isize, j: isize| {
        i >= 0
            && j >= 0
            && (i as usize) < nx
            && (j as usize) < ny
            && mask[j as usize * nx + i as usize]
    };
    let mut runs = Vec::new();
    // Horizontal edges on the line y = j, between cell rows j-1 and j.
    for j in 0..=ny {
        let mut start = None;
        for i in 0..=nx {
            let edge =
                i < nx && inside(i as isize, j as isize - 1) != inside(i as isize, j as isize);
            match (edge, start) {
                (true, None) => start = Some(i),
                (false, Some(s)) => {
                    runs.push(((s, j), (i, j)));
                    start = None;
                }
                _ => {}
            }
        }
    }
    // Vertical edges on the line x = i, between cell columns i-1 and i.
    for i in 0..=nx {
        let mut start = None;
        for j in 0..=ny {
            let edge =
                j < ny && inside(i as isize - 1, j as isize) != inside(i as isize, j as isize);
            match (edge, start) {
                (true, None) => start = Some(j),
                (false, Some(s)) => {
                    runs.push(((i, s), (i, j)));
                    start = None;
                }
                _ => {}
            }
        }
    }
    runs
}

/// Pixel layout of the heatmap: plot area left/top and size, chosen for equal aspect.
fn heatmap_layout(grid: &Grid) -> (i32, i32, i32, i32) {
    const CB_RESERVE: i32 = CB_GAP + CB_WIDTH + CB_LABELS + 10;
    let (w, h) = (HEATMAP_FIGURE.0 as i32, HEATMAP_FIGURE.1 as i32);
    let avail_w = w - 10 - Y_LABEL_AREA - CB_RESERVE;
    let avail_h = h - TITLE_AREA - X_LABEL_AREA - 10;
    let dx = grid.nx as f64 * grid.cell;
    let dy = grid.ny as f64 * grid.cell;
    // plotters maps the data range onto (size - 1) pixels, so equal aspect is on that span.
    let s = (f64::from(avail_w - 1) / dx).min(f64::from(avail_h - 1) / dy);
    let pw = ((dx * s).round() as i32 + 1).clamp(2, avail_w);
    let ph = ((dy * s).round() as i32 + 1).clamp(2, avail_h);
    let left = (w - (Y_LABEL_AREA + pw + CB_RESERVE)) / 2 + Y_LABEL_AREA;
    let top = TITLE_AREA + (avail_h - ph) / 2;
    (left, top, pw, ph)
}

const CB_GAP: i32 = 30;
const CB_WIDTH: i32 = 22;
const CB_LABELS: i32 = 70;

fn draw_colour_bar(root: &Area<'_>, scale: CountScale, x: i32, top: i32, h: i32) -> DrawResult<()> {
    let bottom = top + h - 1;
    for r in top..=bottom {
        let t = f64::from(bottom - r) / f64::from((h - 1).max(1));
        root.draw(&Rectangle::new(
            // One pixel row; plotters fills nothing for a rectangle of zero height.
            [(x, r), (x + CB_WIDTH - 1, r + 1)],
            viridis(t).filled(),
        ))?;
    }
    root.draw(&Rectangle::new(
        [(x, top), (x + CB_WIDTH - 1, bottom)],
        BLACK.stroke_width(1),
    ))?;
    let style = font(TICK_PX).pos(Pos::new(HPos::Left, VPos::Center));
    for v in scale.ticks(h) {
        let y = bottom - (scale.t(v) * f64::from(h - 1)).round() as i32;
        root.draw(&PathElement::new(
            vec![(x + CB_WIDTH - 1, y), (x + CB_WIDTH + 4, y)],
            BLACK.stroke_width(1),
        ))?;
        root.draw(&Text::new(
            format_count(v),
            (x + CB_WIDTH + 8, y),
            style.clone(),
        ))?;
    }
    let caption = if scale.log { "count (log)" } else { "count" };
    let style = font(TICK_PX).pos(Pos::new(HPos::Left, VPos::Bottom));
    root.draw(&Text::new(caption, (x, top - 8), style))?;
    Ok(())
}

fn heatmap_frame(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    grid: &Grid,
    outlines: &[Outline],
    log: bool,
) -> Result<Frame, PlotError> {
    validate_grid(path, grid, outlines)?;
    let (nx, ny, cell) = (grid.nx, grid.ny, grid.cell);
    let xr = (grid.x0, grid.x0 + nx as f64 * cell);
    let yr = (grid.y0, grid.y0 + ny as f64 * cell);
    let scale = CountScale::new(grid.counts.iter().copied().max().unwrap_or(0), log);
    let (left, top, pw, ph) = heatmap_layout(grid);

    render(path, HEATMAP_FIGURE, |root| {
        draw_title(root, title)?;
        let body = root.clone().shrink(
            (left - Y_LABEL_AREA, top),
            ((Y_LABEL_AREA + pw) as u32, (ph + X_LABEL_AREA) as u32),
        );
        let mut chart = ChartBuilder::on(&body)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        let frame = Frame::from_area(chart.plotting_area(), xr, yr);

        let mut occupied = Vec::new();
        let cells = (0..ny).flat_map(|j| (0..nx).map(move |i| (i, j)));
        let hot: Vec<_> = cells
            .filter_map(|(i, j)| {
                let c = grid.counts[j * nx + i];
                (c > 0).then_some((i, j, c))
            })
            .collect();
        chart.draw_series(hot.iter().map(|&(i, j, c)| {
            let xa = grid.x0 + i as f64 * cell;
            let ya = grid.y0 + j as f64 * cell;
            Rectangle::new(
                [(xa, ya), (xa + cell, ya + cell)],
                viridis(scale.t(f64::from(c))).filled(),
            )
        }))?;
        occupied.extend(hot.iter().map(|&(i, j, _)| {
            let a = frame.to_px(grid.x0 + i as f64 * cell, grid.y0 + j as f64 * cell);
            let b = frame.to_px(
                grid.x0 + (i + 1) as f64 * cell,
                grid.y0 + (j + 1) as f64 * cell,
            );
            PxRect::spanning(a, b)
        }));
        // Axes after the cells so that grid lines and the frame stay visible on top.
        draw_axes(&mut chart, x_label, y_label)?;

        // Halos for every outline first, so no halo covers another outline's colour.
        let vertex = |(i, j): (usize, usize)| {
            frame.to_px(grid.x0 + i as f64 * cell, grid.y0 + j as f64 * cell)
        };
        let runs: Vec<_> = outlines
            .iter()
            .map(|o| outline_runs(&o.mask, nx, ny))
            .collect();
        for (pass, width) in [(0, 2), (1, 1)] {
            for (o, runs) in outlines.iter().zip(&runs) {
                let colour = if pass == 0 { WHITE } else { palette(o.colour) };
                for &(a, b) in runs {
                    // A filled rectangle rather than a wide line: square ends close the
                    // corners where a horizontal and a vertical run meet.
                    let (pa, pb) = (vertex(a), vertex(b));
                    let r = PxRect::spanning(pa, pb);
                    root.draw(&Rectangle::new(
                        [(r.x0 - width, r.y0 - width), (r.x1 + width, r.y1 + width)],
                        colour.filled(),
                    ))?;
                    if pass == 1 {
                        occupied.push(PxRect {
                            x0: r.x0 - 2,
                            y0: r.y0 - 2,
                            x1: r.x1 + 2,
                            y1: r.y1 + 2,
                        });
                    }
                }
            }
        }

        draw_colour_bar(root, scale, left + pw + CB_GAP, top, ph)?;

        if !outlines.is_empty() {
            let entries: Vec<_> = outlines
                .iter()
                .map(|o| (o.label.as_str(), Swatch::Line(palette(o.colour))))
                .collect();
            let size = legend_size(root, &entries)?;
            let plot = frame.rect();
            let below = (plot.x0, plot.y1 + X_LABEL_AREA + 4);
            // A plot flattened by its aspect ratio has no corner big enough: the legend goes
            // under the x-axis label instead, where such a figure has room.
            let at = if size.0 + 20 > plot.x1 - plot.x0 || size.1 + 20 > plot.y1 - plot.y0 {
                below
            } else {
                best_corner(plot, size, &occupied)
            };
            draw_legend(root, &entries, at)?;
        }
        Ok(frame)
    })
}

// ---------------------------------------------------------------------------------------------
// Stacked bars.

fn validate_bars(path: &Path, bars: &Bars) -> Result<(), PlotError> {
    if bars.values.len() != bars.categories.len() {
        return Err(invalid(
            path,
            format!(
                "bars values has {} rows, expected one per category ({})",
                bars.values.len(),
                bars.categories.len()
            ),
        ));
    }
    for (c, row) in bars.values.iter().enumerate() {
        if row.len() != bars.segments.len() {
            return Err(invalid(
                path,
                format!(
                    "bars values row {c} ({:?}) has {} entries, expected one per segment ({})",
                    bars.categories[c],
                    row.len(),
                    bars.segments.len()
                ),
            ));
        }
        for (s, v) in row.iter().enumerate() {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(invalid(
                    path,
                    format!(
                        "bars value for category {:?}, segment {:?} is {v}; counts must be finite and >= 0",
                        bars.categories[c], bars.segments[s]
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// Lays legend entries out in rows no wider than `width`; returns each entry's top-left corner
/// relative to the block, and the block's height.
fn flow_legend(
    root: &Area<'_>,
    entries: &[(&str, Swatch)],
    width: i32,
) -> DrawResult<(Vec<(i32, i32)>, i32)> {
    const ENTRY_GAP: i32 = 24;
    let mut at = Vec::with_capacity(entries.len());
    let (mut x, mut y) = (0, 0);
    for (label, _) in entries {
        let w = SWATCH_W + SWATCH_GAP + text_width(root, label, LEGEND_PX)?;
        if x > 0 && x + w > width {
            x = 0;
            y += LEGEND_ROW;
        }
        at.push((x, y));
        x += w + ENTRY_GAP;
    }
    let rows = if entries.is_empty() {
        0
    } else {
        y + LEGEND_ROW
    };
    Ok((at, rows))
}

fn bars_frame(path: &Path, title: &str, x_label: &str, bars: &Bars) -> Result<Frame, PlotError> {
    validate_bars(path, bars)?;
    let n = bars.categories.len();
    let max_total = bars
        .values
        .iter()
        .map(|row| row.iter().sum::<f64>())
        .fold(0.0, f64::max);
    let xr = (0.0, if max_total > 0.0 { max_total } else { 1.0 });
    let yr = (-0.5, n.max(1) as f64 - 0.5);

    render(path, FIGURE, |root| {
        draw_title(root, title)?;
        let (w, _) = root.dim_in_pixel();
        let w = w as i32;

        let entries: Vec<_> = bars
            .segments
            .iter()
            .enumerate()
            .map(|(s, label)| (label.as_str(), Swatch::Block(palette(s))))
            .collect();
        let (at, legend_h) = flow_legend(root, &entries, w - 80)?;
        // Centre each legend row on the figure.
        let mut row_w =
            vec![0; at.iter().map(|p| p.1 / LEGEND_ROW + 1).max().unwrap_or(0) as usize];
        for (k, (label, _)) in entries.iter().enumerate() {
            let r = (at[k].1 / LEGEND_ROW) as usize;
            row_w[r] = at[k].0 + SWATCH_W + SWATCH_GAP + text_width(root, label, LEGEND_PX)?;
        }
        let style = font(LEGEND_PX).pos(Pos::new(HPos::Left, VPos::Center));
        for (k, (label, swatch)) in entries.iter().enumerate() {
            let r = (at[k].1 / LEGEND_ROW) as usize;
            let x = (w - row_w[r]) / 2 + at[k].0;
            let cy = TITLE_AREA - 4 + at[k].1 + LEGEND_ROW / 2;
            draw_swatch(root, *swatch, x, cy)?;
            root.draw(&Text::new(
                label.to_string(),
                (x + SWATCH_W + SWATCH_GAP, cy),
                style.clone(),
            ))?;
        }

        let mut label_w = 0;
        for c in &bars.categories {
            label_w = label_w.max(text_width(root, c, LEGEND_PX)?);
        }
        let label_area = (label_w + 20).clamp(60, 320);
        let body = root.margin(TITLE_AREA + legend_h + 6, 10, 10, 30);
        let mut chart = ChartBuilder::on(&body)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(label_area)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        let xs = tick_format(xr, TICKS);
        chart
            .configure_mesh()
            .x_desc(x_label)
            .x_label_formatter(&xs)
            .axis_desc_style(font(AXIS_DESC_PX))
            .label_style(font(TICK_PX))
            .bold_line_style(BLACK.mix(0.08))
            .light_line_style(TRANSPARENT)
            .disable_y_mesh()
            .y_labels(0)
            .x_labels(TICKS)
            .draw()?;
        let frame = Frame::from_area(chart.plotting_area(), xr, yr);
        let r = frame.rect();
        root.draw(&Rectangle::new(
            [(r.x0, r.y0), (r.x1, r.y1)],
            BLACK.stroke_width(1),
        ))?;

        let cat_style = font(LEGEND_PX).pos(Pos::new(HPos::Right, VPos::Center));
        for (c, (name, row)) in bars.categories.iter().zip(&bars.values).enumerate() {
            // First category at the top, as it reads in a table.
            let yc = (n - 1 - c) as f64;
            let mut start = 0.0;
            chart.draw_series(row.iter().enumerate().filter(|(_, v)| **v > 0.0).map(
                |(s, v)| {
                    let rect = Rectangle::new(
                        [(start, yc - 0.35), (start + v, yc + 0.35)],
                        palette(s).filled(),
                    );
                    start += v;
                    rect
                },
            ))?;
            let (_, py) = frame.to_px(0.0, yc);
            root.draw(&Text::new(
                name.to_string(),
                (r.x0 - 8, py),
                cat_style.clone(),
            ))?;
        }
        Ok(frame)
    })
}

// ---------------------------------------------------------------------------------------------
// Histograms.

/// Counts of `values` in `bins` equal bins over [lo, hi]; values outside are ignored and `hi`
/// belongs to the last bin (numpy semantics).
fn bin_counts(values: &[f64], (lo, hi): (f64, f64), bins: usize) -> Vec<u64> {
    let mut counts = vec![0u64; bins];
    let width = (hi - lo) / bins as f64;
    for &v in values {
        if v < lo || v > hi {
            continue;
        }
        let k = (((v - lo) / width) as usize).min(bins - 1);
        counts[k] += 1;
    }
    counts
}

const MAX_BINS: usize = 10_000;

fn histograms_frame(
    path: &Path,
    title: &str,
    x_label: &str,
    samples: &[(String, Vec<f64>)],
    range: (f64, f64),
    bins: usize,
) -> Result<Frame, PlotError> {
    // More bins than the plot has pixel columns show nothing more, and an absurd count would
    // only exhaust memory.
    if bins == 0 || bins > MAX_BINS {
        return Err(invalid(
            path,
            format!("histogram has {bins} bins; it needs 1 ..= {MAX_BINS}"),
        ));
    }
    let (lo, hi) = range;
    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
        return Err(invalid(
            path,
            format!("histogram range ({lo}, {hi}) must be finite with lo < hi"),
        ));
    }
    for (label, values) in samples {
        if let Some(k) = values.iter().position(|v| !v.is_finite()) {
            return Err(invalid(
                path,
                format!("sample {label:?} value {k} is {}", values[k]),
            ));
        }
    }
    let counts: Vec<_> = samples
        .iter()
        .map(|(_, v)| bin_counts(v, range, bins))
        .collect();
    let max = counts.iter().flatten().copied().max().unwrap_or(0);
    // Headroom above the tallest bar keeps it clear of the frame and gives the legend a place.
    let yr = (0.0, if max > 0 { max as f64 * 1.1 } else { 1.0 });
    let xr = (lo, hi);
    let width = (hi - lo) / bins as f64;
    let edge = |k: usize| if k == bins { hi } else { lo + k as f64 * width };

    render(path, FIGURE, |root| {
        draw_title(root, title)?;
        let body = root.margin(TITLE_AREA, 10, 10, 25);
        let mut chart = ChartBuilder::on(&body)
            .x_label_area_size(X_LABEL_AREA)
            .y_label_area_size(Y_LABEL_AREA)
            .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)?;
        draw_axes(&mut chart, x_label, "count")?;
        let frame = Frame::from_area(chart.plotting_area(), xr, yr);

        let mut occupied = Vec::new();
        for (k, c) in counts.iter().enumerate() {
            let fill = palette(k).mix(0.2).filled();
            chart.draw_series(
                c.iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0)
                    .map(|(b, n)| Rectangle::new([(edge(b), 0.0), (edge(b + 1), *n as f64)], fill)),
            )?;
            occupied.extend(c.iter().enumerate().filter(|(_, n)| **n > 0).map(|(b, n)| {
                PxRect::spanning(
                    frame.to_px(edge(b), 0.0),
                    frame.to_px(edge(b + 1), *n as f64),
                )
            }));
        }
        // Outlines after all fills so no fill dims another sample's outline.
        for (k, c) in counts.iter().enumerate() {
            let mut step = Vec::with_capacity(2 * bins + 2);
            step.push((lo, 0.0));
            for (b, n) in c.iter().enumerate() {
                step.push((edge(b), *n as f64));
                step.push((edge(b + 1), *n as f64));
            }
            step.push((hi, 0.0));
            chart.draw_series(std::iter::once(PathElement::new(
                step,
                palette(k).stroke_width(2),
            )))?;
        }
        if !samples.is_empty() {
            let entries: Vec<_> = samples
                .iter()
                .enumerate()
                .map(|(k, (label, _))| (label.as_str(), Swatch::Patch(palette(k))))
                .collect();
            let size = legend_size(root, &entries)?;
            draw_legend(root, &entries, best_corner(frame.rect(), size, &occupied))?;
        }
        Ok(frame)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Image {
        w: u32,
        h: u32,
        rgb: Vec<u8>,
    }

    impl Image {
        fn px(&self, x: i32, y: i32) -> [u8; 3] {
            assert!(
                x >= 0 && y >= 0 && (x as u32) < self.w && (y as u32) < self.h,
                "({x}, {y}) is off the image"
            );
            let k = 3 * (y as usize * self.w as usize + x as usize);
            [self.rgb[k], self.rgb[k + 1], self.rgb[k + 2]]
        }

        /// Pixels in the square of half-size `r` around (x, y) that satisfy `f`.
        fn count_near(&self, (x, y): (i32, i32), r: i32, f: impl Fn([u8; 3]) -> bool) -> usize {
            let mut n = 0;
            for yy in (y - r).max(0)..=(y + r).min(self.h as i32 - 1) {
                for xx in (x - r).max(0)..=(x + r).min(self.w as i32 - 1) {
                    if f(self.px(xx, yy)) {
                        n += 1;
                    }
                }
            }
            n
        }

        fn dark_in_rows(&self, rows: std::ops::Range<i32>) -> usize {
            let mut n = 0;
            for y in rows {
                for x in 0..self.w as i32 {
                    if self.px(x, y).iter().all(|&c| c < 100) {
                        n += 1;
                    }
                }
            }
            n
        }
    }

    fn decode(path: &Path) -> Image {
        let file = std::fs::File::open(path).expect("PNG exists");
        let mut reader = png::Decoder::new(file)
            .read_info()
            .expect("PNG header decodes");
        let mut rgb = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut rgb).expect("PNG data decodes");
        assert_eq!(info.color_type, png::ColorType::Rgb);
        assert_eq!(info.bit_depth, png::BitDepth::Eight);
        rgb.truncate(info.buffer_size());
        Image {
            w: info.width,
            h: info.height,
            rgb,
        }
    }

    /// Whether `p` is `c` blended over white with opacity of at least `min_alpha`.
    fn is_tint(p: [u8; 3], c: RGBColor, min_alpha: f64) -> bool {
        let c = [c.0, c.1, c.2].map(|v| 255.0 - f64::from(v));
        let p = p.map(|v| 255.0 - f64::from(v));
        let den: f64 = c.iter().map(|v| v * v).sum();
        let a = c.iter().zip(&p).map(|(c, p)| c * p).sum::<f64>() / den;
        let residual = c
            .iter()
            .zip(&p)
            .map(|(c, p)| (a * c - p).abs())
            .fold(0.0, f64::max);
        a >= min_alpha && a <= 1.05 && residual < 30.0
    }

    fn is_white(p: [u8; 3]) -> bool {
        p.iter().all(|&v| v >= 250)
    }

    fn close_to(p: [u8; 3], c: RGBColor, tol: i32) -> bool {
        [c.0, c.1, c.2]
            .iter()
            .zip(p)
            .all(|(&c, p)| (i32::from(c) - i32::from(p)).abs() <= tol)
    }

    fn dir_entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<_> = std::fs::read_dir(dir)
            .expect("dir reads")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    fn cluster(cx: f32, cy: f32, n: usize) -> Vec<[f32; 2]> {
        (0..n)
            .map(|k| {
                let a = k as f32 * 0.7;
                let r = 0.02 * (k % 5) as f32;
                [cx + r * a.cos(), cy + r * a.sin()]
            })
            .collect()
    }

    fn assert_invalid(err: PlotError, path: &Path, needle: &str) {
        let msg = err.to_string();
        assert!(matches!(err, PlotError::InvalidInput { .. }), "{msg}");
        assert!(
            msg.contains(&path.display().to_string()),
            "{msg} should name the path"
        );
        assert!(msg.contains(needle), "{msg} should mention {needle:?}");
        assert!(!path.exists(), "nothing may be written for bad input");
    }

    #[test]
    fn palette_is_fixed_distinct_and_wraps() {
        assert_eq!(palette(0), RGBColor(230, 159, 0));
        assert_eq!(palette(1), RGBColor(86, 180, 233));
        let colours: Vec<_> = (0..8).map(palette).collect();
        for a in 0..8 {
            for b in a + 1..8 {
                assert_ne!(colours[a], colours[b]);
            }
        }
        assert_eq!(palette(8), palette(0));
        assert_eq!(palette(13), palette(5));
    }

    #[test]
    fn scatter_draws_each_series_where_its_points_are() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("scatter.png");
        let series = [
            Series {
                label: "far corner".into(),
                points: cluster(10.0, 10.0, 40),
            },
            Series {
                label: "origin".into(),
                points: cluster(0.0, 0.0, 40),
            },
            Series {
                label: "empty".into(),
                points: vec![],
            },
        ];
        let frame = scatter_frame(&path, "Scatter", "x (m)", "y (m)", &series).unwrap();
        let img = decode(&path);
        assert_eq!((img.w, img.h), FIGURE);
        assert_eq!(
            dir_entries(dir.path()),
            ["scatter.png"],
            "no temporary file remains"
        );

        // The range covers the points with a 5 % margin.
        assert!(frame.x.0 < -0.02 && frame.x.0 > -1.0 && frame.x.1 > 10.02 && frame.x.1 < 11.0);
        let far = frame.to_px(10.0, 10.0);
        let origin = frame.to_px(0.0, 0.0);
        assert!(far.0 > origin.0 && far.1 < origin.1, "y grows upwards");
        let a = palette(0);
        let b = palette(1);
        assert!(img.count_near(far, 6, |p| is_tint(p, a, 0.4)) > 10);
        assert_eq!(img.count_near(far, 6, |p| is_tint(p, b, 0.2)), 0);
        assert!(img.count_near(origin, 6, |p| is_tint(p, b, 0.4)) > 10);
        assert_eq!(img.count_near(origin, 6, |p| is_tint(p, a, 0.2)), 0);
        // Halfway between the clusters there is nothing.
        let mid = frame.to_px(5.0, 5.0);
        assert_eq!(
            img.count_near(mid, 20, |p| is_tint(p, a, 0.2) || is_tint(p, b, 0.2)),
            0
        );
    }

    #[test]
    fn title_text_is_rendered_with_the_embedded_font() {
        let dir = tempfile::tempdir().unwrap();
        let with = dir.path().join("with.png");
        let without = dir.path().join("without.png");
        let series = [Series {
            label: "a".into(),
            points: vec![[0.0, 0.0], [1.0, 1.0]],
        }];
        scatter(&with, "Hand positions by corpus", "x", "y", &series).unwrap();
        scatter(&without, "", "x", "y", &series).unwrap();
        let with = decode(&with);
        let without = decode(&without);
        assert!(
            with.dark_in_rows(0..TITLE_AREA) > 100,
            "title glyphs are drawn"
        );
        assert_eq!(
            without.dark_in_rows(0..TITLE_AREA),
            0,
            "the dark pixels come from the title"
        );
    }

    #[test]
    fn scatter_without_points_uses_a_default_range() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.png");
        let frame = scatter_frame(&path, "Nothing", "x", "y", &[]).unwrap();
        assert_eq!((frame.x, frame.y), ((0.0, 1.0), (0.0, 1.0)));
        let one = [Series {
            label: "single".into(),
            points: vec![[2.0, 0.0]],
        }];
        let frame = scatter_frame(&path, "One point", "x", "y", &one).unwrap();
        assert!(frame.x.0 < 2.0 && frame.x.1 > 2.0 && frame.y.0 < 0.0 && frame.y.1 > 0.0);
        assert_eq!((decode(&path).w, decode(&path).h), FIGURE);
    }

    #[test]
    fn scatter_rejects_nan_and_keeps_an_older_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nan.png");
        let series = [Series {
            label: "bad".into(),
            points: vec![[0.0, 1.0], [f32::NAN, 2.0]],
        }];
        let err = scatter(&path, "t", "x", "y", &series).unwrap_err();
        assert_invalid(err, &path, "point 1");
        std::fs::write(&path, b"old").unwrap();
        assert!(scatter(&path, "t", "x", "y", &series).is_err());
        assert_eq!(std::fs::read(&path).unwrap(), b"old");
        assert_eq!(dir_entries(dir.path()), ["nan.png"]);
    }

    fn grid(nx: usize, ny: usize) -> Grid {
        Grid {
            x0: -1.0,
            y0: 0.0,
            cell: 0.1,
            nx,
            ny,
            counts: vec![0; nx * ny],
        }
    }

    fn cell_centre(frame: &Frame, g: &Grid, i: usize, j: usize) -> (i32, i32) {
        frame.to_px(
            g.x0 + (i as f64 + 0.5) * g.cell,
            g.y0 + (j as f64 + 0.5) * g.cell,
        )
    }

    #[test]
    fn heatmap_colours_the_hot_cell_only_with_equal_aspect() {
        let dir = tempfile::tempdir().unwrap();
        for log in [false, true] {
            let path = dir.path().join(format!("hot-{log}.png"));
            let mut g = grid(20, 15);
            g.counts[3 * 20 + 4] = 7; // cell (4, 3)
            let frame = heatmap_frame(&path, "Hot cell", "x (m)", "y (m)", &g, &[], log).unwrap();
            let img = decode(&path);
            assert_eq!((img.w, img.h), HEATMAP_FIGURE);

            // One metre spans the same number of pixels on both axes.
            let px_per_m_x = f64::from(frame.px_x.1 - frame.px_x.0) / (frame.x.1 - frame.x.0);
            let px_per_m_y = f64::from(frame.px_y.0 - frame.px_y.1) / (frame.y.1 - frame.y.0);
            assert!(
                (px_per_m_x / px_per_m_y - 1.0).abs() < 0.005,
                "{px_per_m_x} vs {px_per_m_y}"
            );

            // The maximum count takes the top colour of the map, on linear and log scales.
            let hot = cell_centre(&frame, &g, 4, 3);
            assert!(img.count_near(hot, 3, |p| close_to(p, viridis(1.0), 3)) == 49);
            let far = cell_centre(&frame, &g, 16, 12);
            assert!(img.count_near(far, 3, is_white) == 49);
        }
        assert_eq!(dir_entries(dir.path()), ["hot-false.png", "hot-true.png"]);
    }

    #[test]
    fn heatmap_scales_counts_linearly_or_logarithmically() {
        let lin = CountScale::new(100, false);
        let log = CountScale::new(100, true);
        assert!((lin.t(10.0) - 0.1).abs() < 1e-12);
        assert!((log.t(10.0) - 0.5).abs() < 1e-12);
        assert_eq!(log.t(1.0), 0.0);
        assert_eq!(log.ticks(600), [1.0, 10.0, 100.0]);
        assert_eq!(
            CountScale::new(60, true).ticks(600),
            [1.0, 2.0, 5.0, 10.0, 20.0, 50.0]
        );
        assert_eq!(CountScale::new(1_000_000, true).ticks(90), [1.0, 1e3, 1e6]);
        assert_eq!(lin.ticks(600), [0.0, 20.0, 40.0, 60.0, 80.0, 100.0]);
        assert_eq!(lin.ticks(60), [0.0, 50.0, 100.0]);
        // A scale over a single count still has extent.
        assert!(CountScale::new(1, true).t(1.0).is_finite());
        assert_eq!(CountScale::new(0, false).t(0.0), 0.0);
        assert_eq!(viridis(0.0), RGBColor(68, 1, 84));
        assert_eq!(viridis(1.0), RGBColor(253, 231, 37));
        assert_eq!(format_count(2_000_000.0), "2e6");
        assert_eq!(format_count(40.0), "40");
        let f = tick_format((-1.0, 1.0), TICKS);
        assert_eq!([f(&-1.0), f(&0.5), f(&-1e-17)], ["-1.0", "0.5", "0.0"]);
        let f = tick_format((0.0, 28_000.0), TICKS);
        assert_eq!([f(&0.0), f(&25_000.0)], ["0", "25000"]);
    }

    #[test]
    fn outline_runs_trace_the_region_border() {
        // A 2x2 block inside a 4x4 grid: four straight runs of length 2.
        let mut mask = vec![false; 16];
        for (i, j) in [(1, 1), (2, 1), (1, 2), (2, 2)] {
            mask[j * 4 + i] = true;
        }
        let mut runs = outline_runs(&mask, 4, 4);
        runs.sort();
        assert_eq!(
            runs,
            [
                ((1, 1), (1, 3)),
                ((1, 1), (3, 1)),
                ((1, 3), (3, 3)),
                ((3, 1), (3, 3))
            ]
        );
        // A region touching the grid edge is closed along the edge.
        assert_eq!(outline_runs(&[true], 1, 1).len(), 4);
    }

    #[test]
    fn heatmap_outline_marks_the_block_boundary_not_its_interior() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("outline.png");
        let mut g = grid(20, 20);
        let mut mask = vec![false; 400];
        for j in 5..15 {
            for i in 5..15 {
                mask[j * 20 + i] = true;
                g.counts[j * 20 + i] = 1 + (i + j) as u32;
            }
        }
        let colour = 3;
        let outlines = [Outline {
            label: "workspace".into(),
            colour,
            mask,
        }];
        let frame =
            heatmap_frame(&path, "Outline", "x (m)", "y (m)", &g, &outlines, false).unwrap();
        let img = decode(&path);
        let c = palette(colour);
        let v = |i: f64, j: f64| frame.to_px(g.x0 + i * g.cell, g.y0 + j * g.cell);
        // Midpoints of the four sides of the block, and one corner.
        for p in [
            v(10.0, 5.0),
            v(10.0, 15.0),
            v(5.0, 10.0),
            v(15.0, 10.0),
            v(5.0, 5.0),
        ] {
            assert!(
                img.count_near(p, 1, |q| close_to(q, c, 2)) >= 3,
                "outline at {p:?}"
            );
        }
        // Inside and outside the block, away from the border, there is none of that colour.
        for p in [v(10.0, 10.0), v(7.5, 12.5), v(2.0, 2.0), v(18.0, 17.0)] {
            assert_eq!(
                img.count_near(p, 4, |q| close_to(q, c, 20)),
                0,
                "no outline at {p:?}"
            );
        }
        // The interior keeps its heatmap colours (not white, not the outline colour).
        assert!(!is_white(img.px(v(10.0, 10.0).0, v(10.0, 10.0).1)));
    }

    #[test]
    fn heatmap_rejects_mismatched_shapes() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let mut g = grid(4, 3);
        g.counts.pop();
        let err = heatmap(&path, "t", "x", "y", &g, &[], false).unwrap_err();
        assert_invalid(err, &path, "11 entries");

        let g = grid(4, 3);
        let o = [Outline {
            label: "ws".into(),
            colour: 0,
            mask: vec![true; 5],
        }];
        let err = heatmap(&path, "t", "x", "y", &g, &o, false).unwrap_err();
        assert_invalid(err, &path, "\"ws\" mask has 5 entries");

        let mut g = grid(4, 3);
        g.cell = 0.0;
        assert_invalid(
            heatmap(&path, "t", "x", "y", &g, &[], true).unwrap_err(),
            &path,
            "cell",
        );
        let mut g = grid(4, 3);
        (g.x0, g.cell) = (1e6, 1e-12);
        assert_invalid(
            heatmap(&path, "t", "x", "y", &g, &[], true).unwrap_err(),
            &path,
            "empty",
        );
        let g = grid(0, 3);
        assert_invalid(
            heatmap(&path, "t", "x", "y", &g, &[], true).unwrap_err(),
            &path,
            "0x3",
        );
        assert!(dir_entries(dir.path()).is_empty());
    }

    fn sample_bars() -> Bars {
        Bars {
            categories: vec!["BEAT".into(), "TED".into(), "ZEGGS".into()],
            segments: vec!["kept".into(), "silence".into(), "stationary".into()],
            values: vec![
                vec![600.0, 200.0, 200.0],
                vec![100.0, 0.0, 400.0],
                vec![0.0, 0.0, 0.0],
            ],
        }
    }

    #[test]
    fn stacked_bars_draw_segments_in_order() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bars.png");
        let bars = sample_bars();
        let frame = bars_frame(&path, "Filtering", "windows", &bars).unwrap();
        let img = decode(&path);
        assert_eq!((img.w, img.h), FIGURE);
        assert_eq!(frame.x, (0.0, 1000.0), "x runs to the largest total");
        // First category at the top: BEAT is kept 0..600, silence 600..800, stationary 800..1000.
        let beat = 2.0;
        for (x, s) in [(300.0, 0), (700.0, 1), (900.0, 2)] {
            let p = frame.to_px(x, beat);
            assert!(
                close_to(img.px(p.0, p.1), palette(s), 0),
                "segment {s} at {p:?}"
            );
        }
        // TED has no silence: kept 0..100 then stationary 100..500, then nothing.
        let ted = 1.0;
        let p = frame.to_px(300.0, ted);
        assert!(close_to(img.px(p.0, p.1), palette(2), 0));
        let p = frame.to_px(750.0, ted);
        assert!(is_white(img.px(p.0, p.1)));
        // ZEGGS is empty, and the gap between bars is empty.
        for (x, y) in [(300.0, 0.0), (300.0, 1.5)] {
            let p = frame.to_px(x, y);
            assert!(is_white(img.px(p.0, p.1)), "empty at {p:?}");
        }
        assert!(img.dark_in_rows(0..TITLE_AREA - 10) > 50);
    }

    #[test]
    fn stacked_bars_reject_bad_shapes_and_values() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let mut bars = sample_bars();
        bars.values.pop();
        assert_invalid(
            stacked_bars(&path, "t", "n", &bars).unwrap_err(),
            &path,
            "2 rows",
        );
        let mut bars = sample_bars();
        bars.values[1].push(1.0);
        assert_invalid(
            stacked_bars(&path, "t", "n", &bars).unwrap_err(),
            &path,
            "row 1",
        );
        let mut bars = sample_bars();
        bars.values[0][2] = -1.0;
        assert_invalid(
            stacked_bars(&path, "t", "n", &bars).unwrap_err(),
            &path,
            "\"stationary\"",
        );
        bars.values[0][2] = f64::NAN;
        assert_invalid(
            stacked_bars(&path, "t", "n", &bars).unwrap_err(),
            &path,
            "NaN",
        );
        assert!(dir_entries(dir.path()).is_empty());
    }

    #[test]
    fn histograms_overlay_samples_in_their_colours() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("hist.png");
        let low: Vec<f64> = (0..200).map(|k| 1.0 + f64::from(k % 20) * 0.1).collect();
        let high: Vec<f64> = (0..100).map(|k| 7.0 + f64::from(k % 10) * 0.1).collect();
        let samples = [
            ("low".to_string(), low),
            ("high".to_string(), high),
            ("none".to_string(), vec![]),
        ];
        let frame = histograms_frame(
            &path,
            "Distances",
            "distance (cm)",
            &samples,
            (0.0, 10.0),
            20,
        )
        .unwrap();
        let img = decode(&path);
        assert_eq!((img.w, img.h), FIGURE);
        assert_eq!(dir_entries(dir.path()), ["hist.png"]);
        // "low" fills bins 2..4 (1.0 .. 3.0) with 50 each; "high" bins 14..16 with 50 each.
        assert!((frame.y.1 - 55.0).abs() < 1e-9);
        let inside_low = frame.to_px(2.0, 20.0);
        let inside_high = frame.to_px(7.5, 20.0);
        assert!(is_tint(img.px(inside_low.0, inside_low.1), palette(0), 0.1));
        assert!(is_tint(
            img.px(inside_high.0, inside_high.1),
            palette(1),
            0.1
        ));
        // Step outline on the top of the bars, in the solid colour.
        let top_low = frame.to_px(2.0, 50.0);
        assert!(img.count_near(top_low, 2, |p| close_to(p, palette(0), 10)) > 0);
        let empty = frame.to_px(5.5, 22.5); // between grid lines
        assert!(img.count_near(empty, 10, is_white) == 441);
    }

    #[test]
    fn histogram_binning_matches_numpy() {
        let counts = bin_counts(&[0.0, 0.5, 0.99, 1.0, 2.0, -0.1, 2.1], (0.0, 2.0), 2);
        assert_eq!(counts, [3, 2]);
    }

    #[test]
    fn histograms_reject_bad_input() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.png");
        let s = [("d".to_string(), vec![1.0, f64::INFINITY])];
        assert_invalid(
            histograms(&path, "t", "x", &s, (0.0, 2.0), 4).unwrap_err(),
            &path,
            "value 1",
        );
        let s = [("d".to_string(), vec![1.0])];
        assert_invalid(
            histograms(&path, "t", "x", &s, (0.0, 2.0), 0).unwrap_err(),
            &path,
            "0 bins",
        );
        assert_invalid(
            histograms(&path, "t", "x", &s, (0.0, 2.0), MAX_BINS + 1).unwrap_err(),
            &path,
            "10001 bins",
        );
        assert_invalid(
            histograms(&path, "t", "x", &s, (2.0, 2.0), 4).unwrap_err(),
            &path,
            "lo < hi",
        );
        assert!(dir_entries(dir.path()).is_empty());
    }

    #[test]
    fn unwritable_path_is_an_error_naming_it_and_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("fig.png");
        let err = stacked_bars(&path, "t", "n", &sample_bars()).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, PlotError::Draw { .. }), "{msg}");
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(dir_entries(dir.path()).is_empty());

        let err = scatter(Path::new("/"), "t", "x", "y", &[]).unwrap_err();
        assert!(matches!(err, PlotError::InvalidInput { .. }), "{err}");
        assert!(err.to_string().starts_with("/: "), "{err}");

        // A directory in the way: the rename fails and the temporary file is cleaned up.
        let path = dir.path().join("taken.png");
        std::fs::create_dir(&path).unwrap();
        std::fs::write(path.join("keep"), b"x").unwrap();
        let err = histograms(&path, "t", "x", &[], (0.0, 1.0), 3).unwrap_err();
        assert!(matches!(err, PlotError::Io { .. }), "{err}");
        assert!(err.to_string().contains("taken.png"));
        assert_eq!(dir_entries(dir.path()), ["taken.png"]);
    }

    #[test]
    fn degenerate_inputs_draw_without_panicking() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("edge.png");
        let huge = [Series {
            label: "huge".into(),
            points: vec![[f32::MAX, -f32::MAX], [-f32::MAX, f32::MAX], [0.0, 0.0]],
        }];
        scatter(&path, "huge", "x", "y", &huge).unwrap();
        let same = [Series {
            label: "same".into(),
            points: vec![[1e-30, 5.0]; 3],
        }];
        scatter(&path, "same", "x", "y", &same).unwrap();

        let mut strip = grid(1000, 1);
        strip.counts[10] = u32::MAX;
        heatmap(&path, "strip", "x", "y", &strip, &[], true).unwrap();
        let mut tall = grid(1, 300);
        tall.counts[0] = 1;
        let all = Outline {
            label: String::new(),
            colour: 99,
            mask: vec![true; 300],
        };
        heatmap(&path, "tall", "x", "y", &tall, &[all], false).unwrap();
        heatmap(&path, "zeros", "x", "y", &grid(3, 3), &[], true).unwrap();

        stacked_bars(&path, "none", "n", &Bars::default()).unwrap();
        let no_segments = Bars {
            categories: vec!["a".into()],
            segments: vec![],
            values: vec![vec![]],
        };
        stacked_bars(&path, "no segments", "n", &no_segments).unwrap();
        histograms(&path, "none", "x", &[], (-1e-9, 1e-9), 1).unwrap();
        histograms(
            &path,
            "fine",
            "x",
            &[("a".into(), vec![0.5; 10])],
            (0.0, 1.0),
            MAX_BINS,
        )
        .unwrap();
        assert_eq!(dir_entries(dir.path()), ["edge.png"]);
    }

    /// Realistic figures for looking at; written to `PLOT_SAMPLE_DIR` when it is set.
    #[test]
    fn sample_figures_render() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = std::env::var_os("PLOT_SAMPLE_DIR")
            .map(PathBuf::from)
            .unwrap_or_else(|| tmp.path().to_path_buf());
        let names = ["BEAT", "TED-Expressive", "ZEGGS", "Trinity", "SaGA", "BiGe"];

        // Deterministic pseudo-random numbers, no extra dependency.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut normal = move || {
            let (u, v) = (uniform().max(1e-12), uniform());
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        };

        let series: Vec<_> = names
            .iter()
            .enumerate()
            .map(|(k, n)| Series {
                label: (*n).into(),
                points: if k == 5 {
                    vec![]
                } else {
                    (0..600 * (k + 1))
                        .map(|_| {
                            [
                                (0.3 * normal() + 0.15 * k as f64) as f32,
                                (0.2 * normal() + 1.2 - 0.05 * k as f64) as f32,
                            ]
                        })
                        .collect()
                },
            })
            .collect();
        scatter(
            &dir.join("scatter.png"),
            "Right-wrist positions by corpus",
            "x (m)",
            "y (m)",
            &series,
        )
        .unwrap();

        let mut g = Grid {
            x0: -1.0,
            y0: 0.4,
            cell: 0.025,
            nx: 80,
            ny: 64,
            counts: vec![0; 80 * 64],
        };
        for _ in 0..60_000 {
            let x = 0.35 * normal();
            let y = 1.2 + 0.25 * normal();
            let i = ((x - g.x0) / g.cell).floor();
            let j = ((y - g.y0) / g.cell).floor();
            if i >= 0.0 && j >= 0.0 && (i as usize) < g.nx && (j as usize) < g.ny {
                g.counts[j as usize * g.nx + i as usize] += 1;
            }
        }
        let threshold = |g: &Grid, t: u32| g.counts.iter().map(|&c| c >= t).collect::<Vec<_>>();
        let outlines = [
            Outline {
                label: "workspace (≥ 20)".into(),
                colour: 0,
                mask: threshold(&g, 20),
            },
            Outline {
                label: "core (≥ 60)".into(),
                colour: 1,
                mask: threshold(&g, 60),
            },
        ];
        heatmap(
            &dir.join("heatmap.png"),
            "Right-wrist occupancy, frontal plane",
            "x (m)",
            "y (m)",
            &g,
            &outlines,
            false,
        )
        .unwrap();
        heatmap(
            &dir.join("heatmap_log.png"),
            "Right-wrist occupancy (log)",
            "x (m)",
            "y (m)",
            &g,
            &outlines,
            true,
        )
        .unwrap();

        let bars = Bars {
            categories: names.iter().map(|n| n.to_string()).collect(),
            segments: [
                "kept",
                "silence",
                "stationary",
                "tracking loss",
                "too short",
            ]
            .map(String::from)
            .to_vec(),
            values: (0..names.len())
                .map(|k| {
                    (0..5)
                        .map(|s| {
                            (1000.0 * uniform() * if s == 0 { 5.0 } else { 1.0 } * (k + 1) as f64)
                                .round()
                        })
                        .collect()
                })
                .collect(),
        };
        stacked_bars(
            &dir.join("bars.png"),
            "Windows by filter outcome",
            "windows",
            &bars,
        )
        .unwrap();

        let samples: Vec<_> = names[..4]
            .iter()
            .enumerate()
            .map(|(k, n)| {
                (
                    n.to_string(),
                    (0..3000)
                        .map(|_| (4.0 + 2.0 * k as f64 + 2.0 * normal()).abs())
                        .collect(),
                )
            })
            .collect();
        histograms(
            &dir.join("hist.png"),
            "Nearest-envelope distance",
            "distance (cm)",
            &samples,
            (0.0, 20.0),
            40,
        )
        .unwrap();

        for f in [
            "scatter.png",
            "heatmap.png",
            "heatmap_log.png",
            "bars.png",
            "hist.png",
        ] {
            let img = decode(&dir.join(f));
            assert!(img.w >= 900 && img.h >= 700, "{f}");
        }
    }
}
