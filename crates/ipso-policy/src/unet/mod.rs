//! The conditional 1-D U-Net ε_θ(τ, t, cond) of the CNN diffusion policy.

mod blocks;
mod init;
mod load;
mod model;
mod names;

pub use blocks::{ConvBlock, ResBlock};
pub use init::reset_parameters;
pub use load::unet_from_tensors;
pub use model::{ConditionalUnet1d, DownStage, UpStage, step_embedding};
pub use names::{LEROBOT_PREFIX, NamedTensor, lerobot_name, named_tensors};
