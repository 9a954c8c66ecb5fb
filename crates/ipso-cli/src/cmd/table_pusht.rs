//! `ipso table pusht`: the PushT row of Table 1 — Policy, Planner, IPSO (keypoint model), PHR,
//! Guided, Policy without obstacle — plus the model-error rows (IPSO and PHR with the weak
//! keypoint model), the simulator-oracle row and IPSO with the policy-sample variants (both
//! models), on the same seeded trials, as markdown and JSON with the reference paper's numbers
//! beside ours. Each column resumes independently.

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

/// A column: (name, method, planning model, obstacles, the paper's successes out of 60,
/// whether IPSO gets the policy-sample variants).
type Column = (
    &'static str,
    &'static str,
    &'static str,
    &'static str,
    Option<usize>,
    bool,
);

/// The table's columns, left to right.
const COLUMNS: [Column; 11] = [
    ("Policy", "policy", "full", "sampled", Some(13), false),
    ("Planner", "planner", "full", "sampled", Some(0), false),
    (
        "IPSO (keypoint model)",
        "ipso",
        "full",
        "sampled",
        Some(37),
        false,
    ),
    ("PHR", "phr", "full", "sampled", Some(18), false),
    ("Guided", "guided", "full", "sampled", Some(8), false),
    (
        "Policy, no obstacle",
        "policy",
        "full",
        "none",
        Some(44),
        false,
    ),
    (
        "IPSO (weak model)",
        "ipso",
        "weak",
        "sampled",
        Some(21),
        false,
    ),
    (
        "PHR (weak model)",
        "phr",
        "weak",
        "sampled",
        Some(10),
        false,
    ),
    (
        "IPSO (simulator oracle)",
        "ipso",
        "oracle",
        "sampled",
        None,
        false,
    ),
    (
        "IPSO + variants (keypoint model)",
        "ipso",
        "full",
        "sampled",
        None,
        true,
    ),
    (
        "IPSO + variants (weak model)",
        "ipso",
        "weak",
        "sampled",
        None,
        true,
    ),
];

/// The settings of a column: the table's, and for a variants column also 8 random-walk copies
/// of each policy sample at 10 px per step, where the table's settings leave those unset
/// (`configs/methods/pusht_variants_wide.toml`; chosen on seeds 5 and 6).
fn column_settings(settings: &MethodArgs, variants: bool) -> MethodArgs {
    let mut s = settings.clone();
    if variants {
        s.policy_variants = s.policy_variants.or(Some(8));
        s.variant_std = s.variant_std.or(Some(10.0));
    }
    s
}

/// The output directory name of a column.
fn column_dir(method: &str, model: &str, obstacles: &str, variants: bool) -> String {
    let extra = if variants { "-variants" } else { "" };
    format!("{method}{extra}-{model}-{obstacles}")
}

/// Build the table.
pub fn run(a: TablePushTArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/pusht-s{}", a.seed)));
    let mut cells = Vec::new();
    let mut total = 0.0;
    let mut timing = serde_json::Map::new();
    for (column, method, model, obstacles, paper, variants) in COLUMNS {
        eprintln!("== {column}");
        let name = column_dir(method, model, obstacles, variants);
        let dir = out.join(&name);
        let summary = evaluate(&EvalPushTArgs {
            policy: a.policy.clone(),
            method: method.to_string(),
            model: model.to_string(),
            trials: a.trials,
            seed: a.seed,
            env_seeds: "random".to_string(),
            obstacles: obstacles.to_string(),
            jobs: a.jobs,
            render: a.render.as_ref().map(|d| d.join(&name)),
            render_count: 3,
            out: Some(dir.clone()),
            reference_unet: false,
            ddim_steps: None,
            sampler: None,
            settings: column_settings(&a.settings, variants),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cmd::methods::Task;

    #[test]
    fn variant_columns_add_the_wide_variants_unless_the_table_sets_them() {
        let plain = MethodArgs::default();
        let on = column_settings(&plain, true).resolve(Task::PushT).unwrap();
        assert_eq!((on.ipso.policy_variants, on.ipso.variant_std), (8, 10.0));
        // The same settings as the shipped methods file, so its runs resume here.
        let file = MethodArgs {
            methods: Some(
                concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/../../configs/methods/pusht_variants_wide.toml"
                )
                .into(),
            ),
            ..Default::default()
        };
        assert_eq!(file.resolve(Task::PushT).unwrap(), on);
        let off = column_settings(&plain, false).resolve(Task::PushT).unwrap();
        assert_eq!(off.ipso.policy_variants, 0);
        let given = MethodArgs {
            variant_std: Some(5.0),
            ..Default::default()
        };
        let mixed = column_settings(&given, true).resolve(Task::PushT).unwrap();
        assert_eq!(
            (mixed.ipso.policy_variants, mixed.ipso.variant_std),
            (8, 5.0)
        );
        // Every column writes to its own directory.
        let mut dirs: Vec<String> = COLUMNS
            .iter()
            .map(|c| column_dir(c.1, c.2, c.3, c.5))
            .collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), COLUMNS.len());
        assert_eq!(
            column_dir("ipso", "full", "sampled", false),
            "ipso-full-sampled"
        );
    }
}
