//! The drawing itself: colours, the still background of a column (label, captions, boxes,
//! separators), the waveform and playhead, and one pose in one view.

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{
    copy_rect, draw_with_plotters, paste_rect, round_px, Area, Clip, DrawResult, Layout,
    RenderError, Strip, View, VIEW_SIDE_M,
};
use crate::plot::{palette, FAMILY};
use gestadapt_dataset::skeleton::{
    Side, HAND_JOINTS, HAND_START, JOINT_COUNT, LEFT_ELBOW, NECK, PARENTS, RIGHT_ELBOW,
};

/// `crate::plot::palette` indices: torso black, left arm blue, right arm bluish green, and the
/// out-of-box warning vermillion, which stands out against both arms for colour-blind viewers
/// too (Okabe-Ito).
const TORSO_PALETTE: usize = 6;
const ARM_PALETTE: [usize; 2] = [4, 2];
const WARNING_PALETTE: usize = 3;

pub(super) const BACKGROUND: RGBColor = RGBColor(255, 255, 255);
const TEXT: RGBColor = RGBColor(0, 0, 0);
const CAPTION: RGBColor = RGBColor(110, 110, 110);
const HEAD: RGBColor = RGBColor(170, 170, 170);
pub(super) const BOX_COLOUR: RGBColor = RGBColor(128, 128, 128);
/// Between the two views of a clip, and at the top of the waveform strip.
const SEPARATOR: RGBColor = RGBColor(220, 220, 220);
/// Between clip columns: darker, so the columns read as units.
const COLUMN_SEPARATOR: RGBColor = RGBColor(160, 160, 160);
const WAVE_AXIS: RGBColor = RGBColor(220, 220, 220);
const WAVE: RGBColor = RGBColor(120, 120, 120);
const PLAYHEAD: RGBColor = RGBColor(0, 0, 0);

pub(super) fn torso_colour() -> RGBColor {
    palette(TORSO_PALETTE)
}

pub(super) fn arm_colour(side: Side) -> RGBColor {
    palette(ARM_PALETTE[side as usize])
}

pub(super) fn warning_colour() -> RGBColor {
    palette(WARNING_PALETTE)
}

/// Every colour drawn at full strength; the GIF palette reproduces these exactly.
pub(super) fn drawing_colours() -> Vec<[u8; 3]> {
    let rgb = |c: RGBColor| [c.0, c.1, c.2];
    let mut all = vec![
        rgb(BACKGROUND),
        rgb(TEXT),
        rgb(CAPTION),
        rgb(HEAD),
        rgb(BOX_COLOUR),
        rgb(SEPARATOR),
        rgb(COLUMN_SEPARATOR),
        rgb(WAVE_AXIS),
        rgb(WAVE),
        rgb(PLAYHEAD),
        rgb(torso_colour()),
        rgb(arm_colour(Side::Left)),
        rgb(arm_colour(Side::Right)),
        rgb(warning_colour()),
    ];
    let mut seen = std::collections::HashSet::new();
    all.retain(|c| seen.insert(*c));
    all
}

/// The colours the picture is drawn in at partial strength too (antialiased edges and text over
/// white): the GIF palette has a ramp towards white for each.
pub(super) fn chromatic_colours() -> [[u8; 3]; 3] {
    let rgb = |c: RGBColor| [c.0, c.1, c.2];
    [
        rgb(arm_colour(Side::Left)),
        rgb(arm_colour(Side::Right)),
        rgb(warning_colour()),
    ]
}

