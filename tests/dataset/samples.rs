//! The real BEAT and ZEGGS samples: counts, rigid source segments, reach.

use std::path::Path;

use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_formats::bvh::{BvhReader, Header, LocalPose, PoseScratch};
use nalgebra::Vector3;

use crate::common::{shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

/// Header and world positions of every joint on every frame.
pub fn all_world_positions(path: &Path) -> (Header, Vec<Vec<Vector3<f64>>>) {
    let mut reader = BvhReader::open(path).unwrap();
    let header = reader.header().clone();
    let mut values = vec![0.0; header.channel_count];
    let mut pose = LocalPose::rest(&header);
    let mut scratch = PoseScratch::default();
    let mut frames = Vec::new();
    while reader.read_frame(&mut values).unwrap() {
        pose.set_from_channels(&header, &values);
        let mut world = Vec::new();
        pose.world_positions(&header, &mut scratch, &mut world);
        frames.push(world);
    }
    (header, frames)
}

/// Every parent→child segment of the source keeps its length on every frame
/// (1e-4 cm), and each wrist stays within its arm's reach.
fn check_rigid_and_within_reach(header: &Header, frames: &[Vec<Vector3<f64>>]) {
    for (k, joint) in header.joints.iter().enumerate() {
        let Some(p) = joint.parent else { continue };
        let rest = Vector3::from(joint.offset).norm();
        for (f, world) in frames.iter().enumerate() {
            let length = (world[k] - world[p]).norm();
            // Joints without position channels keep their OFFSET length.
            if joint.channels.iter().all(|c| c.axis().1) {
                assert!(
                    (length - rest).abs() < 1e-4,
                    "{} frame {f}: {length} vs {rest}",
                    joint.name
                );
            }
        }
    }
    for side in ["Left", "Right"] {
        let idx = |n: &str| header.joint_index(&format!("{side}{n}")).unwrap();
        let (arm, fore, hand) = (idx("Arm"), idx("ForeArm"), idx("Hand"));
        let reach = Vector3::from(header.joints[fore].offset).norm()
            + Vector3::from(header.joints[hand].offset).norm();
        assert!(reach > 30.0 && reach < 80.0, "{side} arm reach {reach} cm");
        for world in frames {
            assert!((world[hand] - world[arm]).norm() <= reach + 1e-6);
        }
    }
}

#[test]
fn beat_sample_counts_rigidity_and_reach() {
    let Some(path) = shared("beat_sample_counts_rigidity_and_reach", BEAT_SAMPLE) else {
        return;
    };
    let (header, frames) = all_world_positions(&path);
    assert_eq!(header.joints.iter().filter(|j| !j.is_end_site).count(), 75);
    assert_eq!(header.joints.iter().filter(|j| j.is_end_site).count(), 13);
    assert_eq!(header.channel_count, 228);
    assert_eq!(header.declared_frames, Some(7669.0));
    assert_eq!(frames.len(), 957);
    assert_eq!(
        header.joints[header.joint_index("RightHandPinky").unwrap()].parent,
        header.joint_index("RightHandRing")
    );
    check_rigid_and_within_reach(&header, &frames);
}

#[test]
fn zeggs_sample_counts_rigidity_and_reach() {
    let Some(path) = shared("zeggs_sample_counts_rigidity_and_reach", ZEGGS_SAMPLE) else {
        return;
    };
    let (header, frames) = all_world_positions(&path);
    assert_eq!(header.joints.iter().filter(|j| !j.is_end_site).count(), 75);
    assert_eq!(header.channel_count, 228);
    assert_eq!(frames.len(), 2065);
    assert_eq!(header.joints[1].rotation_order(), "ZYX");
    check_rigid_and_within_reach(&header, &frames);
    // The root's position channels replace its OFFSET: the hips stay near
    // the OFFSET's height (read from the file) instead of floating at twice it.
    let hip_height = header.joints[0].offset[1];
    assert!(hip_height > 50.0);
    assert!(frames
        .iter()
        .all(|w| (w[0].y - hip_height).abs() < 0.15 * hip_height));
}

#[test]
fn beat_sample_at_15_fps_keeps_every_line_and_warns_about_the_header() {
    let Some(path) = shared("beat_sample_at_15_fps", BEAT_SAMPLE) else {
        return;
    };
    let spec = CorpusSpec::find("beat").unwrap();
    let take = load(&path, &spec, Some(15.0)).unwrap();
    assert_eq!((take.source_frames, take.frames.len()), (957, 957));
    assert!(take
        .warnings
        .iter()
        .any(|w| w.contains("header declares 7669 frames, the file has 957 data lines")));
    assert!(take
        .warnings
        .iter()
        .any(|w| w.contains("using 15 fps from the caller (--fps, or a scan's repair)")));
    // Without --fps the header's 120 fps decimates ÷8.
    let take = load(&path, &spec, None).unwrap();
    assert_eq!(take.frame_rate.effective, 120.0);
    assert_eq!(take.frames.len(), 120);
}

#[test]
fn zeggs_sample_at_30_fps_decimates_by_two() {
    let Some(path) = shared("zeggs_sample_at_30_fps", ZEGGS_SAMPLE) else {
        return;
    };
    let spec = CorpusSpec::find("zeggs").unwrap();
    let take = load(&path, &spec, None).unwrap();
    assert_eq!(take.frame_rate.effective, 30.0);
    assert_eq!(take.frames.len(), 1033);
    // 15 Hz frame j is source frame 2j: compare with FK on that line.
    let (header, world) = all_world_positions(&path);
    let wrist = header.joint_index("LeftHand").unwrap();
    for j in [0, 1, 500, 1032] {
        let expected = world[2 * j][wrist] * 0.01;
        assert!((take.frames[j][6] - expected).norm() < 1e-12, "frame {j}");
    }
}
