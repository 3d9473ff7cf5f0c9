//! The caps that every reader and command checks its input against before it
//! allocates, in one place.
//!
//! A corrupt or hostile file can claim anything in a header: a frame time of
//! 1000 s, a 6 GB array, a 1 Hz WAV that resamples to 12 GB. Each claim that
//! sizes work or memory is checked here first, and one out of range is
//! refused with a [`LimitError`] that names the value, the cap and how to
//! raise it. The defaults are generous for every real corpus (hours-long
//! takes, 240 fps capture, 48 kHz audio, the SMPL-X model's 100 MB of blend
//! shapes); a user who needs more raises one cap for one run with the
//! command line's `--limit NAME=VALUE`, which sets the process's limits once
//! before any work starts ([`set`]).

use std::fmt;
use std::sync::OnceLock;

/// The caps. [`Limits::default`] holds the documented defaults.
#[derive(Clone, Debug, PartialEq)]
pub struct Limits {
    /// Slowest frame rate a recording may have, in frames per second.
    pub min_fps: f64,
    /// Fastest frame rate a recording may have, in frames per second.
    pub max_fps: f64,
    /// Longest recording (motion or audio), in seconds.
    pub max_duration_s: f64,
    /// Most joints (End Sites included) in one skeleton.
    pub max_joints: usize,
    /// Lowest audio sample rate, in Hz.
    pub min_sample_rate: u32,
    /// Highest audio sample rate, in Hz.
    pub max_sample_rate: u32,
    /// Largest decoded array (an npy member, a pickled array), in bytes.
    pub max_array_bytes: u64,
    /// Largest training or evaluation batch, in windows.
    pub max_batch: usize,
    /// Fastest robot control rate, in Hz.
    pub max_control_rate: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            min_fps: 1.0,
            max_fps: 1000.0,
            max_duration_s: 6.0 * 3600.0,
            max_joints: 4096,
            min_sample_rate: 4000,
            max_sample_rate: 384_000,
            max_array_bytes: 2 << 30,
            max_batch: 4096,
            max_control_rate: 1000.0,
        }
    }
}

/// Every cap's name, its unit and what it bounds, for `--limit` and the docs.
pub const NAMES: [(&str, &str, &str); 9] = [
    ("min_fps", "fps", "slowest recording frame rate"),
    ("max_fps", "fps", "fastest recording frame rate"),
    ("max_duration_s", "s", "longest recording, motion or audio"),
    ("max_joints", "joints", "most joints in one skeleton"),
    ("min_sample_rate", "Hz", "lowest audio sample rate"),
    ("max_sample_rate", "Hz", "highest audio sample rate"),
    ("max_array_bytes", "bytes", "largest decoded array"),
    ("max_batch", "windows", "largest batch"),
    ("max_control_rate", "Hz", "fastest robot control rate"),
];

