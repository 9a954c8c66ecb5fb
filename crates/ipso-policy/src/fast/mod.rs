//! A dedicated inference path for the frozen U-Net in plain Rust (no autodiff).
//!
//! [`FastUnet`] evaluates the noise model ε_θ(τ, t, cond) of the conditional U-Net1D
//! (`shared/spec/diffusion-policy.md`) from LeRobot-named weights. Activations are channels-last
//! and zero-padded per sample, so every convolution is one GEMM whose A rows are contiguous runs
//! of the input (no im2col copy), against weights packed once at load time; GroupNorm, Mish,
//! FiLM and residual adds are fused into one pass after each convolution; the conditioning path
//! runs once per distinct (timestep, condition); the batch is split over rayon threads.

mod act;
mod conv;
mod embed;
mod error;
mod forward;
mod gemm;
mod kernel;
mod norm;
mod unet;
mod weights;

pub use error::FastError;
pub use unet::FastUnet;
pub use weights::LEROBOT_PREFIX;
