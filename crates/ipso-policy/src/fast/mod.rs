//! A dedicated inference and training path for the U-Net in plain Rust (no autodiff).
//!
//! [`FastUnet`] evaluates the noise model ε_θ(τ, t, cond) of the conditional U-Net1D
//! (`shared/spec/diffusion-policy.md`) from LeRobot-named weights. Activations are channels-last
//! and zero-padded per sample, so every convolution is one GEMM whose A rows are contiguous runs
//! of the input (no im2col copy), against weights packed once at load time; GroupNorm, Mish,
//! FiLM and residual adds are fused into one pass after each convolution; the conditioning path
//! runs once per distinct (timestep, condition); the batch is split over rayon threads.
//!
//! For training, [`FastUnet::loss_and_grads`] runs a recording forward pass and a hand-written
//! backward pass over the same packed layers (`tape.rs`, `backward.rs`, `grad_*.rs`,
//! `grads.rs`), returning the loss and every parameter's gradient in burn's visit order.

mod act;
mod backward;
mod conv;
mod embed;
mod error;
mod forward;
pub(crate) mod gemm;
mod grad_cond;
pub(crate) mod grad_conv;
mod grad_norm;
mod grads;
mod kernel;
mod norm;
mod tape;
mod unet;
mod weights;

pub use error::FastError;
pub use unet::FastUnet;
pub use weights::LEROBOT_PREFIX;
