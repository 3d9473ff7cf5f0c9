use super::*;
use gestadapt_dataset::skeleton::{Side, CANONICAL_LENGTH_M, PARENTS, RIGHT_WRIST};

/// Unit direction of the bone ending at each joint for a relaxed pose: arms hanging a little
/// out and forward, the right forearm raised forward (so the two wrists differ in the side
/// view), fingers continuing the forearm, fanned out.
fn rest_pose() -> [[f64; 3]; JOINT_COUNT] {
    let normalise = |v: [f64; 3]| {
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        v.map(|c| c / n)
    };
    let mut dirs = [[0.0, 1.0, 0.0]; JOINT_COUNT];
    dirs[gestadapt_dataset::skeleton::LEFT_SHOULDER] = [1.0, 0.0, 0.0];
    dirs[gestadapt_dataset::skeleton::RIGHT_SHOULDER] = [-1.0, 0.0, 0.0];
    dirs[gestadapt_dataset::skeleton::LEFT_ELBOW] = normalise([0.2, -1.0, 0.1]);
    dirs[gestadapt_dataset::skeleton::RIGHT_ELBOW] = normalise([-0.2, -1.0, 0.1]);
    dirs[Side::Left.wrist()] = normalise([0.1, -1.0, 0.3]);
    dirs[Side::Right.wrist()] = normalise([-0.1, -0.6, 0.8]);
    for side in Side::BOTH {
        let forearm = dirs[side.wrist()];
        for finger in 0..5 {
            let spread = (finger as f64 - 2.0) * 0.15;
            for phalanx in 0..3 {
                dirs[side.finger_joint(finger, phalanx)] =
                    normalise([forearm[0] + spread, forearm[1], forearm[2]]);
            }
        }
    }
    let mut pose = [[0.0; 3]; JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let parent = PARENTS[j].expect("only spine3 is a root");
        pose[j] = std::array::from_fn(|k| pose[parent][k] + CANONICAL_LENGTH_M[j] * dirs[j][k]);
    }
    pose
}

/// Far from the rest position of the right wrist: raised high, out to the right and forward.
const RAISED_WRIST_M: [f64; 3] = [-0.55, 0.6, 0.35];

/// The rest pose with the right hand (wrist and fingers, rigidly) moved so that the wrist is
/// at `wrist`; the elbow stays.
fn with_right_wrist_at(wrist: [f64; 3]) -> [[f64; 3]; JOINT_COUNT] {
    let mut pose = rest_pose();
    let shift: [f64; 3] = std::array::from_fn(|k| wrist[k] - pose[RIGHT_WRIST][k]);
    let start = gestadapt_dataset::skeleton::HAND_START[1];
    for j in
        std::iter::once(RIGHT_WRIST).chain(start..start + gestadapt_dataset::skeleton::HAND_JOINTS)
    {
        pose[j] = std::array::from_fn(|k| pose[j][k] + shift[k]);
    }
    pose
}

fn clip(label: &str, joints: Vec<[[f64; 3]; JOINT_COUNT]>) -> Clip {
    Clip {
        label: label.into(),
        joints,
        workspace: None,
    }
}

fn rgb(c: RGBColor) -> [u8; 3] {
    [c.0, c.1, c.2]
}

/// A 220 Hz tone at half scale, `seconds` long at 16 kHz.
fn tone(seconds: f64) -> Vec<f32> {
    (0..(seconds * 16_000.0) as usize)
        .map(|i| 0.5 * (i as f32 * 220.0 * std::f32::consts::TAU / 16_000.0).sin())
        .collect()
}

/// Pixels within `r` (Chebyshev) of `at` that differ between two frames.
fn changed_near(a: &Image, b: &Image, at: (i32, i32), r: i32) -> usize {
    let mut n = 0;
    for y in at.1 - r..=at.1 + r {
        for x in at.0 - r..=at.0 + r {
            if a.px(x as u32, y as u32) != b.px(x as u32, y as u32) {
                n += 1;
            }
        }
    }
    n
}

