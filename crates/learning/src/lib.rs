//! The workspace-conditioned diffusion model and everything that learns or
//! judges: [`model`] (the network, its configs and layers), [`optimizer`]
//! (AdamW and the learning-rate schedule), [`train`] (training from the
//! shards), [`checkpoint`] (the trained model, its optimiser and reader
//! position, as one safetensors file), [`sample`] (generation inside a wrist
//! box), [`fgd`] (the feature extractor behind the FGD metric) and [`eval`]
//! (the paper's metrics over the test windows); [`threads`] sizes the one
//! thread pool they compute on.

pub mod checkpoint;
pub mod eval;
pub mod fgd;
pub mod model;
pub mod optimizer;
pub mod sample;
pub mod threads;
pub mod train;
