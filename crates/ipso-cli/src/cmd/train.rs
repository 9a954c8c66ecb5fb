//! `ipso train`: train a diffusion policy from a TOML config.

use anyhow::{Result, bail};
use clap::Args;

/// Arguments of `ipso train`.
#[derive(Args)]
pub struct TrainArgs {
    /// The TOML training config.
    #[arg(long)]
    pub config: std::path::PathBuf,
}

/// Train a policy.
pub fn run(_a: TrainArgs) -> Result<()> {
    bail!("training is not wired yet")
}
