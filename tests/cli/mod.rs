//! The binary: commands, exit codes, outputs other tools read.

pub mod commands;
mod exit_codes;
mod hostile_inputs;
mod hostile_models;
