//! Training a diffusion policy: config, AdamW + schedule + EMA, the loop, checkpoints.

mod checkpoint;
mod config;
mod image;
mod optimizer;
mod params;
mod run;
mod trainer;
mod warm_start;

pub use config::{BACKEND_BURN, BACKEND_FAST, ImageNetConfig, NetworkConfig, TrainConfig};
pub use optimizer::{OptimConfig, OptimState};
pub use params::{param_shapes, param_values, set_params, update_params};
pub use run::{RunOptions, TrainReport, checkpoint_dir, policy_dir, run_training, snapshot_dir};
pub use trainer::Trainer;
