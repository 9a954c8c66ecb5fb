//! `ipso table maze`: the maze row of Table 1 — every method on the same seeded trials with the
//! obstacle on the policy's path, plus the policy without obstacle — as markdown and JSON, the
//! reference paper's row beside it. Each method's results resume independently.

use super::eval_maze::{EvalMazeArgs, evaluate};
use anyhow::Result;
use clap::Args;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ipso table maze`.
#[derive(Args, Debug)]
pub struct TableMazeArgs {
    /// Policy directory.
    #[arg(long, default_value = "models/maze")]
    pub policy: PathBuf,
    /// Trials per method.
    #[arg(long, default_value_t = 33)]
    pub trials: usize,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Layout name or file.
    #[arg(long, default_value = "large")]
    pub layout: String,
    /// Output directory (per-method results, table.md, table.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write per-trial pictures under DIR/<method>/.
    #[arg(long)]
    pub render: Option<PathBuf>,
}

/// (column, method, obstacles, the paper's successes out of 33).
const ROWS: [(&str, &str, &str, usize); 6] = [
    ("Policy", "policy", "policy-path", 17),
    ("Planner", "planner", "policy-path", 1),
    ("IPSO", "ipso", "policy-path", 25),
    ("PHR", "phr", "policy-path", 20),
    ("Guided", "guided", "policy-path", 19),
    ("Policy, no obstacle", "policy", "none", 33),
];

/// Build the table.
pub fn run(a: TableMazeArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/maze-{}-s{}", a.layout, a.seed)));
    let mut cells = Vec::new();
    for (column, method, obstacles, paper) in ROWS {
        eprintln!("== {column}");
        let summary = evaluate(&EvalMazeArgs {
            policy: a.policy.clone(),
            method: method.to_string(),
            trials: a.trials,
            seed: a.seed,
            layout: a.layout.clone(),
            obstacles: obstacles.to_string(),
            render: a
                .render
                .as_ref()
                .map(|d| d.join(format!("{method}-{obstacles}"))),
            out: Some(out.join(format!("{method}-{obstacles}"))),
        })?;
        cells.push(json!({
            "column": column,
            "method": method,
            "obstacles": obstacles,
            "successes": summary["successes"],
            "trials": summary["trials"],
            "failures": summary["failures"],
            "paper": format!("{paper}/33"),
        }));
    }
    let header: Vec<&str> = ROWS.iter().map(|r| r.0).collect();
    let ours: Vec<String> = cells
        .iter()
        .map(|c| format!("{}/{}", c["successes"], c["trials"]))
        .collect();
    let paper: Vec<String> = cells
        .iter()
        .map(|c| c["paper"].as_str().unwrap_or("").to_string())
        .collect();
    let md = format!(
        "| maze (seed {}) | {} |\n|---|{}\n| ours | {} |\n| paper | {} |\n",
        a.seed,
        header.join(" | "),
        "---|".repeat(header.len()),
        ours.join(" | "),
        paper.join(" | ")
    );
    std::fs::create_dir_all(&out)?;
    std::fs::write(out.join("table.md"), &md)?;
    std::fs::write(
        out.join("table.json"),
        serde_json::to_string_pretty(&json!({"task": "maze", "seed": a.seed, "rows": cells}))?,
    )?;
    println!("{md}");
    eprintln!("written to {}", out.join("table.md").display());
    Ok(())
}
