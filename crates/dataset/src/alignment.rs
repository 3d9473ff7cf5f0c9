//! Whether a recording's motion and audio last as long as each other, and
//! what to do when they do not: keep it (`ok`), keep it and cut windows only
//! over the overlap (`trimmed`), build it at a corrected frame rate
//! (`repaired`), or leave it out (`skipped`).
//!
//! The motion's duration is its data lines at the frame rate in effect (the
//! header's, else the corpus default). When that disagrees with the audio by
//! more than the tolerance, the frame rate is suspect: real releases ship BVH
//! headers that claim 120 fps over 15 fps data, or 24 fps over 120 fps data.
//! A standard rate that makes the data lines last as long as the audio is
//! taken only when a second, independent line of evidence names the same
//! rate: the header's own duration (frame count × frame time, or a clip's
//! start and end times), the file's own rate claim, the corpus's rate, or
//! the file name (`…_15fps.bvh`). Anything less is skipped with both
//! durations and the rates tried, so a user can see why.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::resample::{FpsSource, FrameRate};
use crate::source::Summary;

/// The frame rates motion capture and video are recorded at, the only ones
/// a repair may choose.
pub const STANDARD_RATES: [f64; 9] = [15.0, 20.0, 24.0, 25.0, 30.0, 50.0, 60.0, 100.0, 120.0];

/// Motion and audio within this many seconds of each other (one 15 Hz
/// frame) are `ok`; beyond it, up to the tolerance, `trimmed`.
pub const EXACT_S: f64 = 1.0 / 15.0;

/// A duration the header gives implies a rate of data lines / duration; it
/// names a standard rate when within this relative distance of it.
const IMPLIED_RATE_RELATIVE: f64 = 0.02;

/// How strictly motion and audio must agree.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AlignmentConfig {
    /// Largest relative difference between the audio's and the motion's
    /// durations, |audio / motion − 1|, that is kept (as `ok` or
    /// `trimmed`); beyond it the frame rate is repaired or the recording
    /// skipped.
    pub tolerance: f64,
    /// Skip instead of repairing.
    pub strict_fps: bool,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        AlignmentConfig {
            tolerance: 0.1,
            strict_fps: false,
        }
    }
}

/// What a recording's alignment check decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Motion and audio last as long as each other (within one 15 Hz frame).
    Ok,
    /// Kept; windows are cut only where both run, the rest is unused.
    Trimmed,
    /// Built at another frame rate than its header's; `reason` says why.
    Repaired,
    /// Not built; `reason` says why.
    Skipped,
}

impl Action {
    pub const ALL: [Action; 4] = [
        Action::Ok,
        Action::Trimmed,
        Action::Repaired,
        Action::Skipped,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Action::Ok => "ok",
            Action::Trimmed => "trimmed",
            Action::Repaired => "repaired",
            Action::Skipped => "skipped",
        }
    }
}

/// What a recording says about its own length, beside its data lines.
#[derive(Clone, Debug, PartialEq)]
pub struct Claims {
    pub frame_rate: FrameRate,
    /// Data frames (lines) in the file.
    pub data_frames: u64,
    /// The duration the file gives apart from its data lines: a BVH
    /// header's `Frames:` × `Frame Time:`, a TED clip's end − start time.
    pub declared_s: Option<f64>,
    /// A rate the file name states (`_15fps`).
    pub file_name_fps: Option<f64>,
}

impl Claims {
    /// The claims of a recording read as `summary`, from the file at `path`.
    pub fn of(summary: &Summary, path: &Path) -> Claims {
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        Claims {
            frame_rate: summary.frame_rate,
            data_frames: summary.source_frames,
            declared_s: summary.declared_s,
            file_name_fps: fps_in_name(&name),
        }
    }

    /// The motion's duration at `fps`.
    pub fn motion_s(&self, fps: f64) -> f64 {
        self.data_frames as f64 / fps
    }
}

/// The outcome of the check, with every figure it used.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Alignment {
    pub action: Action,
    /// The frame rate to build at (the repaired one when `repaired`).
    pub fps: f64,
    /// The motion's duration at `fps`.
    pub motion_s: f64,
    pub audio_s: f64,
    /// Seconds where both motion and audio run.
    pub overlap_s: f64,
    /// Empty when `ok`; otherwise what was found and done.
    pub reason: String,
}