impl Limits {
    /// These limits with `NAME=VALUE` overrides applied, e.g.
    /// `max_duration_s=86400`. A name that is no cap, or a value that is not
    /// a positive number of its kind, is an error naming both.
    pub fn with_overrides<S: AsRef<str>>(mut self, overrides: &[S]) -> Result<Self, String> {
        for text in overrides {
            let text = text.as_ref();
            let (name, value) = text
                .split_once('=')
                .ok_or_else(|| format!("--limit `{text}`: expected NAME=VALUE"))?;
            let (name, value) = (name.trim(), value.trim());
            let bad = || format!("--limit {name}: `{value}` is not a positive number");
            let float = || {
                value
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && *v > 0.0)
                    .ok_or_else(bad)
            };
            let integer = || value.parse::<u64>().ok().filter(|v| *v > 0).ok_or_else(bad);
            let small = |v: u64| usize::try_from(v).map_err(|_| bad());
            let rate = |v: u64| u32::try_from(v).map_err(|_| bad());
            match name {
                "min_fps" => self.min_fps = float()?,
                "max_fps" => self.max_fps = float()?,
                "max_duration_s" => self.max_duration_s = float()?,
                "max_joints" => self.max_joints = small(integer()?)?,
                "min_sample_rate" => self.min_sample_rate = rate(integer()?)?,
                "max_sample_rate" => self.max_sample_rate = rate(integer()?)?,
                "max_array_bytes" => self.max_array_bytes = integer()?,
                "max_batch" => self.max_batch = small(integer()?)?,
                "max_control_rate" => self.max_control_rate = float()?,
                _ => {
                    let known: Vec<&str> = NAMES.iter().map(|(n, _, _)| *n).collect();
                    return Err(format!(
                        "--limit: `{name}` is no limit (known: {})",
                        known.join(", ")
                    ));
                }
            }
        }
        if self.min_fps > self.max_fps || self.min_sample_rate > self.max_sample_rate {
            return Err("--limit: a minimum is above its maximum".to_string());
        }
        Ok(self)
    }

    /// `fps` (what the value is, e.g. "the header's frame rate") within
    /// [`min_fps`, `max_fps`].
    ///
    /// [`min_fps`]: Limits::min_fps
    /// [`max_fps`]: Limits::max_fps
    pub fn check_fps(&self, what: &str, fps: f64) -> Result<(), LimitError> {
        if !(fps.is_finite() && fps > 0.0) {
            return Err(LimitError::not_positive(what, fps, "fps"));
        }
        if fps < self.min_fps {
            return Err(LimitError::below(what, fps, "min_fps", self.min_fps, "fps"));
        }
        if fps > self.max_fps {
            return Err(LimitError::above(what, fps, "max_fps", self.max_fps, "fps"));
        }
        Ok(())
    }

    /// A duration in seconds (of motion or audio) within [`max_duration_s`].
    ///
    /// [`max_duration_s`]: Limits::max_duration_s
    pub fn check_duration(&self, what: &str, seconds: f64) -> Result<(), LimitError> {
        if seconds.is_nan() || seconds > self.max_duration_s {
            return Err(LimitError::above(
                what,
                seconds,
                "max_duration_s",
                self.max_duration_s,
                "s",
            ));
        }
        Ok(())
    }

    /// A skeleton's joint count within [`max_joints`].
    ///
    /// [`max_joints`]: Limits::max_joints
    pub fn check_joints(&self, what: &str, joints: usize) -> Result<(), LimitError> {
        if joints > self.max_joints {
            return Err(LimitError::above(
                what,
                joints as f64,
                "max_joints",
                self.max_joints as f64,
                "joints",
            ));
        }
        Ok(())
    }

    /// An audio sample rate within [`min_sample_rate`, `max_sample_rate`].
    ///
    /// [`min_sample_rate`]: Limits::min_sample_rate
    /// [`max_sample_rate`]: Limits::max_sample_rate
    pub fn check_sample_rate(&self, what: &str, rate: u32) -> Result<(), LimitError> {
        let value = f64::from(rate);
        if rate < self.min_sample_rate {
            let min = f64::from(self.min_sample_rate);
            return Err(LimitError::below(what, value, "min_sample_rate", min, "Hz"));
        }
        if rate > self.max_sample_rate {
            let max = f64::from(self.max_sample_rate);
            return Err(LimitError::above(what, value, "max_sample_rate", max, "Hz"));
        }
        Ok(())
    }

    /// A decoded array's size in bytes within [`max_array_bytes`]; `None`
    /// (the size overflows 64 bits) is refused too.
    ///
    /// [`max_array_bytes`]: Limits::max_array_bytes
    pub fn check_array_bytes(&self, what: &str, bytes: Option<u64>) -> Result<(), LimitError> {
        match bytes {
            Some(b) if b <= self.max_array_bytes => Ok(()),
            _ => Err(LimitError::above(
                what,
                bytes.map_or(f64::INFINITY, |b| b as f64),
                "max_array_bytes",
                self.max_array_bytes as f64,
                "bytes",
            )),
        }
    }

    /// A batch size within [`max_batch`].
    ///
    /// [`max_batch`]: Limits::max_batch
    pub fn check_batch(&self, what: &str, batch: usize) -> Result<(), LimitError> {
        if batch == 0 {
            return Err(LimitError::not_positive(what, 0.0, "windows"));
        }
        if batch > self.max_batch {
            let (value, max) = (batch as f64, self.max_batch as f64);
            return Err(LimitError::above(what, value, "max_batch", max, "windows"));
        }
        Ok(())
    }

    /// A control rate in Hz within [`max_control_rate`].
    ///
    /// [`max_control_rate`]: Limits::max_control_rate
    pub fn check_control_rate(&self, what: &str, rate: f64) -> Result<(), LimitError> {
        if !(rate.is_finite() && rate > 0.0) {
            return Err(LimitError::not_positive(what, rate, "Hz"));
        }
        if rate > self.max_control_rate {
            let max = self.max_control_rate;
            return Err(LimitError::above(what, rate, "max_control_rate", max, "Hz"));
        }
        Ok(())
    }
}

