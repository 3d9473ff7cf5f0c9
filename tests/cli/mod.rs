//! The binary: commands, exit codes, outputs other tools read.

pub mod commands;
