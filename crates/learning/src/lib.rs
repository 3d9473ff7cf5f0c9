//! The workspace-conditioned diffusion model and everything that learns or
//! judges: [`model`] (the network, its configs and layers), [`train`] (training
//! from the shards, checkpoints), [`sample`] (generation inside a wrist box),
//! [`fgd`] (the feature extractor behind the FGD metric) and [`eval`] (the
//! paper's metrics over the test windows).

pub mod eval;
pub mod fgd;
pub mod model;
pub mod sample;
pub mod train;
