//! `ipso export lerobot` and `ipso import lerobot`: a policy directory written in LeRobot
//! 0.4's layout (with the IO file `shared/tools/lerobot_roundtrip.py` checks it with), and a
//! LeRobot diffusion checkpoint (0.4 or earlier) read into a native policy directory.

use super::run_dir::load_policy;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use ipso_policy::lerobot::{DEFAULT_STATE_DIM, export_lerobot, import_lerobot, write_roundtrip_io};
use std::path::PathBuf;

/// Formats `ipso export` writes.
#[derive(Subcommand)]
pub enum ExportCommand {
    /// LeRobot 0.4: config.json, model.safetensors, policy_{pre,post}processor files.
    Lerobot(ExportLeRobotArgs),
}

/// Formats `ipso import` reads.
#[derive(Subcommand)]
pub enum ImportCommand {
    /// A LeRobot diffusion checkpoint (0.4 processors, or statistics in the model before 0.4).
    Lerobot(ImportLeRobotArgs),
}

/// Arguments of `ipso export lerobot`.
#[derive(Args)]
pub struct ExportLeRobotArgs {
    /// The native policy directory (policy.json + model.safetensors).
    #[arg(long)]
    pub policy: PathBuf,
    /// The directory to write (created if needed).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the round-trip IO file here: observation histories, a start noise and
    /// ipso's own actions from it (for shared/tools/lerobot_roundtrip.py).
    #[arg(long)]
    pub io: Option<PathBuf>,
    /// Width of observation.state, the last values of each observation step (the rest is
    /// observation.environment_state). Default: what an import recorded, else 2 (the agent).
    #[arg(long, value_parser = super::at_least_one)]
    pub state_dim: Option<usize>,
    /// Observation histories in the IO file.
    #[arg(long, default_value_t = 8, value_parser = super::at_least_one)]
    pub io_batch: usize,
    /// Seed of the IO file's observations and noise.
    #[arg(long, default_value_t = 0)]
    pub io_seed: u64,
}

/// Arguments of `ipso import lerobot`.
#[derive(Args)]
pub struct ImportLeRobotArgs {
    /// The LeRobot checkpoint directory (config.json + model.safetensors [+ processors]).
    #[arg(long = "from")]
    pub from: PathBuf,
    /// The native policy directory to write.
    #[arg(long)]
    pub out: PathBuf,
}

/// Run `ipso export …`.
pub fn run_export(c: ExportCommand) -> Result<()> {
    let ExportCommand::Lerobot(a) = c;
    let policy = load_policy(&a.policy)?;
    let frame = policy.frame_shape();
    if frame.is_some() && a.io.is_some() {
        bail!(
            "--io writes the round-trip IO file of keypoint policies; {} is an image policy",
            a.policy.display()
        );
    }
    let layout = export_lerobot(&policy, &a.out, a.state_dim)
        .with_context(|| format!("cannot export {} for LeRobot", a.policy.display()))?;
    if let Some([c, h, w]) = frame {
        println!(
            "wrote {} in LeRobot 0.4's layout: observation.state ({}, MIN_MAX) + observation.image ({c} x {h} x {w}, MEAN_STD)",
            a.out.display(),
            layout.state
        );
        return Ok(());
    }
    println!(
        "wrote {} in LeRobot 0.4's layout: observation.state ({}) + observation.environment_state ({}), all MIN_MAX",
        a.out.display(),
        layout.state,
        layout.env
    );
    if a.state_dim.is_none() && layout.state == DEFAULT_STATE_DIM {
        println!(
            "  (observation.state = the last {DEFAULT_STATE_DIM} values of each step; --state-dim chooses another split)"
        );
    }
    if let Some(io) = &a.io {
        write_roundtrip_io(&policy, layout, io, a.io_batch, a.io_seed)
            .with_context(|| format!("cannot write the round-trip IO file {}", io.display()))?;
        println!(
            "wrote {} ({} histories, seed {}): check with `python shared/tools/lerobot_roundtrip.py {} {}`",
            io.display(),
            a.io_batch,
            a.io_seed,
            a.out.display(),
            io.display()
        );
    }
    Ok(())
}

/// Run `ipso import …`.
pub fn run_import(c: ImportCommand) -> Result<()> {
    let ImportCommand::Lerobot(a) = c;
    let same = match (a.from.canonicalize(), a.out.canonicalize()) {
        (Ok(f), Ok(o)) => f == o,
        _ => false,
    };
    if same {
        bail!(
            "--out {} is the LeRobot directory itself; its model.safetensors would be overwritten",
            a.out.display()
        );
    }
    let (policy, stats) = import_lerobot(&a.from)
        .with_context(|| format!("cannot import the LeRobot policy in {}", a.from.display()))?;
    policy
        .save(&a.out)
        .with_context(|| format!("cannot write the policy to {}", a.out.display()))?;
    let m = &policy.meta;
    let per_step = match policy.frame_shape() {
        Some([c, h, w]) => format!("{} state values and a {c} x {h} x {w} image", m.obs_dim),
        None => format!("{} values (environment state, then state)", m.obs_dim),
    };
    println!(
        "wrote {} (statistics from {}): observation per step {per_step}, {} steps, {} actions executed of {}",
        a.out.display(),
        stats.describe(),
        m.obs_steps,
        m.action_steps,
        m.unet.horizon
    );
    Ok(())
}
