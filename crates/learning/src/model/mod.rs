//! The workspace-conditioned diffusion model (paper §IV-B) in candle: its
//! configuration and presets, the layers with CPU-correct gradients, the
//! denoiser, the DDPM schedule and loss, the model's view of the data and
//! the parameter store. The seeded generator is [`gestadapt_dataset::rng`].

pub mod config;
pub mod data;
pub mod diffusion;
mod fused;
pub mod layers;
pub mod network;
pub mod params;

pub use config::Config;

/// The device models run on: the first CUDA GPU when built with the `cuda`
/// feature and one is present, else the CPU.
pub fn device() -> candle_core::Device {
    #[cfg(feature = "cuda")]
    if let Ok(device) = candle_core::Device::new_cuda(0) {
        return device;
    }
    candle_core::Device::Cpu
}
