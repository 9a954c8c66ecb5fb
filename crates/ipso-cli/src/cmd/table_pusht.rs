//! `ipso table pusht`: the PushT row of Table 1 — Policy, Planner, IPSO (keypoint model), PHR,
//! Guided, Policy without obstacle — plus the model-error rows (IPSO and PHR with the weak
//! keypoint model) and the simulator-oracle row, on the same seeded trials, as markdown and
//! JSON with the reference paper's numbers beside ours. Each column resumes independently.

use super::eval_pusht::{EvalPushTArgs, evaluate};
use super::methods::MethodArgs;
use super::run_dir::{markdown_table, write_table};
use anyhow::Result;
use clap::Args;
use ipso_eval::maze::{TimingSummary, TrialTiming};
use ipso_eval::results::read_jsonl;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ipso table pusht`.
#[derive(Args, Debug)]
pub struct TablePushTArgs {
    /// Policy directory.
    #[arg(long, default_value = "models/pusht")]
    pub policy: PathBuf,
    /// Trials per column.
    #[arg(long, default_value_t = 60)]
    pub trials: usize,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trials run at the same time.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Output directory (per-column results, table.md, table.json, timing.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write GIFs of the first trials of every column under DIR/<column>/.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Method settings.
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// (column, method, planning model, obstacles, the paper's successes out of 60).
const COLUMNS: [(&str, &str, &str, &str, Option<usize>); 9] = [
    ("Policy", "policy", "full", "sampled", Some(13)),
    ("Planner", "planner", "full", "sampled", Some(0)),
    ("IPSO (keypoint model)", "ipso", "full", "sampled", Some(37)),
    ("PHR", "phr", "full", "sampled", Some(18)),
    ("Guided", "guided", "full", "sampled", Some(8)),
    ("Policy, no obstacle", "policy", "full", "none", Some(44)),
    ("IPSO (weak model)", "ipso", "weak", "sampled", Some(21)),
    ("PHR (weak model)", "phr", "weak", "sampled", Some(10)),
    ("IPSO (simulator oracle)", "ipso", "oracle", "sampled", None),
];

/// Build the table.
pub fn run(a: TablePushTArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/pusht-s{}", a.seed)));
    let mut cells = Vec::new();
    let mut total = 0.0;
    let mut timing = serde_json::Map::new();
    for (column, method, model, obstacles, paper) in COLUMNS {
        eprintln!("== {column}");
        let dir = out.join(format!("{method}-{model}-{obstacles}"));
        let summary = evaluate(&EvalPushTArgs {
            policy: a.policy.clone(),
            method: method.to_string(),
            model: model.to_string(),
            trials: a.trials,
            seed: a.seed,
            env_seeds: "random".to_string(),
            obstacles: obstacles.to_string(),
            jobs: a.jobs,
            render: a
                .render
                .as_ref()
                .map(|d| d.join(format!("{method}-{model}-{obstacles}"))),
            render_count: 3,
            out: Some(dir.clone()),
            reference_unet: false,
            ddim_steps: None,
            sampler: None,
            settings: a.settings.clone(),
        })?;
        let t = TimingSummary::of(&read_jsonl::<TrialTiming>(&dir.join("timing.jsonl"))?);
        total += t.total_s;
        timing.insert(column.to_string(), serde_json::to_value(&t)?);
        cells.push(json!({
            "column": column,
            "method": method,
            "model": model,
            "obstacles": obstacles,
            "successes": summary["successes"],
            "trials": summary["trials"],
            "failures": summary["failures"],
            "mean_max_coverage": summary["mean_max_coverage"],
            "paper": paper.map_or("-".to_string(), |p| format!("{p}/60")),
        }));
    }
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.0).collect();
    let md = markdown_table(&format!("PushT (seed {})", a.seed), &header, &cells);
    write_table(&out, "pusht", a.seed, &md, &cells)?;
    timing.insert("total_s".to_string(), json!(total));
    std::fs::write(
        out.join("timing.json"),
        serde_json::to_string_pretty(&timing)?,
    )?;
    eprintln!(
        "whole table: {total:.1} s of trials; timings in {}",
        out.join("timing.json").display()
    );
    Ok(())
}