fn assert_invalid(err: RenderError, what: &str, message: &str) {
    match &err {
        RenderError::InvalidInput {
            what: w,
            message: m,
        } => {
            assert_eq!(w, what, "{err}");
            assert_eq!(m, message, "{err}");
        }
        other => panic!("expected InvalidInput, got {other}"),
    }
}

fn dir_entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn the_right_wrist_moves_where_front_and_side_pixel_say() {
    let layout = Layout::default();
    let rest = rest_pose();
    let raised = with_right_wrist_at(RAISED_WRIST_M);
    let frames = render(&[clip("A", vec![rest, raised])], None, 16_000, &layout).unwrap();
    let (a, b) = (&frames[0], &frames[1]);
    let right = rgb(draw::arm_colour(Side::Right));
    let p = layout.panel_px;

    for pixel in [front_pixel, side_pixel] {
        let at_rest = pixel(&layout, 0, rest[RIGHT_WRIST]);
        let up = pixel(&layout, 0, RAISED_WRIST_M);
        // The wrist dot (radius 5) is where the mapping says, in the right arm's colour.
        assert_eq!(a.px(at_rest.0 as u32, at_rest.1 as u32), right);
        assert_eq!(b.px(up.0 as u32, up.1 as u32), right);
        assert_ne!(a.px(up.0 as u32, up.1 as u32), right);
        // Around the old and the new wrist, most of the 5×5 block changes.
        assert!(changed_near(a, b, at_rest, 2) >= 20, "{at_rest:?}");
        assert!(changed_near(a, b, up, 2) >= 20, "{up:?}");
    }
    // Far from every joint and from the strip, nothing changes: the lower outer corners of
    // both views.
    for (x, y) in [(4, p + 20), (2 * p - 12, p + 20)] {
        assert_eq!(changed_near(a, b, (x as i32, y as i32), 3), 0, "({x}, {y})");
    }
    // The left wrist did not move.
    let left = rest[Side::Left.wrist()];
    let left_colour = rgb(draw::arm_colour(Side::Left));
    for pixel in [front_pixel, side_pixel] {
        let (x, y) = pixel(&layout, 0, left);
        assert_eq!(a.px(x as u32, y as u32), left_colour);
        assert_eq!(b.px(x as u32, y as u32), left_colour);
    }
}

#[test]
fn a_wrist_outside_its_box_is_drawn_in_the_warning_colour() {
    let layout = Layout::default();
    let rest = rest_pose();
    let raised = with_right_wrist_at(RAISED_WRIST_M);
    // In arm lengths: the resting wrists are inside; the raised one (x = −0.80, y = 0.87 AL)
    // is outside on x and y.
    let mut c = clip("A", vec![rest, raised]);
    c.workspace = Some([-0.7, 0.7, -1.0, 0.5, -0.5, 0.8]);
    let frames = render(&[c], None, 16_000, &layout).unwrap();
    let warning = rgb(draw::warning_colour());
    let right = rgb(draw::arm_colour(Side::Right));
    for pixel in [front_pixel, side_pixel] {
        let (x, y) = pixel(&layout, 0, rest[RIGHT_WRIST]);
        assert_eq!(frames[0].px(x as u32, y as u32), right);
        let (x, y) = pixel(&layout, 0, RAISED_WRIST_M);
        assert_eq!(frames[1].px(x as u32, y as u32), warning);
    }
    // The box is drawn: its corner (ux, ly), the lower right on screen in the front view.
    let corner = front_pixel(&layout, 0, [0.7 * 0.69, -0.69, 0.0]);
    assert_eq!(
        frames[0].px(corner.0 as u32, corner.1 as u32),
        rgb(draw::BOX_COLOUR)
    );
}

