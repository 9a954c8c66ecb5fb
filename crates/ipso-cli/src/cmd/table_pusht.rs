//! `ipso table pusht`: the PushT row of Table 1 — Policy, Planner, IPSO (keypoint model), PHR,
//! Guided, Policy without obstacle — plus the model-error rows (IPSO and PHR with the weak
//! keypoint model), the simulator-oracle row, and the extension columns IPSO+ (the presets
//! `pusht_ipso_plus` and `pusht_ipso_plus16`: policy-sample variants, the goal term, the finish
//! pick; all three models, and the model trained also on IPSO's own trials with the shipped one
//! as a second checker), on the same seeded trials, as markdown and JSON with the reference
//! paper's numbers beside ours. Each column resumes independently.

use super::eval_pusht::{EvalPushTArgs, check, evaluate};
use super::methods::{MethodArgs, Task};
use super::run_dir::{markdown_table, write_table};
use super::shard::{Shard, merge_column};
use anyhow::{Context, Result};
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
    #[arg(long, default_value_t = 60, value_parser = super::at_least_one)]
    pub trials: usize,
    /// Run seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Trials run at the same time.
    #[arg(long, default_value_t = 2, value_parser = super::jobs_count)]
    pub jobs: usize,
    /// Output directory (per-column results, table.md, table.json, timing.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write GIFs of the first trials of every column under DIR/COLUMN/.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Run only the trials with index ≡ K (mod N) of every column, e.g. `0/4`, into `--out`
    /// (one job of a job array; `--merge` joins the shards).
    #[arg(long, value_name = "K/N", value_parser = super::shard::parse_shard, conflicts_with = "merge")]
    pub shard: Option<Shard>,
    /// Join the shard runs in these directories (each a `--shard K/N` run's `--out`, every K
    /// once) into `--out`, then write the table from them.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    pub merge: Vec<PathBuf>,
    /// Method settings.
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// A column of the table.
struct Column {
    /// Header.
    name: &'static str,
    /// `--method`.
    method: &'static str,
    /// Planning model (`--model`).
    model: &'static str,
    /// Extra models checking the constraint (`--check-models`).
    check_models: &'static [&'static str],
    /// `--obstacles`.
    obstacles: &'static str,
    /// The reference paper's successes out of 60.
    paper: Option<usize>,
    /// The preset the column lays over the table's settings (an extension), if any.
    extras: Extras,
}

/// The extension preset a column lays over the table's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extras {
    /// None: the paper's method.
    None,
    /// `pusht_ipso_plus`: the policy-sample variants, the goal term, the finish pick of the
    /// policy's draws and the swept agent check.
    Plus,
    /// `pusht_ipso_plus16`: [`Extras::Plus`] with 16 policy draws per replan instead of 8.
    Plus16,
}

impl Extras {
    /// The preset's name.
    fn preset(self) -> Option<&'static str> {
        match self {
            Extras::None => None,
            Extras::Plus => Some("pusht_ipso_plus"),
            Extras::Plus16 => Some("pusht_ipso_plus16"),
        }
    }
}

/// A column with an obstacle sampled by the protocol, with the given planning model.
const fn with_obstacle(
    name: &'static str,
    method: &'static str,
    model: &'static str,
    paper: Option<usize>,
    extras: Extras,
) -> Column {
    Column {
        name,
        method,
        model,
        check_models: &[],
        obstacles: "sampled",
        paper,
        extras,
    }
}

/// The table's columns, left to right.
const COLUMNS: [Column; 14] = [
    with_obstacle("Policy", "policy", "full", Some(13), Extras::None),
    with_obstacle("Planner", "planner", "full", Some(0), Extras::None),
    with_obstacle(
        "IPSO (keypoint model)",
        "ipso",
        "full",
        Some(37),
        Extras::None,
    ),
    with_obstacle("PHR", "phr", "full", Some(18), Extras::None),
    with_obstacle("Guided", "guided", "full", Some(8), Extras::None),
    Column {
        name: "Policy, no obstacle",
        method: "policy",
        model: "full",
        check_models: &[],
        obstacles: "none",
        paper: Some(44),
        extras: Extras::None,
    },
    with_obstacle("IPSO (weak model)", "ipso", "weak", Some(21), Extras::None),
    with_obstacle("PHR (weak model)", "phr", "weak", Some(10), Extras::None),
    with_obstacle(
        "IPSO (simulator oracle)",
        "ipso",
        "oracle",
        None,
        Extras::None,
    ),
    with_obstacle("IPSO+ (keypoint model)", "ipso", "full", None, Extras::Plus),
    with_obstacle("IPSO+ (weak model)", "ipso", "weak", None, Extras::Plus),
    with_obstacle(
        "IPSO+ (simulator oracle)",
        "ipso",
        "oracle",
        None,
        Extras::Plus,
    ),
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO+ (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Plus,
        )
    },
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO+, 16 draws (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Plus16,
        )
    },
];

