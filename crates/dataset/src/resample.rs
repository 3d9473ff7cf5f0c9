//! Frame rates and the resampling schedule to the dataset's 15 Hz.
//!
//! Which frame rate a take has: `--fps` over the header's frame time over the
//! corpus default. A file's own rate outside the limits (`min_fps`,
//! `max_fps`: a frame time of 0, of 1000 s, NaN) is not used, and the
//! warning says so. Then, at an integer ratio, exact decimation (keep every
//! k-th frame from the first); otherwise each 15 Hz frame interpolates its
//! two neighbouring source frames (the readers interpolate rotations, never
//! Euler angles or axis-angle components).

use gestadapt_formats::limits::limits;

/// The dataset's frame rate.
pub const TARGET_FPS: f64 = 15.0;

/// Frame times are printed with 4–6 digits (`0.008333`, `0.0333`), so a rate
/// within this relative distance of an integer is that integer.
const SNAP_RELATIVE: f64 = 2e-3;

/// Where a take's frame rate came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FpsSource {
    CommandLine,
    Header,
    CorpusDefault,
}

/// The frame rates a take's sources claim, and the one in effect.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FrameRate {
    pub command_line: Option<f64>,
    /// The file's own rate, when within the limits.
    pub header: Option<f64>,
    /// The file's own rate when it is outside the limits, and so not used.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused: Option<f64>,
    pub corpus_default: f64,
    pub effective: f64,
    pub source: FpsSource,
}

impl FrameRate {
    /// `header` is the file's own rate as written (from a BVH's frame time,
    /// a `mocap_frame_rate`), checked here against the limits.
    pub fn resolve(command_line: Option<f64>, header: Option<f64>, corpus_default: f64) -> Self {
        let usable = |fps: &f64| limits().check_fps("", *fps).is_ok();
        let refused = header.filter(|fps| !usable(fps));
        let header = header.filter(usable).map(snap);
        let (effective, source) = match (command_line, header) {
            (Some(fps), _) => (fps, FpsSource::CommandLine),
            (None, Some(fps)) => (fps, FpsSource::Header),
            (None, None) => (corpus_default, FpsSource::CorpusDefault),
        };
        FrameRate {
            command_line,
            header,
            refused,
            corpus_default,
            effective,
            source,
        }
    }

    /// A sentence for the log when the sources disagree, else `None`.
    pub fn disagreement(&self) -> Option<String> {
        let differs = |a: f64| (a - self.effective).abs() > SNAP_RELATIVE * self.effective;
        let mut claims = Vec::new();
        if let Some(fps) = self.refused {
            if let Err(e) = limits().check_fps("the file's own frame rate", fps) {
                claims.push(format!("{e}, so it is not used"));
            }
        }
        if let Some(h) = self.header.filter(|h| differs(*h)) {
            claims.push(format!("the header's frame time says {h:.3} fps"));
        }
        if differs(self.corpus_default) {
            claims.push(format!("the corpus default is {} fps", self.corpus_default));
        }
        if claims.is_empty() {
            return None;
        }
        let source = match self.source {
            FpsSource::CommandLine => "the caller (--fps, or a scan's repair)",
            FpsSource::Header => "the header",
            FpsSource::CorpusDefault => "the corpus default",
        };
        Some(format!(
            "{}; using {} fps from {source}",
            claims.join(" and "),
            self.effective
        ))
    }
}

fn snap(fps: f64) -> f64 {
    let rounded = fps.round();
    if rounded > 0.0 && (fps - rounded).abs() <= SNAP_RELATIVE * rounded {
        rounded
    } else {
        fps
    }
}

/// How source frames become 15 Hz frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Schedule {
    /// Keep source frames 0, k, 2k, ….
    Decimate { every: u64 },
    /// Output frame j sits at source time j · `ratio` (in source frames).
    Interpolate { ratio: f64 },
}

impl Schedule {
    pub fn new(source_fps: f64) -> Schedule {
        let ratio = source_fps / TARGET_FPS;
        let k = ratio.round();
        if k >= 1.0 && (ratio - k).abs() < 1e-9 {
            Schedule::Decimate { every: k as u64 }
        } else {
            Schedule::Interpolate { ratio }
        }
    }