#[test]
fn two_clips_sit_side_by_side_each_under_its_label() {
    let layout = Layout::default();
    let one = render(&[clip("A", vec![rest_pose()])], None, 16_000, &layout).unwrap();
    let two = render(
        &[
            clip("A", vec![rest_pose()]),
            clip("B", vec![rest_pose(); 3]),
        ],
        None,
        16_000,
        &layout,
    )
    .unwrap();
    assert_eq!(one[0].width, 2 * layout.panel_px);
    assert_eq!(two[0].width, 2 * one[0].width);
    assert_eq!(two[0].height, one[0].height);
    assert_eq!(one[0].height, layout.label_px() + layout.panel_px);
    // The longest clip sets the frame count; the short one holds its pose.
    assert_eq!(two.len(), 3);
    assert_eq!(two[1], two[2]);
    for c in 0..2 {
        let x0 = c * layout.column_px();
        let inked = (1..layout.label_px())
            .flat_map(|y| (x0 + 2..x0 + layout.column_px()).map(move |x| (x, y)))
            .filter(|&(x, y)| two[0].px(x, y) != [255; 3])
            .count();
        assert!(inked > 30, "clip {c}: {inked} label pixels");
    }
    // The same pose draws the same column in both places.
    let p = layout.panel_px;
    for y in layout.label_px()..layout.label_px() + p {
        for x in 1..2 * p {
            assert_eq!(one[0].px(x, y), two[0].px(x + 2 * p, y), "({x}, {y})");
        }
    }
}

#[test]
fn the_playhead_moves_right_with_the_frames() {
    let layout = Layout::default();
    let audio = tone(1.0);
    let frames = render(
        &[clip("A", vec![rest_pose(); 15])],
        Some(&audio),
        16_000,
        &layout,
    )
    .unwrap();
    assert_eq!(
        frames[0].height,
        layout.label_px() + layout.panel_px + layout.waveform_px
    );
    let strip_y = layout.label_px() + layout.panel_px + 3;
    let playhead_x = |img: &Image| {
        (0..img.width)
            .find(|&x| img.px(x, strip_y) == [0, 0, 0])
            .expect("a playhead")
    };
    let xs: Vec<u32> = frames.iter().map(playhead_x).collect();
    assert_eq!(xs[0], 0);
    assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
    // t = 14/15 s of a 1 s axis.
    let expected = (14.0 / 15.0 * f64::from(frames[0].width)).floor() as u32;
    assert_eq!(xs[14], expected);
    // The waveform is drawn: the tone reaches half scale around the centre line.
    let centre = layout.label_px() + layout.panel_px + layout.waveform_px / 2;
    let above = centre - layout.waveform_px / 4 + 2;
    assert!((0..frames[0].width).any(|x| frames[0].px(x, above) != [255; 3]));
}

#[test]
fn written_gifs_decode_to_the_rendered_frames() {
    let layout = Layout {
        panel_px: 160,
        waveform_px: 40,
        fps: 15.0,
    };
    let audio = tone(0.5);
    let mut moving = clip(
        "B",
        (0..6)
            .map(|i| {
                let t = f64::from(i) / 5.0;
                let rest = rest_pose()[RIGHT_WRIST];
                with_right_wrist_at(std::array::from_fn(|k| {
                    rest[k] + t * (RAISED_WRIST_M[k] - rest[k])
                }))
            })
            .collect(),
    );
    moving.workspace = Some([-0.7, 0.7, -1.0, 0.5, -0.5, 0.8]);
    let clips = [clip("A", vec![rest_pose()]), moving];
    let frames = render(&clips, Some(&audio), 16_000, &layout).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clips.gif");
    write_gif(&path, &frames, layout.fps).unwrap();
    assert_eq!(dir_entries(dir.path()), ["clips.gif"]);

    let (decoded, repeat) = gif_file::tests::decode(&path);
    assert_eq!(repeat, gif::Repeat::Infinite);
    assert_eq!(decoded.len(), frames.len());
    let palette = gif_file::palette();
    let exact: std::collections::HashSet<[u8; 3]> = draw::drawing_colours().into_iter().collect();
    let (mut pixels, mut exact_pixels) = (0usize, 0usize);
    for (f, (got, want)) in decoded.iter().zip(&frames).enumerate() {
        assert_eq!((got.width, got.height), (want.width, want.height));
        for (g, w) in got.rgb.chunks_exact(3).zip(want.rgb.chunks_exact(3)) {
            let w = [w[0], w[1], w[2]];
            let g = [g[0], g[1], g[2]];
            // Each pixel is its nearest palette entry: exact for drawing colours, within
            // 32·√3 in RGB distance for anything else (gif_file's doc).
            assert_eq!(
                g,
                palette[usize::from(gif_file::nearest(palette, w))],
                "frame {f}"
            );
            let d2: i32 = (0..3)
                .map(|k| (i32::from(g[k]) - i32::from(w[k])).pow(2))
                .sum();
            assert!(
                f64::from(d2).sqrt() <= 32.0 * 3f64.sqrt(),
                "frame {f}: {w:?} → {g:?}"
            );
            if exact.contains(&w) {
                assert_eq!(g, w);
                exact_pixels += 1;
            }
            pixels += 1;
        }
    }
    assert!(
        exact_pixels * 100 > pixels * 95,
        "{exact_pixels} of {pixels} exact"
    );

    // The delay is 100/15 cs rounded.
    let mut decoder = gif::DecodeOptions::new()
        .read_info(std::fs::File::open(&path).unwrap())
        .unwrap();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        assert_eq!(frame.delay, 7);
    }
    // Deterministic: the same frames give the same bytes.
    let again = dir.path().join("again.gif");
    write_gif(&again, &frames, layout.fps).unwrap();
    assert_eq!(
        std::fs::read(&path).unwrap(),
        std::fs::read(&again).unwrap()
    );
}