/// A value outside its cap: what it is, the value, the cap's name and value.
/// (Boxed, so that the error enums that carry it stay small.)
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct LimitError(Box<Refusal>);

/// What a [`LimitError`] says.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{what} is {} {unit}, {relation}", Shown(*.value))]
struct Refusal {
    what: String,
    value: f64,
    unit: &'static str,
    /// The cap broken (`max_fps`, …), or `None` for a value that is not
    /// a positive number at all.
    limit: Option<&'static str>,
    relation: String,
}

impl LimitError {
    /// The cap broken (`max_fps`, …), or `None` for a value that is not a
    /// positive number at all.
    pub fn limit(&self) -> Option<&'static str> {
        self.0.limit
    }

    fn not_positive(what: &str, value: f64, unit: &'static str) -> Self {
        LimitError(Box::new(Refusal {
            what: what.to_string(),
            value,
            unit,
            limit: None,
            relation: "not a positive finite number".to_string(),
        }))
    }

    fn above(what: &str, value: f64, name: &'static str, cap: f64, unit: &'static str) -> Self {
        Self::outside(what, value, (name, cap, unit), "above", "raise")
    }

    fn below(what: &str, value: f64, name: &'static str, cap: f64, unit: &'static str) -> Self {
        Self::outside(what, value, (name, cap, unit), "below", "lower")
    }

    /// `value` on the wrong `side` of the cap (its name, value and unit).
    fn outside(
        what: &str,
        value: f64,
        (name, cap, unit): (&'static str, f64, &'static str),
        side: &str,
        verb: &str,
    ) -> Self {
        LimitError(Box::new(Refusal {
            what: what.to_string(),
            value,
            unit,
            limit: Some(name),
            relation: format!(
                "{side} the limit {name} = {} ({verb} it with --limit {name}=VALUE)",
                Shown(cap)
            ),
        }))
    }
}

/// A number as people write it, to six significant digits and at least two
/// decimals: `1000`, `0.5`, `10.0167`, `21600.02`, `2147483648`, `1e-300`.
struct Shown(f64);

impl fmt::Display for Shown {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        if !v.is_finite() || (v.fract() == 0.0 && v.abs() < 1e15) {
            return write!(f, "{v}");
        }
        if !(1e-4..1e15).contains(&v.abs()) {
            return write!(f, "{v:e}");
        }
        let decimals = (5 - v.abs().log10().floor() as i32).max(2) as usize;
        let text = format!("{v:.decimals$}");
        let text = text.trim_end_matches('0').trim_end_matches('.');
        f.write_str(text)
    }
}

static LIMITS: OnceLock<Limits> = OnceLock::new();

/// The process's limits: those [`set`] was given, else the defaults.
pub fn limits() -> &'static Limits {
    LIMITS.get_or_init(Limits::default)
}

