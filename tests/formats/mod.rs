//! Formats: malformed and unusual files.

pub mod bad_input;
pub mod format_quirks;
