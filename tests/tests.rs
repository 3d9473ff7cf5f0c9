//! The one integration-test binary (STYLE rule 12): heavy dependencies link once.
//!
//! Tests that need the licensed samples in `../shared` skip loudly when it is
//! absent and fail when `GESTADAPT_REQUIRE_SHARED=1` (as `.ci/run` sets);
//! the Python oracles follow the same rule.

mod common;
mod synthetic;

mod cli;
mod dataset;
mod formats;
mod learning;
mod oracles;
mod robots;
mod stats;
