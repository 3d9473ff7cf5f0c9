//! TED-Expressive: the exporter's own tests, and synthesised exports through
//! the loader (camera frame, face points dropped, gaps split, timestamps).

use std::path::Path;
use std::process::Command;

use gestadapt_dataset::motion_file::MotionFile;
use gestadapt_dataset::source::{load, load_segments, LoadError};
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_formats::array::{Array, ArrayData};
use gestadapt_formats::npz::{write_npz, Compression};
use nalgebra::Vector3;

use crate::common::{gestadapt, json, python_has, root};

#[test]
fn exporter_conversion_functions_pass_their_tests() {
    if !python_has("exporter_conversion_functions", &["numpy"]) {
        return;
    }
    let output = Command::new("python3")
        .arg(root().join("scripts/test_export_ted_expressive.py"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(stdout.contains(" passed, 0 failed"), "{stdout}");
}

/// Canonical position of TED keypoint `k` at time `t`: a fixed upper-body
/// layout (left at +x, up +y, facing +z) drifting linearly, so linear
/// interpolation between frames is exact.
fn canonical(k: usize, t: f64) -> Vector3<f64> {
    let side = if (k >= 2 && k.is_multiple_of(2) && k < 8) || (8..23).contains(&k) {
        1.0
    } else {
        -1.0
    };
    let base = match k {
        0 => Vector3::new(0.0, 0.0, 0.0),
        1 => Vector3::new(0.0, 0.26, 0.02),
        2 | 3 => Vector3::new(side * 0.2, 0.22, 0.0),
        4 | 5 => Vector3::new(side * 0.35, 0.0, 0.05),
        6 | 7 => Vector3::new(side * 0.4, -0.25, 0.2),
        8..=37 => {
            let f = (k - 8) % 15;
            let (finger, phalanx) = (f / 3, f % 3);
            Vector3::new(
                side * (0.48 + 0.03 * phalanx as f64),
                -0.3 - 0.01 * phalanx as f64,
                0.2 + 0.012 * finger as f64,
            )
        }
        _ => Vector3::new(0.0, 0.4 + 0.01 * k as f64, 0.08),
    };
    base + Vector3::new(0.05, 0.02, -0.03) * t
}

/// Writes an export of `frames` frames at 25 fps, frames in `gap` zeroed.
fn write_export(path: &Path, frames: usize, gap: std::ops::Range<usize>) {
    let mut values = Vec::with_capacity(frames * 129);
    for f in 0..frames {
        for k in 0..43 {
            let p = canonical(k, f as f64 / 25.0);
            // Camera frame: x as is, Y down, z away from the camera; not root-centred.
            let camera = [p.x + 0.01, -p.y - 0.54, -p.z + 2.0];
            values.extend(camera.map(|v| if gap.contains(&f) { 0.0 } else { v as f32 }));
        }
    }
    let skeletons = Array {
        shape: vec![frames, 43, 3],
        data: ArrayData::F32(values),
    };
    let framerate = Array {
        shape: vec![],
        data: ArrayData::F64(vec![25.0]),
    };
    write_npz(
        path,
        &[("skeletons_3d", &skeletons), ("framerate", &framerate)],
        Compression::Stored,
    )
    .unwrap();
}

#[test]
fn a_gap_splits_the_clip_into_segments_on_the_15_hz_grid() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("0001.npz");
    write_export(&path, 60, 20..25);
    let spec = CorpusSpec::find("ted_expressive").unwrap();
    let takes = load_segments(&path, &spec, None).unwrap();
    // Runs [0, 19] and [25, 59] at 25 fps; 15 Hz frames j with j/15 s inside.
    assert_eq!(takes.len(), 2);
    assert_eq!(
        (
            takes[0].segment,
            takes[0].first_frame,
            takes[0].frames.len()
        ),
        (Some(0), 0, 12)
    );
    assert_eq!(
        (
            takes[1].segment,
            takes[1].first_frame,
            takes[1].frames.len()
        ),
        (Some(1), 15, 21)
    );
    for take in &takes {
        for (i, joints) in take.frames.iter().enumerate() {
            let t = (take.first_frame + i) as f64 / 15.0;
            for j in 0..38 {
                // Positions are stored as f32 (≈1e-7 m); spine3's offset cancels in differences.
                let expected = canonical(j, t) - canonical(0, t);
                let found = joints[j] - joints[0];
                assert!(
                    (found - expected).norm() < 1e-6,
                    "t {t} joint {j}: {found} vs {expected}"
                );
            }
        }
    }
    assert!(matches!(
        load(&path, &spec, None),
        Err(LoadError::Segmented { segments: 2, .. })
    ));
    // inspect guesses the corpus from the export's keys.
    let report = gestadapt_dataset::inspect::inspect(&path, None, None).unwrap();
    assert_eq!(
        (report.corpus.as_str(), report.segments, report.frames_15hz),
        ("ted_expressive", 2, 33)
    );
}

#[test]
fn convert_writes_one_motion_file_per_segment() {
    let dir = tempfile::tempdir().unwrap();
    let clip = dir.path().join("0002.npz");
    write_export(&clip, 60, 20..25);
    let out = dir.path().join("clip.parquet");
    let clip_arg = clip.to_str().unwrap();
    let output = gestadapt(&[
        "convert",
        clip_arg,
        "--corpus",
        "ted_expressive",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(output.status.success());
    let second = MotionFile::read(&dir.path().join("clip.seg1.parquet")).unwrap();
    assert_eq!((second.segment, second.features.len()), (Some((1, 15)), 21));
    assert_eq!(
        MotionFile::read(&dir.path().join("clip.seg0.parquet"))
            .unwrap()
            .features
            .len(),
        12
    );
    assert!(!out.exists());
    // check-representation measures both segments together.
    let report = json(&gestadapt(&[
        "check-representation",
        clip_arg,
        "--corpus",
        "ted_expressive",
        "--json",
    ]));
    assert_eq!(report["frames"], 33);
}

#[test]
fn an_export_without_any_detection_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.npz");
    write_export(&path, 10, 0..10);
    let err = load(&path, &CorpusSpec::find("ted_expressive").unwrap(), None).unwrap_err();
    assert_eq!(
        err.to_string(),
        format!(
            "{}: no frame has a detection (every skeletons_3d frame is zero)",
            path.display()
        )
    );
}
