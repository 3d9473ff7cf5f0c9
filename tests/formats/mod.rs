//! Formats: malformed and unusual files, and values built to cover a
//! format whole (shared with the oracles).

pub mod bad_input;
pub mod format_quirks;
pub mod npz;
pub mod pickle;
