//! The CNN diffusion policy: conditional U-Net1D, DDPM/DDIM noise schedules, training
//! (AdamW, warm-up + cosine, EMA), checkpoints (native and LeRobot) and batched sampling.

pub mod config;
pub mod fast;
pub mod schedule;
pub mod unet;
pub mod error;
pub mod tensors;