/// The keypoint model trained also on IPSO's own trials (`configs/pusht_dynamics_own_data.toml`).
const OWN_DATA_MODEL: &str = "models/pusht_dynamics/own_data";

impl Column {
    /// The output directory name of the column.
    fn dir(&self) -> String {
        let extra = match self.extras {
            Extras::None => "",
            Extras::Plus => "-plus",
            Extras::Plus16 => "-plus16",
        };
        // A model directory is named by its last part, checkers after a `+`.
        let short = |m: &str| m.rsplit('/').next().unwrap_or(m).to_string();
        let models: Vec<String> = std::iter::once(self.model)
            .chain(self.check_models.iter().copied())
            .map(short)
            .collect();
        format!(
            "{}{extra}-{}-{}",
            self.method,
            models.join("+"),
            self.obstacles
        )
    }
}

/// Build the table.
pub fn run(a: TablePushTArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/pusht-s{}", a.seed)));
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let mut cells = Vec::new();
    let mut total = 0.0;
    let mut timing = serde_json::Map::new();
    let column_args = |c: &Column| {
        let name = c.dir();
        EvalPushTArgs {
            policy: a.policy.clone(),
            method: c.method.to_string(),
            model: c.model.to_string(),
            check_models: c.check_models.iter().map(|m| m.to_string()).collect(),
            trials: a.trials,
            seed: a.seed,
            env_seeds: "random".to_string(),
            obstacles: c.obstacles.to_string(),
            jobs: a.jobs,
            render: a.render.as_ref().map(|d| d.join(&name)),
            render_count: 3,
            episodes: None,
            out: Some(out.join(&name)),
            reference_unet: false,
            shard: a.shard,
            ddim_steps: None,
            sampler: None,
            noise_scale: None,
            settings: MethodArgs {
                preset: c.extras.preset(),
                ..a.settings.clone()
            },
        }
    };
    // Every column's settings and models are checked before the first column runs.
    for c in &COLUMNS {
        check(&column_args(c)).with_context(|| format!("column {}", c.name))?;
    }
    for c in &COLUMNS {
        if !a.merge.is_empty() {
            merge_column(&a.merge, &c.dir(), &out)?;
        }
    }
    for c in &COLUMNS {
        let (column, method, model, obstacles) = (c.name, c.method, c.model, c.obstacles);
        eprintln!("== {column}");
        let args = column_args(c);
        let summary = evaluate(&args)?;
        let dir = args.out.as_deref().expect("every column has its own --out");
        let t = TimingSummary::of(&read_jsonl::<TrialTiming>(&dir.join("timing.jsonl"))?);
        let extension = args.settings.resolve(Task::PushT)?.extensions();
        total += t.total_s;
        timing.insert(column.to_string(), serde_json::to_value(&t)?);
        cells.push(json!({
            "column": column,
            "method": method,
            "extension": extension,
            "model": model,
            "check_models": c.check_models,
            "obstacles": obstacles,
            "successes": summary["successes"],
            "trials": summary["trials"],
            "failures": summary["failures"],
            "mean_max_coverage": summary["mean_max_coverage"],
            "mean_max_reward": summary["mean_max_reward"],
            "paper": c.paper.map_or("-".to_string(), |p| format!("{p}/60")),
        }));
    }
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.name).collect();
    let title = match a.shard {
        None => format!("PushT (seed {})", a.seed),
        Some(s) => format!("PushT (seed {}, shard {})", a.seed, s.label()),
    };
    let md = markdown_table(&title, &header, &cells);
    write_table(&out, "pusht", a.seed, &md, &cells)?;
    timing.insert("total_s".to_string(), json!(total));
    ipso_envs::atomic::write(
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

    #[test]
    fn every_column_has_its_own_directory_and_the_plus_columns_their_preset() {
        let mut dirs: Vec<String> = COLUMNS.iter().map(Column::dir).collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), COLUMNS.len());
        assert_eq!(COLUMNS[2].dir(), "ipso-full-sampled");
        assert_eq!(COLUMNS[10].dir(), "ipso-plus-weak-sampled");
        assert_eq!(COLUMNS[12].dir(), "ipso-plus-own_data+full-sampled");
        assert_eq!(COLUMNS[13].dir(), "ipso-plus16-own_data+full-sampled");
        for c in &COLUMNS {
            let s = MethodArgs {
                preset: c.extras.preset(),
                ..Default::default()
            }
            .resolve(Task::PushT)
            .unwrap();
            // A column is an extension exactly when it names a preset, and then says so.
            assert_eq!(
                s.extensions().is_empty(),
                c.extras == Extras::None,
                "{}",
                c.name
            );
            assert_eq!(c.name.starts_with("IPSO+"), c.extras != Extras::None);
        }
    }
}