fn font(px: u32, colour: &'static RGBColor, pos: Pos) -> TextStyle<'static> {
    TextStyle::from((FAMILY, px).into_font())
        .color(colour)
        .pos(pos)
}

/// Line width of bones, in pixels: 3 at the default 320-px panel.
fn bone_px(layout: &Layout) -> u32 {
    (layout.panel_px / 100).max(1)
}

/// Radius of a wrist dot, in pixels: 5 at the default panel; out of the box one more.
fn wrist_radius_px(layout: &Layout) -> u32 {
    (layout.panel_px / 64).max(2)
}

/// Label strip, captions, workspace box and separators of clip `c`'s column, into `image`
/// (`width` pixels wide, white).
pub(super) fn column_background(
    image: &mut [u8],
    width: u32,
    layout: &Layout,
    c: usize,
    clip: &Clip,
) -> Result<(), RenderError> {
    let side = layout.panel_px;
    let label_px = layout.label_px();
    let column_x = c as u32 * layout.column_px();
    let what = || format!("clip {c} ({:?}) background", clip.label);

    let size = (layout.column_px(), label_px);
    let mut strip = vec![0u8; size.0 as usize * size.1 as usize * 3];
    copy_rect(image, width, (column_x, 0), size, &mut strip);
    draw_with_plotters(&mut strip, size, what, |area| {
        let style = font(
            label_px * 7 / 10,
            &TEXT,
            Pos::new(HPos::Center, VPos::Center),
        );
        area.draw(&Text::new(
            clip.label.clone(),
            (size.0 as i32 / 2, size.1 as i32 / 2),
            style,
        ))?;
        if c > 0 {
            vertical_line(area, 0, size.1, COLUMN_SEPARATOR)?;
        }
        Ok(())
    })?;
    paste_rect(image, width, (column_x, 0), size, &strip);

    let box_m = clip
        .workspace
        .map(|b| b.map(|v| v * gestadapt_dataset::skeleton::ARM_LENGTH_M));
    let mut panel = vec![0u8; side as usize * side as usize * 3];
    for view in View::BOTH {
        let (x0, y0) = view.origin(layout, c);
        let at = (x0 as u32, y0 as u32);
        copy_rect(image, width, at, (side, side), &mut panel);
        draw_with_plotters(&mut panel, (side, side), what, |area| {
            if let Some(b) = box_m {
                let (h, v) = match view {
                    View::Front => ([b[0], b[1]], [b[2], b[3]]),
                    View::Side => ([b[4], b[5]], [b[2], b[3]]),
                };
                let corner = |hi: usize, vi: usize| {
                    let p = match view {
                        View::Front => [h[hi], v[vi], 0.0],
                        View::Side => [0.0, v[vi], h[hi]],
                    };
                    let (x, y) = view.local(layout, p);
                    // A box larger than the view ends just outside it instead of at a
                    // coordinate plotters' rasteriser would have to walk.
                    let lim = f64::from(side) + 2.0;
                    round_px((x.clamp(-2.0, lim), y.clamp(-2.0, lim)))
                };
                area.draw(&Rectangle::new(
                    [corner(0, 0), corner(1, 1)],
                    BOX_COLOUR.stroke_width(1),
                ))?;
            }
            let caption = match view {
                View::Front => "front",
                View::Side => "side",
            };
            let caption_px = (side / 24).clamp(9, 24);
            area.draw(&Text::new(
                caption,
                (caption_px as i32 / 2 + 2, caption_px as i32 / 3),
                font(caption_px, &CAPTION, Pos::new(HPos::Left, VPos::Top)),
            ))?;
            match view {
                View::Side => vertical_line(area, 0, side, SEPARATOR)?,
                View::Front if c > 0 => vertical_line(area, 0, side, COLUMN_SEPARATOR)?,
                View::Front => {}
            }
            Ok(())
        })?;
        paste_rect(image, width, at, (side, side), &panel);
    }
    Ok(())
}

fn vertical_line(area: &Area<'_>, x: i32, height: u32, colour: RGBColor) -> DrawResult {
    area.draw(&PathElement::new(
        vec![(x, 0), (x, height as i32 - 1)],
        colour.stroke_width(1),
    ))?;
    Ok(())
}

fn set_px(image: &mut [u8], width: u32, x: u32, y: u32, c: RGBColor) {
    let i = (y as usize * width as usize + x as usize) * 3;
    image[i..i + 3].copy_from_slice(&[c.0, c.1, c.2]);
}

/// The waveform strip: a separator on top, a centre axis, and per pixel column a vertical bar
/// from the min to the max sample of the column's time span (at least one pixel).
pub(super) fn waveform(image: &mut [u8], width: u32, strip: Strip, samples: &[f32], rate: u32) {
    for x in 0..width {
        set_px(image, width, x, strip.y0, SEPARATOR);
    }
    if strip.height < 3 {
        return;
    }
    let centre = strip.y0 + strip.height / 2;
    for x in 0..width {
        set_px(image, width, x, centre, WAVE_AXIS);
    }
    if strip.duration_s <= 0.0 {
        return;
    }
    // Samples per pixel column; a column short of one sample shows the one it starts in.
    let per_column = strip.duration_s * f64::from(rate) / f64::from(width);
    let half = f64::from((strip.height - 1) / 2 - 1).max(0.0);
    let top = strip.y0 + 1;
    let bottom = strip.y0 + strip.height - 1;
    for x in 0..width {
        let s0 = (f64::from(x) * per_column).floor() as usize;
        let s1 = ((f64::from(x + 1) * per_column).floor() as usize).max(s0 + 1);
        if s0 >= samples.len() {
            break;
        }
        let span = &samples[s0..s1.min(samples.len())];
        let (lo, hi) = span
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), &s| {
                (lo.min(s), hi.max(s))
            });
        let row = |v: f32| {
            let y = f64::from(centre) - f64::from(v.clamp(-1.0, 1.0)) * half;
            (y.round() as u32).clamp(top, bottom)
        };
        for y in row(hi)..=row(lo) {
            set_px(image, width, x, y, WAVE);
        }
    }
}

