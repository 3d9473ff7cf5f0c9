//! Fréchet Gesture Distance: the feature extractor (a gesture autoencoder
//! trained on the build's train windows by `gestadapt train-fgd`, frozen
//! afterwards) and the Fréchet distance between feature sets in f64.

pub mod distance;
pub mod network;
pub mod train;

pub use distance::{frechet_distance, DistanceError};
pub use train::{Extractor, FgdConfig, FgdError};