#[test]
fn rendering_is_deterministic() {
    let clips = [clip(
        "A",
        vec![rest_pose(), with_right_wrist_at(RAISED_WRIST_M)],
    )];
    let audio = tone(0.3);
    let layout = Layout::default();
    let a = render(&clips, Some(&audio), 16_000, &layout).unwrap();
    let b = render(&clips, Some(&audio), 16_000, &layout).unwrap();
    assert_eq!(a, b);
    let renderer = Renderer::new(&clips, Some(&audio), 16_000, &layout).unwrap();
    assert_eq!(renderer.frame_count(), 2);
    assert_eq!(renderer.size(), (a[0].width, a[0].height));
    assert_eq!(renderer.frame(1).unwrap(), a[1]);
    assert_invalid(
        renderer.frame(2).unwrap_err(),
        "frame",
        "index 2 is past the last frame 1",
    );
}

#[test]
fn frames_are_written_as_numbered_pngs() {
    let layout = Layout {
        panel_px: 64,
        ..Layout::default()
    };
    let audio = tone(0.2);
    let frames = render(
        &[clip(
            "A",
            vec![
                rest_pose(),
                with_right_wrist_at(RAISED_WRIST_M),
                rest_pose(),
            ],
        )],
        Some(&audio),
        16_000,
        &layout,
    )
    .unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("frames");
    write_frames(&dir, &frames).unwrap();
    assert_eq!(
        dir_entries(&dir),
        ["000000.png", "000001.png", "000002.png"]
    );
    for (i, frame) in frames.iter().enumerate() {
        let bytes = std::fs::read(dir.join(format!("{i:06}.png"))).unwrap();
        assert_eq!(&png_file::tests::decode_png(&bytes), frame, "frame {i}");
    }
}

#[test]
fn mp4_is_written_or_ffmpeg_is_reported_missing() {
    let layout = Layout {
        panel_px: 64,
        waveform_px: 21, // an odd height, which yuv420p cannot take unpadded
        fps: 15.0,
    };
    let audio = tone(0.4);
    let frames = render(
        &[clip(
            "A",
            vec![rest_pose(), with_right_wrist_at(RAISED_WRIST_M)],
        )],
        Some(&audio),
        16_000,
        &layout,
    )
    .unwrap();
    assert_eq!(frames[0].height % 2, 1);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clip.mp4");
    let installed = mp4_file::find_on_path(std::ffi::OsStr::new("ffmpeg")).is_some();
    match write_mp4(&path, &frames, layout.fps, Some((&audio, 16_000))) {
        Ok(()) => {
            assert!(installed);
            let bytes = std::fs::read(&path).unwrap();
            assert_eq!(&bytes[4..8], b"ftyp", "an MP4 starts with its ftyp box");
            assert_eq!(dir_entries(dir.path()), ["clip.mp4"]);
            write_mp4(&dir.path().join("silent.mp4"), &frames, 15.0, None).unwrap();
        }
        Err(RenderError::NoFfmpeg { path: p }) => {
            assert!(!installed);
            assert_eq!(p, path);
            assert!(dir_entries(dir.path()).is_empty());
            eprintln!("ffmpeg is not on PATH: checked the NoFfmpeg path only");
        }
        Err(e) => panic!("{e}"),
    }
}