/// The playhead: two pixel columns from `x` rightwards (one at the right edge), below the
/// strip's separator.
pub(super) fn playhead(image: &mut [u8], width: u32, strip: Strip, x: u32) {
    for px in x..(x + 2).min(width) {
        for y in strip.y0 + 1..strip.y0 + strip.height {
            set_px(image, width, px, y, PLAYHEAD);
        }
    }
}

/// Which part of the skeleton a bone (named by its child joint) belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Torso,
    Arm(Side),
}

fn part(joint: usize) -> Part {
    let in_hand = |side: Side| {
        let start = HAND_START[side as usize];
        (start..start + HAND_JOINTS).contains(&joint)
    };
    if joint == LEFT_ELBOW || joint == Side::Left.wrist() || in_hand(Side::Left) {
        Part::Arm(Side::Left)
    } else if joint == RIGHT_ELBOW || joint == Side::Right.wrist() || in_hand(Side::Right) {
        Part::Arm(Side::Right)
    } else {
        Part::Torso
    }
}

fn is_finger(joint: usize) -> bool {
    HAND_START
        .iter()
        .any(|&start| (start..start + HAND_JOINTS).contains(&joint))
}

fn inside(p: [f64; 3], box_m: &[f64; 6]) -> bool {
    (0..3).all(|a| p[a] >= box_m[2 * a] && p[a] <= box_m[2 * a + 1])
}

/// One pose in one view, onto its panel (`layout.panel_px` square, background already there).
pub(super) fn pose(
    area: &Area<'_>,
    layout: &Layout,
    view: View,
    joints: &[[f64; 3]; JOINT_COUNT],
    box_m: Option<[f64; 6]>,
) -> DrawResult {
    let side = f64::from(layout.panel_px);
    let px = |j: usize| view.local(layout, joints[j]);

    // Head prop: a circle of 0.09 m radius 0.13 m above the neck.
    let scale = side / VIEW_SIDE_M;
    let neck = joints[NECK];
    let head = view.local(layout, [neck[0], neck[1] + 0.13, neck[2]]);
    let head_r = 0.09 * scale;
    if on_panel(head, head_r, side) {
        area.draw(&Circle::new(
            round_px(head),
            head_r.round() as u32,
            HEAD.stroke_width(1),
        ))?;
        if view == View::Side {
            let tip = (head.0 + head_r + 0.04 * scale, head.1);
            segment(area, (head.0 + head_r, head.1), tip, HEAD, 1, side)?;
        }
    }

    // The arm farther from the viewer first: in front, the one further back (smaller z);
    // from the right side, the left arm.
    let depth = |s: Side| {
        let (e, w) = match s {
            Side::Left => (LEFT_ELBOW, Side::Left.wrist()),
            Side::Right => (RIGHT_ELBOW, Side::Right.wrist()),
        };
        match view {
            View::Front => joints[e][2] + joints[w][2],
            View::Side => -(joints[e][0] + joints[w][0]),
        }
    };
    let (far, near) = if depth(Side::Left) <= depth(Side::Right) {
        (Side::Left, Side::Right)
    } else {
        (Side::Right, Side::Left)
    };

    for part_now in [Part::Arm(far), Part::Torso, Part::Arm(near)] {
        let colour = match part_now {
            Part::Torso => torso_colour(),
            Part::Arm(s) => arm_colour(s),
        };
        // Fingers under the arm bones, thin; then the thick bones.
        for fingers in [true, false] {
            for (j, parent) in PARENTS.iter().enumerate() {
                let Some(parent) = *parent else { continue };
                if part(j) != part_now || is_finger(j) != fingers {
                    continue;
                }
                let width = if fingers { 1 } else { bone_px(layout) };
                segment(area, px(parent), px(j), colour, width, side)?;
            }
        }
        if let Part::Arm(s) = part_now {
            let wrist = joints[s.wrist()];
            let out = box_m.is_some_and(|b| !inside(wrist, &b));
            let (colour, r) = if out {
                (warning_colour(), wrist_radius_px(layout) + 1)
            } else {
                (arm_colour(s), wrist_radius_px(layout))
            };
            let at = view.local(layout, wrist);
            if on_panel(at, f64::from(r), side) {
                area.draw(&Circle::new(round_px(at), r, colour.filled()))?;
            }
        }
    }
    Ok(())
}