    /// Number of 15 Hz frames from `source_frames` frames: those whose time
    /// falls within the take.
    pub fn output_frames(&self, source_frames: u64) -> u64 {
        if source_frames == 0 {
            return 0;
        }
        match *self {
            Schedule::Decimate { every } => source_frames.div_ceil(every),
            Schedule::Interpolate { ratio } => {
                // The cast saturates, as does the count, for any ratio.
                (((source_frames - 1) as f64 / ratio + 1e-9).floor() as u64).saturating_add(1)
            }
        }
    }

    /// Every output frame of a `source_frames`-frame take as (source frame
    /// before, weight of the one after), for sources held in memory.
    pub fn positions(&self, source_frames: u64) -> impl Iterator<Item = (u64, f64)> + '_ {
        (0..self.output_frames(source_frames)).map(|j| self.position(j))
    }

    /// Source position of output frame j: (frame before, weight of the next).
    pub fn position(&self, output_frame: u64) -> (u64, f64) {
        match *self {
            Schedule::Decimate { every } => (output_frame * every, 0.0),
            Schedule::Interpolate { ratio } => {
                let t = output_frame as f64 * ratio;
                let before = (t + 1e-9).floor();
                let w = (t - before).max(0.0);
                (before as u64, if w < 1e-9 { 0.0 } else { w })
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_line_beats_header_beats_default() {
        let r = FrameRate::resolve(Some(15.0), Some(1.0 / 0.008333), 120.0);
        assert_eq!((r.effective, r.source), (15.0, FpsSource::CommandLine));
        assert_eq!(r.header, Some(120.0));
        assert_eq!(
            r.disagreement().unwrap(),
            "the header's frame time says 120.000 fps and the corpus default is 120 fps; using 15 fps from the caller (--fps, or a scan's repair)"
        );
        let r = FrameRate::resolve(None, Some(1.0 / 0.0333), 60.0);
        assert_eq!((r.effective, r.source), (30.0, FpsSource::Header));
        let r = FrameRate::resolve(None, None, 60.0);
        assert_eq!((r.effective, r.source), (60.0, FpsSource::CorpusDefault));
        assert_eq!(r.disagreement(), None);
        // A frame time of 1000 s, 1e300 s, 0 and a negative one (as rates).
        for written in [1e-3, 1e-300, f64::INFINITY, -2.0, f64::NAN] {
            let r = FrameRate::resolve(None, Some(written), 60.0);
            assert_eq!((r.effective, r.source), (60.0, FpsSource::CorpusDefault));
            let message = r.disagreement().unwrap();
            assert!(
                message.starts_with("the file's own frame rate is ")
                    && message.ends_with("so it is not used; using 60 fps from the corpus default"),
                "{message}"
            );
        }
        let r = FrameRate::resolve(None, Some(1e-3), 60.0);
        assert!(r
            .disagreement()
            .unwrap()
            .contains("0.001 fps, below the limit min_fps = 1"));
    }

    #[test]
    fn integer_ratios_decimate_exactly() {
        assert_eq!(Schedule::new(120.0), Schedule::Decimate { every: 8 });
        assert_eq!(Schedule::new(15.0), Schedule::Decimate { every: 1 });
        // 7669 frames at 120 fps: frames 0, 8, …, 7664 → 959.
        assert_eq!(Schedule::new(120.0).output_frames(7669), 959);
        assert_eq!(Schedule::new(60.0).position(3), (12, 0.0));
    }

    #[test]
    fn other_ratios_interpolate_between_neighbours() {
        let s = Schedule::new(25.0);
        assert_eq!(s, Schedule::Interpolate { ratio: 25.0 / 15.0 });
        // Output frame 1 is at 1/15 s = source frame 1.666…
        let (before, w) = s.position(1);
        assert_eq!(before, 1);
        assert!((w - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(s.position(3), (5, 0.0));
        // 26 frames at 25 fps span 1.0 s: 15 Hz frames at 0, 1/15, …, 1.0 s.
        assert_eq!(s.output_frames(26), 16);
        // The last output frame needs no frame past the end.
        let last = s.positions(26).last().unwrap();
        assert_eq!(last, (25, 0.0));
        assert!(s
            .positions(25)
            .all(|(before, w)| before + u64::from(w > 0.0) < 25));
    }
}
