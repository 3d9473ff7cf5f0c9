//! BVH takes (BEAT, Trinity, ZEGGS): the data lines are streamed, and forward
//! kinematics runs only on the frames the 15 Hz schedule keeps (or on both
//! neighbours of an interpolated one, slerping the local rotations).

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::{check_motion_length, max_source_frames, BvhLayout, LoadError, Summary, Take};
use crate::resample::{FrameRate, Schedule};
use crate::spec::CorpusSpec;
use crate::unify::JointMap;
use gestadapt_formats::bvh::{BvhReader, Header, LocalPose, PoseScratch};

/// A BVH file whose header is read.
pub(super) struct BvhSource {
    path: PathBuf,
    /// The reader positioned at the first data line, until one pass takes it.
    reader: Option<BvhReader<BufReader<File>>>,
    header: Header,
    frame_rate: FrameRate,
}

impl BvhSource {
    pub(super) fn open(
        path: &Path,
        spec: &CorpusSpec,
        fps: Option<f64>,
    ) -> Result<Self, LoadError> {
        let reader = BvhReader::open(path)?;
        let header = reader.header().clone();
        let frame_rate = FrameRate::resolve(fps, header.declared_fps(), spec.default_fps);
        Ok(BvhSource {
            path: path.to_path_buf(),
            reader: Some(reader),
            header,
            frame_rate,
        })
    }

    pub(super) fn joint_index(&self, name: &str) -> Option<usize> {
        self.header.joint_index(name)
    }

    /// Whether every non-root joint writes the corpus's rotation order
    /// (BEAT, Trinity and ZEGGS share joint names but not Euler orders).
    pub(super) fn rotation_order_agrees(&self, spec: &CorpusSpec) -> bool {
        spec.rotation_order
            .as_ref()
            .is_some_and(|o| rotation_orders(&self.header) == [o.clone()])
    }

    /// A reader at the first data line: the one `open` made, else a new one.
    fn data(&mut self) -> Result<BvhReader<BufReader<File>>, LoadError> {
        match self.reader.take() {
            Some(reader) => Ok(reader),
            None => Ok(BvhReader::open(&self.path)?),
        }
    }

    fn warnings(&self, spec: &CorpusSpec) -> Vec<String> {
        let mut warnings = header_warnings(&self.header, spec);
        warnings.extend(self.frame_rate.disagreement());
        warnings
    }

    /// Counts (and checks) the data lines.
    pub(super) fn summary(&mut self, spec: &CorpusSpec) -> Result<Summary, LoadError> {
        let mut reader = self.data()?;
        let mut values = vec![0.0; self.header.channel_count];
        let fps = self.frame_rate.effective;
        let most = max_source_frames(fps);
        while reader.read_frame(&mut values)? {
            if reader.frames_read() > most {
                check_motion_length(&self.path, reader.frames_read(), fps, false)?;
            }
        }
        let source_frames = reader.frames_read();
        let header = &self.header;
        let mut warnings = self.warnings(spec);
        warnings.extend(frame_count_warning(header.declared_frames, source_frames));
        Ok(Summary {
            frame_rate: self.frame_rate,
            source_frames,
            declared_frames: header.declared_frames,
            declared_s: header
                .declared_frames
                .zip(
                    header
                        .frame_time_s
                        .filter(|_| self.frame_rate.header.is_some()),
                )
                .map(|(frames, time)| frames * time),
            frames_15hz: Schedule::new(self.frame_rate.effective).output_frames(source_frames),
            segments: 1,
            source_joints: header
                .joints
                .iter()
                .filter(|j| !j.is_end_site)
                .map(|j| j.name.clone())
                .collect(),
            joints_missing: Vec::new(),
            bvh: Some(BvhLayout {
                end_sites: header.joints.iter().filter(|j| j.is_end_site).count(),
                channels: header.channel_count,
                rotation_orders: rotation_orders(header),
            }),
            hand_values: None,
            text: Default::default(),
            warnings,
        })
    }

    /// The take: FK on every kept (or interpolated) frame, streaming.
    pub(super) fn take(mut self, spec: &CorpusSpec, map: &JointMap) -> Result<Take, LoadError> {
        let mut reader = self.data()?;
        let header = &self.header;
        let frame_rate = self.frame_rate;
        let schedule = Schedule::new(frame_rate.effective);
        let mut warnings = self.warnings(spec);

        // Decimation evaluates only the kept frames; interpolation needs the pose
        // of every frame, since each output frame mixes two neighbours.
        let every_pose = matches!(schedule, Schedule::Interpolate { .. });
        let mut values = vec![0.0; header.channel_count];
        let mut previous = LocalPose::rest(header);
        let mut current = previous.clone();
        let mut between = previous.clone();
        let mut scratch = PoseScratch::default();
        let mut world = Vec::with_capacity(header.joints.len());
        let mut frames = Vec::new();
        let mut next_output = 0u64;
        let mut index = 0u64;
        let most = max_source_frames(frame_rate.effective);
        while reader.read_frame(&mut values)? {
            if reader.frames_read() > most {
                let read = reader.frames_read();
                check_motion_length(&self.path, read, frame_rate.effective, false)?;
            }
            let mut posed = false;
            if every_pose {
                current.set_from_channels(header, &values);
                posed = true;
            }
            loop {
                let (before, weight) = schedule.position(next_output);
                let pose = if before == index && weight == 0.0 {
                    if !posed {
                        current.set_from_channels(header, &values);
                        posed = true;
                    }
                    &current
                } else if weight > 0.0 && before + 1 == index {
                    between.set_interpolated(&previous, &current, weight);
                    &between
                } else {
                    break;
                };
                pose.world_positions(header, &mut scratch, &mut world);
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
            path: self.path.clone(),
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
}

/// Distinct rotation orders of the non-root joints, sorted.
fn rotation_orders(header: &Header) -> Vec<String> {
    let mut orders: Vec<String> = header
        .joints
        .iter()
        .filter(|j| j.parent.is_some())
        .map(|j| j.rotation_order())
        .filter(|o| !o.is_empty())
        .collect();
    orders.sort();
    orders.dedup();
    orders
}

/// Warnings about a BVH header measured against the corpus spec.
fn header_warnings(header: &Header, spec: &CorpusSpec) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(expected) = &spec.rotation_order {
        let others: Vec<String> = rotation_orders(header)
            .into_iter()
            .filter(|order| order != expected)
            .collect();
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
fn frame_count_warning(declared: Option<f64>, found: u64) -> Option<String> {
    let declared = declared?;
    (declared != found as f64).then(|| {
        format!("header declares {declared} frames, the file has {found} data lines; using the data lines")
    })
}
