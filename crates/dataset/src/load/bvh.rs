//! BVH takes (BEAT, Trinity, ZEGGS): the data lines are streamed, and forward
//! kinematics runs only on the frames the 15 Hz schedule keeps (or on both
//! neighbours of an interpolated one, slerping the local rotations).

use std::path::Path;

use super::{LoadError, Take};
use crate::resample::{FrameRate, Schedule};
use crate::spec::CorpusSpec;
use crate::unify::JointMap;
use gestadapt_formats::bvh::{BvhReader, Header, LocalPose, PoseScratch};

/// Warnings about a BVH header measured against the corpus spec.
pub fn bvh_header_warnings(header: &Header, spec: &CorpusSpec) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(expected) = &spec.rotation_order {
        let mut others: Vec<String> = header
            .joints
            .iter()
            .filter(|j| j.parent.is_some())
            .map(|j| j.rotation_order())
            .filter(|order| !order.is_empty() && order != expected)
            .collect();
        others.sort();
        others.dedup();
        if !others.is_empty() {
            warnings.push(format!(
                "joints write rotation order {}, corpus `{}` expects {expected}; reading them as written",
                others.join("/"),
                spec.name
            ));
        }
    }
    warnings
}

/// A warning when the header's `Frames:` disagrees with the data lines.
pub fn frame_count_warning(declared: Option<f64>, found: u64) -> Option<String> {
    let declared = declared?;
    (declared != found as f64).then(|| {
        format!("header declares {declared} frames, the file has {found} data lines; using the data lines")
    })
}

/// Loads a BVH take: FK on every kept (or interpolated) frame, streaming.
pub(super) fn load(path: &Path, spec: &CorpusSpec, fps: Option<f64>) -> Result<Take, LoadError> {
    let mut reader = BvhReader::open(path)?;
    let header = reader.header().clone();
    let map = JointMap::resolve(spec, |name| header.joint_index(name)).map_err(|missing| {
        LoadError::MissingJoints {
            path: path.to_path_buf(),
            corpus: spec.name.clone(),
            missing,
        }
    })?;
    let frame_rate = FrameRate::resolve(fps, header.declared_fps(), spec.default_fps);
    let schedule = Schedule::new(frame_rate.effective);
    let mut warnings = bvh_header_warnings(&header, spec);
    warnings.extend(frame_rate.disagreement());

    // Decimation evaluates only the kept frames; interpolation needs the pose
    // of every frame, since each output frame mixes two neighbours.
    let every_pose = matches!(schedule, Schedule::Interpolate { .. });
    let mut values = vec![0.0; header.channel_count];
    let mut previous = LocalPose::rest(&header);
    let mut current = previous.clone();
    let mut between = previous.clone();
    let mut scratch = PoseScratch::default();
    let mut world = Vec::with_capacity(header.joints.len());
    let mut frames = Vec::new();
    let mut next_output = 0u64;
    let mut index = 0u64;
    while reader.read_frame(&mut values)? {
        let mut posed = false;
        if every_pose {
            current.set_from_channels(&header, &values);
            posed = true;
        }
        loop {
            let (before, weight) = schedule.position(next_output);
            let pose = if before == index && weight == 0.0 {
                if !posed {
                    current.set_from_channels(&header, &values);
                    posed = true;
                }
                &current
            } else if weight > 0.0 && before + 1 == index {
                between.set_interpolated(&previous, &current, weight);
                &between
            } else {
                break;
            };
            pose.world_positions(&header, &mut scratch, &mut world);
            frames.push(map.unify(&world, spec));
            next_output += 1;
        }
        if every_pose {
            std::mem::swap(&mut previous, &mut current);
        }
        index += 1;
    }
    let source_frames = reader.frames_read();
    warnings.extend(frame_count_warning(header.declared_frames, source_frames));
    debug_assert_eq!(frames.len() as u64, schedule.output_frames(source_frames));
    Ok(Take {
        path: path.to_path_buf(),
        corpus: spec.name.clone(),
        frame_rate,
        source_frames,
        declared_frames: header.declared_frames,
        frames,
        segment: None,
        first_frame: 0,
        warnings,
    })
}
