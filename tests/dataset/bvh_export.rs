//! The unified skeleton written as BVH (`gestadapt_dataset::unified_bvh`) from real
//! motion, read back by an independent reader: bvhio, through
//! `scripts/bvh_fk_oracle.py`.

use gestadapt_dataset::features::{decode, Joints};
use gestadapt_dataset::skeleton::{JOINT_COUNT, JOINT_NAMES};
use gestadapt_dataset::source::load;
use gestadapt_dataset::spec::CorpusSpec;
use gestadapt_dataset::unified_bvh::{bvh_joint_of, write, CM_PER_M, LINK_JOINTS};

use crate::common::{oracle_positions, python_has, shared, BEAT_SAMPLE};
use crate::dataset::samples::all_world_positions;

/// The BEAT sample at 15 Hz, through the 123-D round trip (canonical bone
/// lengths, spine3 at the origin), as the dataset stores it.
fn beat_frames(test: &str) -> Option<Vec<Joints>> {
    let path = shared(test, BEAT_SAMPLE)?;
    let take = load(&path, &CorpusSpec::find("beat").unwrap(), Some(15.0)).unwrap();
    Some(take.features().unwrap().iter().map(decode).collect())
}

/// The largest distance, in metres, between `frames` and world positions in
/// centimetres listed by BVH joint name, over every unified joint; panics
/// past `tolerance_m`.
pub fn worst_error_m(
    frames: &[Joints],
    names: &[String],
    positions_cm: impl Fn(usize, usize) -> [f64; 3],
    tolerance_m: f64,
) -> f64 {
    let mut worst = 0.0f64;
    for (f, joints) in frames.iter().enumerate() {
        for (j, joint) in joints.iter().enumerate() {
            let name = bvh_joint_of(j);
            let k = names.iter().position(|n| n == name).unwrap();
            let p = positions_cm(f, k);
            for axis in 0..3 {
                let error_m = (p[axis] / CM_PER_M - joint[axis]).abs();
                worst = worst.max(error_m);
                assert!(
                    error_m < tolerance_m,
                    "frame {f} {}: {error_m} m",
                    JOINT_NAMES[j]
                );
            }
        }
    }
    worst
}

#[test]
fn beat_sample_as_unified_bvh_matches_bvhio() {
    let test = "beat_sample_as_unified_bvh_matches_bvhio";
    let Some(frames) = beat_frames(test) else {
        return;
    };
    if !python_has(test, &["numpy", "bvhio"]) {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("beat_unified.bvh");
    write(&path, &frames, 15.0).unwrap();

    let (names, expected) = oracle_positions("bvhio", &path);
    assert_eq!(expected.len(), frames.len(), "frame count");
    // Every unified joint exactly once, plus the zero-length links.
    assert_eq!(names.len(), JOINT_COUNT + LINK_JOINTS.len());
    for j in 0..JOINT_COUNT {
        assert_eq!(names.iter().filter(|n| *n == bvh_joint_of(j)).count(), 1);
    }
    // bvhio computes in f32 (PyGLM): about 6e-8 relative per operation on
    // coordinates up to ~110 cm from spine3, compounded down a 10-joint
    // finger chain (measured: 8.4e-5 cm = 8.4e-7 m at worst). It is held to
    // 1e-3 cm (1e-5 m), as tests/oracle.rs holds it on the native BEAT file.
    let bvhio = worst_error_m(
        &frames,
        &names,
        |f, k| std::array::from_fn(|a| expected[f][3 * k + a]),
        1e-5,
    );

    // Our own reader on the same file, in f64, to the 1e-5 m the writer
    // promises (measured: 3.4e-8 m, the rounding to 6 decimals).
    let (header, ours) = all_world_positions(&path);
    let our_names: Vec<String> = header.joints.iter().map(|j| j.name.clone()).collect();
    let own = worst_error_m(&frames, &our_names, |f, k| ours[f][k].into(), 1e-5);
    eprintln!(
        "{test}: {} frames, max |Δ| bvhio {bvhio:.3e} m, our reader {own:.3e} m",
        frames.len()
    );
}