/// Checks the motion `claims` describe against `audio_s` seconds of audio.
pub fn check(claims: &Claims, audio_s: f64, config: &AlignmentConfig) -> Alignment {
    let fps = claims.frame_rate.effective;
    let motion_s = claims.motion_s(fps);
    let outcome = |action, fps: f64, reason: String| {
        let motion_s = claims.motion_s(fps);
        Alignment {
            action,
            fps,
            motion_s,
            audio_s,
            overlap_s: motion_s.min(audio_s),
            reason,
        }
    };
    if audio_s <= 0.0 || motion_s <= 0.0 {
        let what = if audio_s <= 0.0 { "audio" } else { "motion" };
        return outcome(Action::Skipped, fps, format!("no {what} (it is empty)"));
    }
    let off = |motion_s: f64| (audio_s / motion_s - 1.0).abs();
    let durations = format!(
        "{audio_s:.2} s of audio against {motion_s:.2} s of motion ({} data lines at {} fps)",
        claims.data_frames,
        number(fps)
    );
    if off(motion_s) <= config.tolerance {
        let gap = audio_s - motion_s;
        if gap.abs() <= EXACT_S {
            return outcome(Action::Ok, fps, String::new());
        }
        let (longer, shorter) = if gap > 0.0 {
            ("audio", "motion")
        } else {
            ("motion", "audio")
        };
        let reason = format!(
            "{durations}: the {longer} runs {:.2} s ({:.1} %) past the {shorter}; windows only over the {:.2} s overlap",
            gap.abs(),
            100.0 * gap.abs() / motion_s.min(audio_s),
            motion_s.min(audio_s)
        );
        return outcome(Action::Trimmed, fps, reason);
    }

    let fitting: Vec<f64> = STANDARD_RATES
        .iter()
        .copied()
        .filter(|&rate| rate != fps && off(claims.motion_s(rate)) <= config.tolerance)
        .collect();
    let mut best: Option<(f64, Vec<String>)> = None;
    let mut tied = false;
    for &rate in &fitting {
        let found = evidence(claims, rate, audio_s, config.tolerance);
        if found.is_empty() {
            continue;
        }
        match &best {
            Some((_, most)) if found.len() == most.len() => tied = true,
            Some((_, most)) if found.len() < most.len() => {}
            _ => {
                tied = false;
                best = Some((rate, found));
            }
        }
    }
    let tried = STANDARD_RATES.map(number).join(", ");
    let tolerance = format!("{:.0} %", 100.0 * config.tolerance);
    match best {
        Some((rate, found)) if !tied => {
            let because = format!(
                "at {} fps the {} data lines last {:.2} s, and {}",
                number(rate),
                claims.data_frames,
                claims.motion_s(rate),
                found.join(", and ")
            );
            if config.strict_fps {
                let reason = format!(
                    "{durations}, beyond the {tolerance} tolerance; --strict-fps: not repaired ({because})"
                );
                return outcome(Action::Skipped, fps, reason);
            }
            let reason = format!("{durations}: repaired to {} fps: {because}", number(rate));
            outcome(Action::Repaired, rate, reason)
        }
        _ => {
            let fit = if fitting.is_empty() {
                "none makes the data lines last as long as the audio".to_string()
            } else {
                let rates: Vec<String> = fitting.iter().map(|r| number(*r)).collect();
                let nothing = if tied {
                    "the evidence does not single one out"
                } else {
                    "nothing else in the file, its name or the corpus names it"
                };
                format!("{} fps would fit, but {nothing}", rates.join(" or "))
            };
            let reason = format!(
                "{durations}, beyond the {tolerance} tolerance; rates tried ({tried} fps): {fit}"
            );
            outcome(Action::Skipped, fps, reason)
        }
    }
}

