//! The BVH motion-capture format: the joint hierarchy, a streaming reader of
//! the motion lines, and the channel → pose → world-position kinematics.
//!
//! The reader trusts the data lines over the header's `Frames:` count (derived
//! copies of BEAT keep a 120 fps header over 15 fps data) and accepts what
//! real exporters write: keywords in any case (`End site` in Trinity and
//! GENEA 2020, `End Site` in BEAT, ZEGGS and Blender), `Frames: N.0`,
//! `Frame time:` and labels with the colon glued, spaced or left out (pymo
//! ignores colons), `\n`, `\r\n` or lone `\r` line ends, tabs, blank lines,
//! trailing blanks, a byte-order mark, no newline at the end, a `{` on the
//! joint's line, several `ROOT`s, and Latin-1 names. Every malformed input
//! is a [`BvhError`] naming the file and line.

mod header;
mod motion;
pub mod number;
mod pose;

use std::path::PathBuf;

pub use header::{Channel, Header, Joint};
pub use motion::BvhReader;
pub use pose::{euler_deg, LocalPose, PoseScratch};

/// A BVH file that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum BvhError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}:{line}: {kind}", path.display())]
    Parse {
        path: PathBuf,
        line: u64,
        kind: ParseError,
    },
}

/// What is wrong at a given line of a BVH file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    #[error("not a text BVH file (binary data)")]
    Binary,
    #[error("expected `{expected}`, found `{found}`")]
    Unexpected { expected: String, found: String },
    #[error("file ends inside the {section}")]
    Truncated { section: &'static str },
    #[error("unknown channel name `{0}` (expected X/Y/Z position or rotation)")]
    UnknownChannel(String),
    #[error("joint `{joint}` lists channel {channel} twice")]
    DuplicateChannel { joint: String, channel: Channel },
    #[error("CHANNELS declares {declared} channels but names {found}")]
    ChannelDeclaration { declared: usize, found: usize },
    #[error("joint `{0}` appears twice in the hierarchy")]
    DuplicateJoint(String),
    #[error("bad number `{token}`")]
    BadNumber { token: String },
    #[error("data line has {found} values, expected {expected} (one per channel)")]
    ValueCount { expected: usize, found: usize },
    #[error("value {column} (channel {channel}) is `{token}`: not a finite number")]
    NonFinite {
        column: usize,
        channel: String,
        token: String,
    },
    #[error("value {column} (channel {channel}) is `{token}`: not a number")]
    BadValue {
        column: usize,
        channel: String,
        token: String,
    },
    #[error("MOTION section has no data lines")]
    EmptyMotion,
    #[error("line is longer than {max_bytes} bytes")]
    LineTooLong { max_bytes: usize },
    #[error("hierarchy nests deeper than {max} joints")]
    TooDeep { max: usize },
    #[error(transparent)]
    Limit(#[from] crate::limits::LimitError),
}
