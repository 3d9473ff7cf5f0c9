//! Trinity / GENEA-2020: no public BVH exists, so takes are generated at test
//! time from the real skeleton (`samples/trinity/skeleton_genea2020_trinity.json`)
//! with invented motion. Also the 15 Hz interpolation path.

use std::path::Path;

use gestadapt_dataset::inspect::inspect;
use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;

use crate::common::shared;
use crate::oracles::fk::assert_matches_oracle;
use crate::synthetic::{human, write_bvh, write_bvh_with, Node};

fn trinity_nodes(skeleton: &Path) -> Vec<Node> {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(skeleton).unwrap()).unwrap();
    let joints = json["joints"].as_array().unwrap();
    let names: Vec<&str> = joints.iter().map(|j| j["name"].as_str().unwrap()).collect();
    let vec3 =
        |v: &serde_json::Value| -> [f64; 3] { std::array::from_fn(|k| v[k].as_f64().unwrap()) };
    joints
        .iter()
        .map(|j| Node {
            name: j["name"].as_str().unwrap().into(),
            parent: j["parent"]
                .as_str()
                .map(|p| names.iter().position(|n| *n == p).unwrap()),
            offset: vec3(&j["offset"]),
            channels: j["channels"]
                .as_array()
                .unwrap()
                .iter()
                .map(|c| c.as_str().unwrap().into())
                .collect(),
            // pymo stored End Site offsets as 0; give them a length so the
            // tips are real segments.
            end_site: j["end_site"].as_array().map(|_| [0.0, 2.0, 0.0]),
        })
        .collect()
}

fn write_take(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn generated_trinity_take_reads_maps_and_matches_the_oracle() {
    let test = "generated_trinity_take";
    let Some(skeleton) = shared(test, crate::common::TRINITY_SKELETON) else {
        return;
    };
    let nodes = trinity_nodes(&skeleton);
    let dir = tempfile::tempdir().unwrap();
    let path = write_take(
        dir.path(),
        "Recording_001.bvh",
        &write_bvh(&nodes, 240, 60.0, 7, "\n"),
    );
    let report = inspect(&path, None, None).unwrap();
    assert_eq!(report.corpus, "trinity");
    assert!(report.corpus_guessed);
    assert_eq!((report.source_joints, report.channels), (57, Some(174)));
    assert_eq!(report.rotation_orders, ["ZXY"]);
    assert_eq!(report.joints_found.len(), 38);
    assert!(report
        .unmapped_source_joints
        .contains(&"pCube4".to_string()));
    assert_eq!((report.frames, report.frames_15hz), (240, 60));
    assert!(report.warnings.is_empty(), "{:?}", report.warnings);
    let take = load(&path, &CorpusSpec::find("trinity").unwrap(), None).unwrap();
    assert_eq!(take.frames.len(), 60);
    assert_matches_oracle(test, &path, "scipy", 1e-6);
}

#[test]
fn raw_120_fps_trinity_take_uses_its_frame_time() {
    let Some(skeleton) = shared("raw_120_fps_trinity_take", crate::common::TRINITY_SKELETON) else {
        return;
    };
    let nodes = trinity_nodes(&skeleton);
    let dir = tempfile::tempdir().unwrap();
    let path = write_take(
        dir.path(),
        "NaturalTalking_001.bvh",
        &write_bvh(&nodes, 100, 120.0, 3, "\r\n"),
    );
    let take = load(&path, &CorpusSpec::find("trinity").unwrap(), None).unwrap();
    assert_eq!(take.frame_rate.effective, 120.0);
    // Frames 0, 8, …, 96.
    assert_eq!(take.frames.len(), 13);
    assert_eq!(
        take.warnings,
        ["the corpus default is 60 fps; using 120 fps from the header"]
    );
}

/// Every joint turns about its own Z at a constant rate. Slerp between two
/// frames of a single-axis rotation is exact, so a 25 fps take resampled to
/// 15 Hz must equal the same motion written natively at 15 fps.
#[test]
fn interpolated_15_hz_frames_equal_natively_sampled_ones() {
    let nodes = human("ZXY");
    let rate = |c: usize| 10.0 + (c % 7) as f64 * 9.0; // degrees per second
    let value = |t: f64, c: usize| {
        if c < 6 {
            [0.0, 95.0, 0.0, 0.0, 0.0, 0.0][c]
        } else if (c - 6).is_multiple_of(3) {
            rate(c) * t
        } else {
            0.0
        }
    };
    let dir = tempfile::tempdir().unwrap();
    let at25 = write_take(
        dir.path(),
        "a.bvh",
        &write_bvh_with(&nodes, 51, 25.0, "\n", value),
    );
    let at15 = write_take(
        dir.path(),
        "b.bvh",
        &write_bvh_with(&nodes, 31, 15.0, "\n", value),
    );
    let spec = CorpusSpec::find("trinity").unwrap();
    let resampled = load(&at25, &spec, None).unwrap();
    let native = load(&at15, &spec, None).unwrap();
    assert_eq!(resampled.frame_rate.effective, 25.0);
    // 51 frames at 25 fps span 2.0 s: 15 Hz frames at 0, 1/15, …, 2.0 s.
    assert_eq!((resampled.frames.len(), native.frames.len()), (31, 31));
    let mut worst = 0.0f64;
    for (a, b) in resampled.frames.iter().zip(&native.frames) {
        for j in 0..38 {
            worst = worst.max((a[j] - b[j]).norm());
        }
    }
    // Values are written with 6 decimals (1e-6°): under 1e-7 m at arm's length.
    assert!(worst < 1e-7, "max difference {worst} m");
}
