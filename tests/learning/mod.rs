//! Learning: train, sample and evaluate.

pub mod eval;
pub mod live;
pub mod sample;
pub mod train;