/// The lines of evidence, beside the data lines themselves, that the
/// recording was captured at `rate`.
fn evidence(claims: &Claims, rate: f64, audio_s: f64, tolerance: f64) -> Vec<String> {
    let rate_matches = |other: f64| (other / rate - 1.0).abs() <= IMPLIED_RATE_RELATIVE;
    let mut found = Vec::new();
    if let Some(declared_s) = claims.declared_s.filter(|s| *s > 0.0) {
        let implied = claims.data_frames as f64 / declared_s;
        if (audio_s / declared_s - 1.0).abs() <= tolerance && rate_matches(implied) {
            found.push(format!(
                "the file's own duration ({declared_s:.2} s) matches the audio"
            ));
        }
    }
    let frame_rate = &claims.frame_rate;
    if frame_rate.source != FpsSource::Header && frame_rate.header.is_some_and(rate_matches) {
        found.push(format!("the file's own frame rate is {} fps", number(rate)));
    }
    if frame_rate.source != FpsSource::CorpusDefault && rate_matches(frame_rate.corpus_default) {
        found.push(format!("the corpus's frame rate is {} fps", number(rate)));
    }
    if claims.file_name_fps.is_some_and(rate_matches) {
        found.push(format!("the file name says {} fps", number(rate)));
    }
    found
}

/// The rate a file name states as digits before `fps` (`_15fps`, `-30FPS`).
pub fn fps_in_name(name: &str) -> Option<f64> {
    let lower = name.to_ascii_lowercase();
    lower.match_indices("fps").find_map(|(at, _)| {
        let digits: String = lower[..at]
            .chars()
            .rev()
            .take_while(|c| c.is_ascii_digit())
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect();
        digits.parse::<f64>().ok().filter(|fps| *fps > 0.0)
    })
}

