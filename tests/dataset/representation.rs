//! The 123-D round trip on real takes (the paper's < 0.6° palm figure) and a
//! seeded property test on invented poses.

use gestadapt_dataset::check::check_representation;
use gestadapt_dataset::features::{
    bone_directions, decode, encode, palm_frame, Joints, FEATURE_DIM,
};
use gestadapt_dataset::skeleton::{Side, JOINT_COUNT, PARENTS};
use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;
use nalgebra::{Matrix3, Vector3};

use crate::common::{shared, BEAT_SAMPLE, ZEGGS_SAMPLE};

fn round_trip(test: &str, sample: &str, corpus: &str, fps: Option<f64>) {
    let Some(path) = shared(test, sample) else {
        return;
    };
    let take = load(&path, &CorpusSpec::find(corpus).unwrap(), fps).unwrap();
    let frames = take.recording_frames();
    let report = check_representation(&frames).unwrap();
    eprintln!("{test}: {report:?}");
    assert!(report.palm_orientation_error_deg.mean < 0.6, "{report:?}");
    // Decoding with the source's own lengths gives the source wrist back
    // (f32 storage: well under a micrometre).
    assert!(report.wrist_error_source_lengths_cm.max < 1e-3);
    // The arm and finger directions of the decoded positions equal the
    // encoded ones (fingers turned out of the stored palm frame) to 1e-5,
    // and those equal the source's own directions to f32 rounding.
    for (f, frame) in frames.iter().enumerate() {
        let stored: [f64; FEATURE_DIM] = encode(frame).unwrap().map(|v| f64::from(v as f32));
        let decoded = decode(&stored);
        let encoded = bone_directions(&stored);
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let d = (decoded[j] - decoded[p]).normalize();
            assert!((d - encoded[j]).norm() < 1e-5, "frame {f} joint {j}");
            assert!(
                (d - (frame[j] - frame[p]).normalize()).norm() < 1e-5,
                "frame {f} joint {j}"
            );
        }
    }
}

#[test]
fn beat_sample_round_trip_keeps_palms_within_0_6_degrees() {
    round_trip("beat_sample_round_trip", BEAT_SAMPLE, "beat", Some(15.0));
}

#[test]
fn zeggs_sample_round_trip_keeps_palms_within_0_6_degrees() {
    round_trip("zeggs_sample_round_trip", ZEGGS_SAMPLE, "zeggs", None);
}

/// Random upper-body poses: each bone a random unit direction of random
/// length (xorshift seeded, so failures reproduce).
fn random_pose(seed: u64) -> Joints {
    let mut state = seed | 1;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut joints = [Vector3::zeros(); JOINT_COUNT];
    for j in 1..JOINT_COUNT {
        let d = Vector3::new(next(), next(), next());
        let length = 0.02 + 0.3 * next().abs();
        joints[j] = joints[PARENTS[j].unwrap()] + d.normalize() * length;
    }
    joints
}

#[test]
fn seeded_random_poses_round_trip() {
    for seed in 1..2000u64 {
        let pose = random_pose(seed.wrapping_mul(0x2545_F491_4F6C_DD1D));
        let Ok(features) = encode(&pose) else {
            continue;
        };
        let decoded = decode(&features);
        for j in 1..JOINT_COUNT {
            let p = PARENTS[j].unwrap();
            let length = (decoded[j] - decoded[p]).norm();
            assert!((length - gestadapt_dataset::skeleton::CANONICAL_LENGTH_M[j]).abs() < 1e-12);
            let (a, b) = (
                (pose[j] - pose[p]).normalize(),
                (decoded[j] - decoded[p]).normalize(),
            );
            assert!((a - b).norm() < 1e-12, "seed {seed} joint {j}");
        }
        for side in Side::BOTH {
            let r = palm_frame(&pose, side).unwrap();
            assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
            assert!((r.determinant() - 1.0).abs() < 1e-12);
            // The forward axis survives decoding exactly.
            let rebuilt = palm_frame(&decoded, side).unwrap();
            assert!((r.column(0) - rebuilt.column(0)).norm() < 1e-12);
        }
    }
}
