//! The CNN diffusion policy: conditional U-Net1D, DDPM/DDIM noise schedules, training
//! (AdamW, warm-up + cosine, EMA), checkpoints (native and LeRobot) and batched sampling.

pub mod config;
pub mod error;
pub mod fast;
pub mod features;
pub mod image;
pub mod lerobot;
pub mod obs;
pub mod policy;
mod policy_dir;
mod sampling;
pub mod schedule;
pub mod tensors;
pub mod train;
pub mod unet;
pub mod vision;
pub mod weights;

pub use policy::DiffusionPolicy;
