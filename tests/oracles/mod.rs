//! Independent references run beside ours: Python libraries reading or computing the same thing.

pub mod fk;
pub mod wav;
