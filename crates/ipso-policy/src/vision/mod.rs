//! The image encoder of the visual diffusion policy: LeRobot's `DiffusionRgbEncoder` on the
//! fast CPU path (`shared/spec/diffusion-policy.md`, image encoder section).
//!
//! A frame (C, H, W), normalised, is cropped (centre at inference, random in training), run
//! through a ResNet-18-shaped backbone whose BatchNorms are GroupNorm(C/16, C) and whose
//! average pool and fc are removed, then SpatialSoftmax (1x1 conv to K keypoints, softmax over
//! pixels, expected (x, y) on LeRobot's [-1, 1] grid) and Linear(2K, 2K) → ReLU. Convolutions
//! are packed GEMMs over padded channels-last maps, reusing the U-Net's kernels (`fast/gemm`).
//!
//! Files, one concept each:
//! * `config.rs` — [`EncoderConfig`], map sizes, tensor names and shapes;
//! * `map.rs` — padded channels-last maps; `crop.rs` — input checks, crops, normalisation;
//! * `conv2d.rs`, `norm2d.rs`, `pool.rs`, `softmax.rs` — the layers, forward and backward;
//! * `resnet.rs` — the network and its inference pass; `tape.rs` / `backward.rs` / `grads.rs`
//!   — the recording forward pass, the backward pass and the gradient accumulators;
//! * `encoder.rs` — [`RgbEncoder`], batching over threads; `load.rs` — building from named
//!   tensors (LeRobot checkpoints); `init.rs` — fresh weights; `cond.rs` — the global
//!   condition [state, feature] per step; `ops.rs` — single layers on plain arrays (checks).

mod backward;
mod cond;
mod config;
mod conv2d;
mod crop;
mod encoder;
mod error;
mod grads;
mod init;
mod load;
mod map;
mod norm2d;
pub mod ops;
mod pool;
mod resnet;
mod softmax;
mod tape;

pub use cond::CondLayout;
pub use config::{EncoderConfig, RGB_ENCODER_PREFIX};
pub use crop::{CropAt, ImageNorm, centre_crop, random_crops};
pub use encoder::{EncoderTape, RgbEncoder};
pub use error::VisionError;
pub use load::rgb_encoder_from_tensors;