#[test]
fn bad_input_is_rejected_naming_what_is_wrong() {
    let layout = Layout::default();
    let ok = || clip("A", vec![rest_pose()]);
    assert_invalid(
        render(&[], None, 16_000, &layout).unwrap_err(),
        "clips",
        "no clips to draw",
    );
    assert_invalid(
        render(&[ok(), clip("B", vec![])], None, 16_000, &layout).unwrap_err(),
        "clip 1 (\"B\")",
        "has no frames",
    );
    let mut nan = rest_pose();
    nan[RIGHT_WRIST][1] = f64::NAN;
    assert_invalid(
        render(&[clip("A", vec![rest_pose(), nan])], None, 16_000, &layout).unwrap_err(),
        "clip 0 (\"A\")",
        &format!(
            "frame 1, joint 7 (right_wrist) is not finite: {:?}",
            nan[RIGHT_WRIST]
        ),
    );
    let mut boxed = ok();
    boxed.workspace = Some([0.0, 1.0, 0.5, 0.2, 0.0, 1.0]);
    assert_invalid(
        render(&[boxed.clone()], None, 16_000, &layout).unwrap_err(),
        "clip 0 (\"A\")",
        "workspace is empty: ly 0.5 > uy 0.2",
    );
    boxed.workspace = Some([0.0, f64::INFINITY, 0.0, 1.0, 0.0, 1.0]);
    assert_invalid(
        render(&[boxed], None, 16_000, &layout).unwrap_err(),
        "clip 0 (\"A\")",
        "workspace bound ux is inf (not finite)",
    );
    assert_invalid(
        render(&[ok()], Some(&[0.0, f32::NAN]), 16_000, &layout).unwrap_err(),
        "audio",
        "sample 1 is NaN (not finite)",
    );
    assert_invalid(
        render(&[ok()], Some(&[0.0]), 0, &layout).unwrap_err(),
        "audio",
        "sample rate is 0 Hz",
    );
    let bad = |l: Layout| render(&[ok()], None, 16_000, &l).unwrap_err();
    assert_invalid(
        bad(Layout {
            panel_px: 8,
            ..layout
        }),
        "layout",
        "panel_px is 8, expected 32..=4096",
    );
    assert_invalid(
        bad(Layout {
            fps: f64::NAN,
            ..layout
        }),
        "layout",
        "fps is NaN, expected 0 < fps <= 1000",
    );
    assert_invalid(
        bad(Layout {
            waveform_px: 5000,
            ..layout
        }),
        "layout",
        "waveform_px is 5000, expected 0..=4096",
    );
    let many = vec![ok(); 60];
    assert_invalid(
        render(
            &many,
            None,
            16_000,
            &Layout {
                panel_px: 4096,
                ..layout
            },
        )
        .unwrap_err(),
        "layout",
        "60 clips at panel_px 4096 make a 491520×4160 image, over the 67108864-pixel limit",
    );

    // Writers: frames that do not fit together; nothing is written.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("out.gif");
    let shown = path.display().to_string();
    let image = |w: u32, h: u32| Image {
        width: w,
        height: h,
        rgb: vec![255; (w * h * 3) as usize],
    };
    assert_invalid(
        write_gif(&path, &[], 15.0).unwrap_err(),
        &shown,
        "no frames to write",
    );
    assert_invalid(
        write_gif(&path, &[image(4, 4), image(4, 5)], 15.0).unwrap_err(),
        &shown,
        "frame 1 is 4×5 pixels, frame 0 is 4×4",
    );
    let mut short = image(4, 4);
    short.rgb.pop();
    assert_invalid(
        write_gif(&path, &[image(4, 4), short], 15.0).unwrap_err(),
        &shown,
        "frame 1 has 47 bytes, expected 48 for 4×4 RGB",
    );
    assert_invalid(
        write_gif(&path, &[image(0, 4)], 15.0).unwrap_err(),
        &shown,
        "frame 0 is 0×4 pixels",
    );
    assert_invalid(
        write_gif(&path, &[image(4, 4)], 0.0).unwrap_err(),
        &shown,
        "fps is 0, expected 0 < fps <= 1000",
    );
    assert_invalid(
        write_gif(&path, &[image(70_000, 1)], 15.0).unwrap_err(),
        &shown,
        "a GIF is at most 65535 pixels on a side, the frames are 70000×1",
    );
    let frames_dir = dir.path().join("frames");
    assert_invalid(
        write_frames(&frames_dir, &[image(4, 4), image(5, 4)]).unwrap_err(),
        &frames_dir.display().to_string(),
        "frame 1 is 5×4 pixels, frame 0 is 4×4",
    );
    let mp4 = dir.path().join("out.mp4");
    assert_invalid(
        write_mp4(
            &mp4,
            &[image(4, 4)],
            15.0,
            Some((&[0.0, f32::INFINITY], 16_000)),
        )
        .unwrap_err(),
        &mp4.display().to_string(),
        "sample 1 is inf (not finite)",
    );
    assert!(dir_entries(dir.path()).is_empty());
}

