//! `ipso dynamics`: train the PushT keypoint dynamics model from a TOML config, and report its
//! open-loop errors on the held-out demonstrations next to the oracle and no-motion baselines.

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use ipso_data::pusht::{PushTDataset, store_path};
use ipso_dynamics::pusht::data::holdout_split;
use ipso_dynamics::pusht::eval::{ErrorRow, NoMotion, markdown, open_loop_errors};
use ipso_dynamics::pusht::oracle::OracleDynamics;
use ipso_dynamics::pusht::train::{DynamicsTrainConfig, train};
use ipso_dynamics::pusht::{io, model::LearnedDynamics};
use ipso_envs::pusht::PushTParams;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Subcommands of `ipso dynamics`.
#[derive(Subcommand)]
pub enum DynamicsCommand {
    /// Train a keypoint dynamics model from a TOML config (see configs/pusht_dynamics.toml).
    Train(TrainDynArgs),
    /// Open-loop keypoint errors (1/8/16 steps) on the held-out demonstrations.
    Eval(EvalDynArgs),
}

/// Arguments of `ipso dynamics train`.
#[derive(Args)]
pub struct TrainDynArgs {
    /// The TOML config.
    #[arg(long)]
    pub config: PathBuf,
    /// Override the config's output directory.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The dataset store (default: $IPSO_DATA_DIR/pusht/pusht_cchi_v7_replay.zarr).
    #[arg(long)]
    pub data: Option<PathBuf>,
}

/// Arguments of `ipso dynamics eval`.
#[derive(Args)]
pub struct EvalDynArgs {
    /// Model directories (repeat to compare; they must share the hold-out split).
    #[arg(long, required = true)]
    pub model: Vec<PathBuf>,
    /// The dataset store (default: $IPSO_DATA_DIR/pusht/pusht_cchi_v7_replay.zarr).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Leave out the oracle (simulator) row.
    #[arg(long)]
    pub no_oracle: bool,
    /// Also write the rows as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// A dynamics training config file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsFile {
    /// Output model directory.
    pub out: PathBuf,
    /// Training settings.
    pub train: DynamicsTrainConfig,
}

/// Read and check a dynamics config.
pub fn read_config(path: &Path) -> Result<(DynamicsFile, String)> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    let file: DynamicsFile =
        toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))?;
    file.train
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid config {}: {e}", path.display()))?;
    Ok((file, text))
}

/// Load the PushT dataset, with a clear error when it is missing.
fn load_dataset(data: Option<&Path>) -> Result<PushTDataset> {
    let store = store_path(data)?;
    if !store.is_dir() {
        bail!(
            "PushT dataset not found at {} (pass --data or set IPSO_DATA_DIR to the folder holding pusht/)",
            store.display()
        );
    }
    PushTDataset::load(&store, false)
        .with_context(|| format!("cannot load the PushT dataset {}", store.display()))
}

/// Run a dynamics subcommand.
pub fn run(c: DynamicsCommand) -> Result<()> {
    match c {
        DynamicsCommand::Train(a) => run_train(a),
        DynamicsCommand::Eval(a) => run_eval(a),
    }
}

fn run_train(a: TrainDynArgs) -> Result<()> {
    let (file, text) = read_config(&a.config)?;
    let out = a.out.unwrap_or(file.out);
    let ds = load_dataset(a.data.as_deref())?;
    let provenance = serde_json::json!({
        "config_file": a.config.display().to_string(),
        "config": text,
        "command": std::env::args().collect::<Vec<_>>().join(" "),
    });
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let (mut model, report) = train(&file.train, &ds, &PushTParams::default(), provenance)
        .map_err(|e| anyhow::anyhow!("training failed: {e}"))?;
    model.config.provenance["report"] = serde_json::to_value(&report)?;
    io::save(&model, &out)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    eprintln!(
        "model written to {} ({:.0}s of training)",
        out.display(),
        report.train_seconds
    );
    Ok(())
}

fn run_eval(a: EvalDynArgs) -> Result<()> {
    let models: Vec<(String, LearnedDynamics)> = a
        .model
        .iter()
        .map(|d| {
            io::load(d)
                .map(|m| (d.display().to_string(), m))
                .with_context(|| format!("cannot load dynamics model {}", d.display()))
        })
        .collect::<Result<_>>()?;
    let ds = load_dataset(a.data.as_deref())?;
    let split = |m: &LearnedDynamics| {
        let c = &m.config;
        holdout_split(
            ds.num_episodes(),
            c.holdout_fraction,
            c.holdout_min,
            c.holdout_seed,
        )
        .1
    };
    let held = split(&models[0].1);
    for (name, m) in &models[1..] {
        if split(m) != held {
            bail!(
                "model {name} was trained with another hold-out split than {}; compare them separately",
                models[0].0
            );
        }
    }
    eprintln!(
        "held-out episodes {held:?} of {}; open-loop with the recorded actions",
        ds.num_episodes()
    );
    let params = PushTParams::default();
    let horizons = [1, 8, 16];
    // Every window starts with the longest horizon of recorded steps after it.
    let longest = horizons[horizons.len() - 1];
    let long_enough = |&i: &usize| ds.episode_range(i).is_ok_and(|r| r.len() > longest);
    if !held.iter().any(long_enough) {
        bail!(
            "no held-out episode of {held:?} has more than {longest} steps, so no {longest}-step window can be scored"
        );
    }
    let mut rows: Vec<ErrorRow> = Vec::new();
    for (name, m) in &models {
        rows.push(open_loop_errors(name, m, &ds, &held, &horizons, &params));
    }
    if !a.no_oracle {
        let oracle = OracleDynamics::default();
        rows.push(open_loop_errors(
            "oracle (simulator)",
            &oracle,
            &ds,
            &held,
            &horizons,
            &params,
        ));
    }
    rows.push(open_loop_errors(
        "no motion",
        &NoMotion,
        &ds,
        &held,
        &horizons,
        &params,
    ));
    print!("{}", markdown(&rows));
    if let Some(p) = a.json {
        ipso_envs::atomic::write(&p, serde_json::to_string_pretty(&rows)?)?;
    }
    Ok(())
}
