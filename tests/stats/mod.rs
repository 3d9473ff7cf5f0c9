//! Statistics and comparison of builds.

pub mod report;
