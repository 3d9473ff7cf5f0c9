//! The dataset build (`gestadapt build`): scanned and split recordings →
//! windows → Parquet shards.
//!
//! [`config`] holds the thresholds; [`window`] cuts one recording.

pub mod config;
pub mod window;
