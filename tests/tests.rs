//! The one integration-test binary (STYLE rule 12): heavy dependencies link once.
//!
//! Tests that need the licensed samples in `../shared` skip loudly when it is
//! absent and fail when `GESTADAPT_REQUIRE_SHARED=1` (as `.ci/run` sets);
//! the Python oracles follow the same rule.

mod bad_input;
mod build;
mod bvh_export;
mod cli;
mod common;
mod eval;
mod format_quirks;
mod oracle;
mod representation;
mod retarget;
mod sample;
mod samples;
mod scan_split;
mod schemas;
mod smplx_corpora;
mod stats;
mod synthetic;
mod ted;
mod train;
mod trinity;