fn on_panel((x, y): (f64, f64), r: f64, side: f64) -> bool {
    x + r >= -1.0 && y + r >= -1.0 && x - r <= side + 1.0 && y - r <= side + 1.0
}

/// A bone from `a` to `b` (panel pixels), clipped to a little beyond the panel first so that
/// far-off joints never reach plotters as huge coordinates.
fn segment(
    area: &Area<'_>,
    a: (f64, f64),
    b: (f64, f64),
    colour: RGBColor,
    width: u32,
    side: f64,
) -> DrawResult {
    let margin = 8.0;
    if let Some((a, b)) = clip_segment(a, b, -margin, side + margin) {
        area.draw(&PathElement::new(
            vec![round_px(a), round_px(b)],
            colour.stroke_width(width),
        ))?;
    }
    Ok(())
}

/// Liang–Barsky: the part of segment a–b inside the square [lo, hi]², if any.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    lo: f64,
    hi: f64,
) -> Option<((f64, f64), (f64, f64))> {
    if ![a.0, a.1, b.0, b.1].iter().all(|v| v.is_finite()) {
        return None;
    }
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - lo),
        (dx, hi - a.0),
        (-dy, a.1 - lo),
        (dy, hi - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    Some((
        (a.0 + t0 * dx, a.1 + t0 * dy),
        (a.0 + t1 * dx, a.1 + t1 * dy),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colours_come_from_the_plot_palette_and_differ() {
        assert_eq!(torso_colour(), palette(6));
        let colours = [
            torso_colour(),
            arm_colour(Side::Left),
            arm_colour(Side::Right),
            warning_colour(),
        ];
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn every_bone_has_a_part() {
        assert_eq!(part(NECK), Part::Torso);
        assert_eq!(
            part(gestadapt_dataset::skeleton::LEFT_SHOULDER),
            Part::Torso
        );
        assert_eq!(part(Side::Left.wrist()), Part::Arm(Side::Left));
        assert_eq!(part(Side::Right.finger_joint(4, 2)), Part::Arm(Side::Right));
        assert_eq!(part(Side::Left.finger_joint(0, 0)), Part::Arm(Side::Left));
        assert!(is_finger(HAND_START[1]) && !is_finger(RIGHT_ELBOW));
    }

    #[test]
    fn segments_clip_to_the_square() {
        assert_eq!(
            clip_segment((-10.0, 5.0), (20.0, 5.0), 0.0, 10.0),
            Some(((0.0, 5.0), (10.0, 5.0)))
        );
        assert_eq!(clip_segment((-10.0, -1.0), (20.0, -1.0), 0.0, 10.0), None);
        assert_eq!(
            clip_segment((2.0, 2.0), (3.0, 3.0), 0.0, 10.0),
            Some(((2.0, 2.0), (3.0, 3.0)))
        );
        let far = clip_segment((5.0, 5.0), (1e300, 1e300), 0.0, 10.0).unwrap();
        assert!((far.1 .0 - 10.0).abs() < 1e-6 && (far.1 .1 - 10.0).abs() < 1e-6);
        assert_eq!(
            clip_segment((0.0, 0.0), (f64::INFINITY, 1.0), 0.0, 10.0),
            None
        );
    }
}
