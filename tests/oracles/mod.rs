//! Independent references run beside ours: Python libraries reading or computing the same thing.

pub mod fk;
pub mod npz;
pub mod pickle;
pub mod smplx;
pub mod wav;
