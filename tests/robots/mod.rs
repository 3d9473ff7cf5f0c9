//! Robots: retargeting onto the real robot models.

pub mod retarget;