#[test]
fn a_failed_write_names_the_path_and_keeps_the_old_file() {
    let dir = tempfile::tempdir().unwrap();
    let image = Image {
        width: 2,
        height: 2,
        rgb: vec![0; 12],
    };
    let missing = dir.path().join("missing").join("out.gif");
    let err = write_gif(&missing, std::slice::from_ref(&image), 15.0).unwrap_err();
    assert!(matches!(err, RenderError::Io { .. }), "{err}");
    assert!(
        err.to_string().starts_with(&missing.display().to_string()),
        "{err}"
    );

    // A directory where the GIF should go: the rename fails, the temporary file goes away.
    let taken = dir.path().join("taken.gif");
    std::fs::create_dir(&taken).unwrap();
    std::fs::write(taken.join("keep"), b"x").unwrap();
    let err = write_gif(&taken, std::slice::from_ref(&image), 15.0).unwrap_err();
    assert!(matches!(err, RenderError::Io { .. }), "{err}");
    assert_eq!(dir_entries(dir.path()), ["taken.gif"]);

    // A file in the way of the frame directory.
    let blocked = dir.path().join("taken.gif").join("keep");
    let err = write_frames(&blocked, &[image]).unwrap_err();
    assert!(
        err.to_string().contains("creating the frame directory"),
        "{err}"
    );
}

