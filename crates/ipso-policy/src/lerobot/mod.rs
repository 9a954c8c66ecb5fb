//! LeRobot `DiffusionPolicy` checkpoints, both layouts: LeRobot 0.4's (`config.json`,
//! `model.safetensors` with the network only, and processor pipelines holding the
//! normalisation statistics) and the earlier one (statistics as buffers inside the model).
//!
//! - [`config`]: `config.json`, read and written;
//! - [`features`]: feature names, types, normalisation modes, and the condition order;
//! - [`processors`]: the statistics in processor files or model buffers;
//! - [`import`]: a LeRobot directory → an ipso policy (ipso's observation order);
//! - [`export`]: an ipso policy → LeRobot 0.4's layout;
//! - [`roundtrip`]: ipso's chunk from given noise and the IO file LeRobot's check reads;
//! - [`vision`]: an image input's encoder settings and statistics.
//!
//! Image policies (`observation.image` + `observation.state`, LeRobot's ResNet-18 encoder
//! with GroupNorm) are imported and exported as well as keypoint ones.

pub mod config;
pub mod export;
pub mod features;
pub mod import;
pub mod processors;
pub mod roundtrip;
pub mod vision;

pub use config::{LeRobotConfig, read_config};
pub use export::{DEFAULT_STATE_DIM, export_lerobot};
pub use features::ObsLayout;
pub use import::{StatsLayout, import_lerobot, load_lerobot_unet};
pub use roundtrip::{chunk_from_noise, write_roundtrip_io};