/// Fixes the process's limits; the command line calls it once, before any
/// reader runs. A second call, or one after [`limits`] was read, is refused
/// and returns the limits that stay in force.
pub fn set(limits: Limits) -> Result<(), Limits> {
    LIMITS.set(limits)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_admit_every_real_corpus_and_refuse_the_hostile_claims() {
        let l = Limits::default();
        // Real corpora: BEAT 120 fps, Trinity 60, ZEGGS 60, TED 15, capture at 240.
        for fps in [15.0, 30.0, 60.0, 120.0, 240.0] {
            l.check_fps("rate", fps).unwrap();
        }
        // A 1000 s frame time, 1e300 s, zero, a negative and NaN.
        for fps in [1e-3, 1e-300, f64::INFINITY, -2.0, f64::NAN, 0.0] {
            assert!(l.check_fps("rate", fps).is_err(), "{fps}");
        }
        let e = l.check_fps("rate", 1e-300).unwrap_err().to_string();
        assert!(e.starts_with("rate is 1e-300 fps, below"), "{e}");
        let e = l
            .check_duration("take", 21600.0 + 1.0 / 60.0)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("take is 21600.02 s, above"), "{e}");
        let e = l
            .check_duration("take", 7.0 * 3600.0 + 0.25)
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("take is 25200.25 s, above"), "{e}");
        l.check_duration("take", 3.0 * 3600.0).unwrap();
        assert!(l.check_duration("take", 7.0 * 3600.0).is_err());
        assert!(l.check_duration("take", f64::NAN).is_err());
        for rate in [16_000, 44_100, 48_000, 96_000] {
            l.check_sample_rate("wav", rate).unwrap();
        }
        assert!(l.check_sample_rate("wav", 1).is_err());
        // The SMPL-X model's blend shapes: 10475 × 3 × 400 f64.
        l.check_array_bytes("shapedirs", Some(10475 * 3 * 400 * 8))
            .unwrap();
        assert!(l.check_array_bytes("x", Some(6 << 30)).is_err());
        assert!(l.check_array_bytes("x", None).is_err());
        assert!(l.check_batch("--batch", 100_000_000).is_err());
        assert!(l.check_batch("--batch", 0).is_err());
        assert!(l.check_control_rate("--rate", 1e9).is_err());
        l.check_joints("skeleton", 75).unwrap();
        assert!(l.check_joints("skeleton", 200_000).is_err());
    }

    #[test]
    fn messages_name_the_value_the_cap_and_the_override() {
        let e = Limits::default().check_fps("take.bvh: the header's frame rate", 0.001);
        assert_eq!(e.as_ref().unwrap_err().limit(), Some("min_fps"));
        assert_eq!(
            e.unwrap_err().to_string(),
            "take.bvh: the header's frame rate is 0.001 fps, below the limit min_fps = 1 \
             (lower it with --limit min_fps=VALUE)"
        );
        let e = Limits::default().check_array_bytes("a.npz: member `x`", Some(6 << 30));
        assert_eq!(
            e.unwrap_err().to_string(),
            "a.npz: member `x` is 6442450944 bytes, above the limit max_array_bytes = \
             2147483648 (raise it with --limit max_array_bytes=VALUE)"
        );
    }

    #[test]
    fn overrides_set_one_cap_and_refuse_unknown_names_and_bad_values() {
        let l = Limits::default()
            .with_overrides(&["max_duration_s=86400", "max_batch = 8192"])
            .unwrap();
        assert_eq!((l.max_duration_s, l.max_batch), (86400.0, 8192));
        assert_eq!(l.max_fps, Limits::default().max_fps);
        let e = Limits::default()
            .with_overrides(&["max_speed=3"])
            .unwrap_err();
        assert!(
            e.contains("`max_speed` is no limit") && e.contains("max_fps"),
            "{e}"
        );
        for bad in [
            "max_fps=-1",
            "max_fps=nan",
            "max_batch=1.5",
            "max_fps",
            "min_fps=2000",
        ] {
            assert!(Limits::default().with_overrides(&[bad]).is_err(), "{bad}");
        }
    }
}