#[test]
fn degenerate_input_draws_without_panicking() {
    let mut far = rest_pose();
    far[RIGHT_WRIST] = [1e12, -1e12, 3e11];
    far[gestadapt_dataset::skeleton::NECK] = [-1e300, 1e300, 0.0];
    let mut huge_box = clip("x".repeat(500).as_str(), vec![far, rest_pose()]);
    huge_box.workspace = Some([-1e300, 1e300, -1e300, 1e300, -1e300, 1e300]);
    let mut flat_box = clip("", vec![rest_pose()]);
    flat_box.workspace = Some([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let clips = [huge_box, flat_box];
    for (panel_px, waveform_px) in [(32, 1), (32, 2), (33, 3), (320, 0)] {
        let layout = Layout {
            panel_px,
            waveform_px,
            fps: 1000.0,
        };
        for audio in [None, Some(&[][..]), Some(&[1.0f32, -7.0][..])] {
            let frames = render(&clips, audio, 1, &layout).unwrap();
            assert_eq!(frames.len(), 2);
        }
    }
    let at = front_pixel(&Layout::default(), usize::MAX, [f64::NAN, 1e300, 0.0]);
    assert_eq!(at, (i32::MAX, i32::MIN + 32));
}

#[test]
fn the_view_scale_is_fixed_and_documented() {
    let layout = Layout::default();
    let p = f64::from(layout.panel_px);
    // 1 m to the character's left (+X) moves 320 / 1.8 = 177.8 px to the viewer's right.
    let (x0, y0) = front_pixel(&layout, 0, [0.0, VIEW_CENTRE_Y_M, 0.0]);
    assert_eq!(
        (x0, y0),
        (
            (p / 2.0) as i32,
            layout.label_px() as i32 + (p / 2.0) as i32
        )
    );
    let (x1, _) = front_pixel(&layout, 0, [1.0, VIEW_CENTRE_Y_M, 0.0]);
    assert_eq!(x1 - x0, (p / VIEW_SIDE_M).round() as i32);
    // Forward is to the right in the side view, which is the second panel of the column.
    let (xs, _) = side_pixel(&layout, 1, [0.0, VIEW_CENTRE_Y_M, 0.5]);
    assert_eq!(
        xs,
        2 * 320 + 320 + 160 + (0.5 * p / VIEW_SIDE_M).round() as i32
    );
    // Up is up.
    let (_, yu) = side_pixel(&layout, 0, [0.0, VIEW_CENTRE_Y_M + 0.5, 0.0]);
    assert!(yu < y0);
    // A raised wrist and hanging fingertips stay in view.
    for y in [0.95, -0.63] {
        let (_, py) = front_pixel(&layout, 0, [0.0, y, 0.0]);
        assert!(py > layout.label_px() as i32 && py < (layout.label_px() + layout.panel_px) as i32);
    }
}

/// A gesture-like motion: the right hand circles in front of the chest, the left one beats up
/// and down; `phase` shifts both. Hands move rigidly with their wrists.
fn gesture(frames: usize, phase: f64) -> Vec<[[f64; 3]; JOINT_COUNT]> {
    (0..frames)
        .map(|i| {
            let t = i as f64 / 15.0 + phase;
            let mut pose = with_right_wrist_at([
                -0.25 + 0.15 * (2.0 * t).cos(),
                0.0 + 0.2 * (2.0 * t).sin(),
                0.3,
            ]);
            let lw = gestadapt_dataset::skeleton::LEFT_WRIST;
            let shift = [0.0, 0.15 * (3.0 * t).sin(), 0.1 * (3.0 * t).cos()];
            let start = gestadapt_dataset::skeleton::HAND_START[0];
            for j in
                std::iter::once(lw).chain(start..start + gestadapt_dataset::skeleton::HAND_JOINTS)
            {
                pose[j] = std::array::from_fn(|k| pose[j][k] + shift[k]);
            }
            pose
        })
        .collect()
}

/// A realistic two-clip stimulus for looking at; written (GIF and the first frames as PNGs) to
/// `RENDER_SAMPLE_DIR` when it is set.
#[test]
fn sample_stimulus_renders() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = std::env::var_os("RENDER_SAMPLE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| tmp.path().to_path_buf());
    let mut b = clip("B", gesture(30, 1.3));
    b.workspace = Some([-0.9, 0.6, -0.7, 0.35, -0.2, 0.8]);
    let clips = [clip("A", gesture(30, 0.0)), b];
    // Speech-like: bursts of a tone under a slow envelope.
    let audio: Vec<f32> = (0..32_000)
        .map(|i| {
            let t = i as f32 / 16_000.0;
            let envelope = (t * 3.0 * std::f32::consts::PI).sin().abs().powi(2);
            0.7 * envelope * (t * 180.0 * std::f32::consts::TAU).sin()
        })
        .collect();
    let frames = render(&clips, Some(&audio), 16_000, &Layout::default()).unwrap();
    write_gif(&dir.join("sample.gif"), &frames, 15.0).unwrap();
    write_frames(&dir.join("sample_frames"), &frames[..3]).unwrap();
    match write_mp4(
        &dir.join("sample.mp4"),
        &frames,
        15.0,
        Some((&audio, 16_000)),
    ) {
        Ok(()) | Err(RenderError::NoFfmpeg { .. }) => {}
        Err(e) => panic!("{e}"),
    }
    assert_eq!(frames.len(), 30);
}