/// A rate as a short number: `15`, `29.97`.
fn number(fps: f64) -> String {
    format!("{}", (fps * 1000.0).round() / 1000.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A recording of `frames` data lines whose header claims `header_fps`
    /// and `declared_s`, in a corpus whose rate is `corpus_fps`.
    fn claims(
        frames: u64,
        header_fps: Option<f64>,
        corpus_fps: f64,
        declared_s: Option<f64>,
    ) -> Claims {
        Claims {
            frame_rate: FrameRate::resolve(None, header_fps, corpus_fps),
            data_frames: frames,
            declared_s,
            file_name_fps: None,
        }
    }

    const CONFIG: AlignmentConfig = AlignmentConfig {
        tolerance: 0.1,
        strict_fps: false,
    };

    #[test]
    fn matching_durations_are_ok_and_small_gaps_trimmed() {
        // 60 s at 120 fps against 60.03 s of audio: within a 15 Hz frame.
        let c = claims(7200, Some(120.0), 120.0, Some(60.0));
        let a = check(&c, 60.03, &CONFIG);
        assert_eq!(
            (a.action, a.fps, a.reason.as_str()),
            (Action::Ok, 120.0, "")
        );
        // Audio 3 % short: kept, over the overlap.
        let a = check(&c, 58.2, &CONFIG);
        assert_eq!(a.action, Action::Trimmed);
        assert_eq!((a.motion_s, a.overlap_s), (60.0, 58.2));
        assert!(
            a.reason
                .contains("the motion runs 1.80 s (3.1 %) past the audio"),
            "{}",
            a.reason
        );
        // Motion 5 % short of the audio: the audio's tail is unused.
        let a = check(&c, 63.0, &CONFIG);
        assert_eq!((a.action, a.overlap_s), (Action::Trimmed, 60.0));
        assert!(a.reason.contains("the audio runs 3.00 s"), "{}", a.reason);
    }

    #[test]
    fn a_header_claiming_120_fps_over_15_fps_lines_is_repaired() {
        // The BEAT sample: 957 lines at 15 fps under a header of 7669
        // frames at 1/120 s, beside 64.1 s of speech.
        let c = claims(957, Some(120.0), 120.0, Some(7669.0 / 120.0));
        let a = check(&c, 64.1, &CONFIG);
        assert_eq!(a.action, Action::Repaired, "{}", a.reason);
        assert_eq!((a.fps, a.motion_s), (15.0, 957.0 / 15.0));
        assert!(
            a.reason
                .contains("64.10 s of audio against 7.97 s of motion (957 data lines at 120 fps)"),
            "{}",
            a.reason
        );
        assert!(
            a.reason
                .contains("the file's own duration (63.91 s) matches the audio"),
            "{}",
            a.reason
        );
        // --strict-fps names the repair it refused.
        let strict = AlignmentConfig {
            strict_fps: true,
            ..CONFIG
        };
        let a = check(&c, 64.1, &strict);
        assert_eq!((a.action, a.fps), (Action::Skipped, 120.0));
        assert!(
            a.reason.contains("--strict-fps: not repaired (at 15 fps"),
            "{}",
            a.reason
        );
    }

    #[test]
    fn the_file_name_or_the_corpus_rate_are_evidence_too() {
        // A consistent header claiming 24 fps over what plays as 120 fps
        // (the GENEA case), with nothing else agreeing: skipped.
        let c = claims(12_000, Some(24.0), 24.0, Some(500.0));
        let a = check(&c, 100.0, &CONFIG);
        assert_eq!(a.action, Action::Skipped, "{}", a.reason);
        assert!(
            a.reason.contains("120 fps would fit, but nothing else"),
            "{}",
            a.reason
        );
        // The corpus ships 120 fps: repaired.
        let c = claims(12_000, Some(24.0), 120.0, Some(500.0));
        let a = check(&c, 100.0, &CONFIG);
        assert_eq!((a.action, a.fps), (Action::Repaired, 120.0), "{}", a.reason);
        assert!(
            a.reason.contains("the corpus's frame rate is 120 fps"),
            "{}",
            a.reason
        );
        // The file name says so.
        let mut c = claims(12_000, Some(24.0), 24.0, Some(500.0));
        c.file_name_fps = fps_in_name("take_120fps.bvh");
        assert_eq!(check(&c, 100.0, &CONFIG).fps, 120.0);
    }

    #[test]
    fn rates_the_evidence_cannot_tell_apart_are_skipped() {
        // 2450 lines against 100 s of audio: 24 and 25 fps both fit within
        // 10 %, and the header, whose duration implies neither, says 60.
        let mut c = claims(2450, Some(60.0), 60.0, Some(2450.0 / 60.0));
        c.file_name_fps = None;
        let a = check(&c, 100.0, &CONFIG);
        assert_eq!(a.action, Action::Skipped);
        assert!(a.reason.contains("24 or 25 fps would fit"), "{}", a.reason);
        assert!(
            a.reason
                .contains("rates tried (15, 20, 24, 25, 30, 50, 60, 100, 120 fps)"),
            "{}",
            a.reason
        );
        // The header's duration (98 s) implies 25 fps: repaired to 25.
        c.declared_s = Some(98.0);
        let a = check(&c, 100.0, &CONFIG);
        assert_eq!((a.action, a.fps), (Action::Repaired, 25.0), "{}", a.reason);
    }

    #[test]
    fn audio_half_as_long_as_a_consistent_header_is_skipped() {
        let c = claims(7200, Some(120.0), 120.0, Some(60.0));
        let a = check(&c, 30.0, &CONFIG);
        assert_eq!(a.action, Action::Skipped);
        assert!(a.reason.starts_with("30.00 s of audio against 60.00 s of motion (7200 data lines at 120 fps), beyond the 10 % tolerance"), "{}", a.reason);
        // Motion far longer than its audio, with no rate that fits.
        let a = check(&c, 5.0, &CONFIG);
        assert!(
            a.reason
                .ends_with("none makes the data lines last as long as the audio"),
            "{}",
            a.reason
        );
        // Nothing at all.
        assert_eq!(check(&c, 0.0, &CONFIG).reason, "no audio (it is empty)");
    }

    #[test]
    fn file_names_state_rates_before_fps() {
        assert_eq!(
            fps_in_name("2_scott_0_1_1.bvh_rot_vis_15fps.bvh"),
            Some(15.0)
        );
        assert_eq!(
            fps_in_name("067_Speech_2_x_1_0.unifiedgesture_tposed_30FPS.bvh"),
            Some(30.0)
        );
        assert_eq!(fps_in_name("fps_first.bvh"), None);
        assert_eq!(fps_in_name("take.bvh"), None);
    }
}
