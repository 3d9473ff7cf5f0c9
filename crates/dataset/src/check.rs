//! How faithfully the 123-D representation keeps a recording's geometry
//! (`check-representation`, the paper's §III-B figure).
//!
//! Each frame is encoded, rounded to the stored f32, and decoded twice: with
//! the canonical lengths (what every stored wrist uses) and with the frame's
//! own source lengths. Palm frames rebuilt from the canonical decoding are
//! compared with those of the source positions; directions and wrists are
//! compared bone by bone.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::features::{
    self, bone_lengths, palm_frame, EncodeError, Joints, BODY_BONES, FEATURE_DIM,
};
use crate::skeleton::{Side, HAND_JOINTS, HAND_START, PARENTS};

/// Mean and max of one error over all frames (and sides or bones).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    pub mean: f64,
    pub max: f64,
}

#[derive(Default)]
struct Accumulator {
    sum: f64,
    max: f64,
    count: u64,
}

impl Accumulator {
    fn add(&mut self, value: f64) {
        self.sum += value;
        self.max = self.max.max(value);
        self.count += 1;
    }

    fn summary(&self) -> Summary {
        Summary {
            mean: if self.count == 0 {
                0.0
            } else {
                self.sum / self.count as f64
            },
            max: self.max,
        }
    }
}

/// The representation's errors over one recording.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RepresentationReport {
    pub frames: usize,
    /// Source palm frames against those rebuilt from the canonical decoding, degrees.
    pub palm_orientation_error_deg: Summary,
    /// Wrist position decoded with the source's own bone lengths against the
    /// source wrist, centimetres.
    pub wrist_error_source_lengths_cm: Summary,
    /// The seven torso/arm directions of the decoded positions against the source's, degrees.
    pub arm_direction_error_deg: Summary,
    /// The 30 finger directions of the decoded positions against the source's, degrees.
    pub finger_direction_error_deg: Summary,
}

fn angle_deg(a: Vector3<f64>, b: Vector3<f64>) -> f64 {
    // atan2 of |a×b| and a·b stays accurate for tiny angles, unlike acos.
    a.cross(&b).norm().atan2(a.dot(&b)).to_degrees()
}

/// Measures the representation on frames already in the recording frame.
/// `Err` gives the first frame that cannot be encoded.
pub fn check_representation(
    frames: &[Joints],
) -> Result<RepresentationReport, (usize, EncodeError)> {
    let mut palm = Accumulator::default();
    let mut wrist = Accumulator::default();
    let mut arm = Accumulator::default();
    let mut finger = Accumulator::default();
    for (index, source) in frames.iter().enumerate() {
        let encoded = features::encode(source).map_err(|e| (index, e))?;
        let stored: [f64; FEATURE_DIM] = encoded.map(|v| f64::from(v as f32));
        let canonical = features::decode(&stored);
        let own_lengths = features::decode_with_lengths(&stored, &bone_lengths(source));
        let direction = |joints: &Joints, child: usize| {
            let parent = PARENTS[child].expect("compared bones have parents");
            joints[child] - joints[parent]
        };
        for &child in &BODY_BONES {
            arm.add(angle_deg(
                direction(source, child),
                direction(&canonical, child),
            ));
        }
        for side in Side::BOTH {
            let before = palm_frame(source, side).map_err(|e| (index, e))?;
            let after = palm_frame(&canonical, side).map_err(|e| (index, e))?;
            let relative = Rotation3::from_matrix_unchecked(before.transpose() * after);
            palm.add(
                UnitQuaternion::from_rotation_matrix(&relative)
                    .angle()
                    .to_degrees(),
            );
            let w = side.wrist();
            wrist.add((own_lengths[w] - source[w]).norm() * 100.0);
            for k in 0..HAND_JOINTS {
                let child = HAND_START[side as usize] + k;
                finger.add(angle_deg(
                    direction(source, child),
                    direction(&canonical, child),
                ));
            }
        }
    }
    Ok(RepresentationReport {
        frames: frames.len(),
        palm_orientation_error_deg: palm.summary(),
        wrist_error_source_lengths_cm: wrist.summary(),
        arm_direction_error_deg: arm.summary(),
        finger_direction_error_deg: finger.summary(),
    })
}
