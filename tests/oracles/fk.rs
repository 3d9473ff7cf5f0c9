//! Forward kinematics against independent implementations: a scipy
//! `Rotation` FK written in `scripts/bvh_fk_oracle.py`, and the bvhio package.
//!
//! Tolerances: scipy computes in f64 like us, so any difference is rounding
//! in a 10-joint chain (measured < 1e-9 cm); the issue asks for 1e-3 cm and
//! we hold scipy to 1e-6 cm. bvhio computes in f32 (PyGLM), about 1e-6
//! relative, so on a ~170 cm body it is held to the 1e-3 cm.

use std::path::Path;

use crate::common::{oracle_positions, python_has, shared, BEAT_SAMPLE, ZEGGS_SAMPLE};
use crate::dataset::samples::all_world_positions;

pub fn assert_matches_oracle(test: &str, path: &Path, implementation: &str, tolerance_cm: f64) {
    let modules: &[&str] = if implementation == "bvhio" {
        &["numpy", "scipy", "bvhio"]
    } else {
        &["numpy", "scipy"]
    };
    if !python_has(test, modules) {
        return;
    }
    let (names, expected) = oracle_positions(implementation, path);
    let (header, ours) = all_world_positions(path);
    assert_eq!(expected.len(), ours.len(), "frame count");
    let indices: Vec<usize> = names
        .iter()
        .map(|n| header.joint_index(n).unwrap())
        .collect();
    assert_eq!(
        indices.len(),
        header.joints.iter().filter(|j| !j.is_end_site).count()
    );
    let mut worst = 0.0f64;
    for (frame, (theirs, mine)) in expected.iter().zip(&ours).enumerate() {
        for (k, &j) in indices.iter().enumerate() {
            for axis in 0..3 {
                let diff = (theirs[3 * k + axis] - mine[j][axis]).abs();
                worst = worst.max(diff);
                assert!(
                    diff < tolerance_cm,
                    "{} frame {frame} joint {}: {diff} cm",
                    path.display(),
                    names[k]
                );
            }
        }
    }
    eprintln!(
        "{test}: max |Δ| against {implementation} = {worst:.3e} cm over {} frames",
        ours.len()
    );
}

#[test]
fn beat_sample_fk_matches_scipy() {
    let Some(path) = shared("beat_sample_fk_matches_scipy", BEAT_SAMPLE) else {
        return;
    };
    assert_matches_oracle("beat_sample_fk_matches_scipy", &path, "scipy", 1e-6);
}

#[test]
fn zeggs_sample_fk_matches_scipy() {
    let Some(path) = shared("zeggs_sample_fk_matches_scipy", ZEGGS_SAMPLE) else {
        return;
    };
    assert_matches_oracle("zeggs_sample_fk_matches_scipy", &path, "scipy", 1e-6);
}

#[test]
fn beat_sample_fk_matches_bvhio() {
    let Some(path) = shared("beat_sample_fk_matches_bvhio", BEAT_SAMPLE) else {
        return;
    };
    assert_matches_oracle("beat_sample_fk_matches_bvhio", &path, "bvhio", 1e-3);
}

#[test]
fn zeggs_sample_fk_matches_bvhio() {
    let Some(path) = shared("zeggs_sample_fk_matches_bvhio", ZEGGS_SAMPLE) else {
        return;
    };
    assert_matches_oracle("zeggs_sample_fk_matches_bvhio", &path, "bvhio", 1e-3);
}
