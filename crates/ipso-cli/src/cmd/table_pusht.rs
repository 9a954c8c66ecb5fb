//! `ipso table pusht`: the PushT row of Table 1 — Policy, Planner, IPSO (keypoint model), PHR,
//! Guided, Policy without obstacle — plus the model-error rows (IPSO and PHR with the weak
//! keypoint model), the simulator-oracle row, and IPSO with the terms beyond the reference
//! method (policy-sample variants, goal terms, finish pick; all three models, and the model
//! trained also on IPSO's own trials with the shipped one as a second checker, with 8 and 16
//! policy draws per replan), on the same seeded trials, as markdown and JSON with the
//! reference paper's numbers beside ours. Each column resumes independently.

use super::eval_pusht::{EvalPushTArgs, check, evaluate};
use super::methods::MethodArgs;
use super::run_dir::{markdown_table, write_table};
use anyhow::{Context, Result};
use clap::Args;
use ipso_eval::maze::{TimingSummary, TrialTiming};
use ipso_eval::results::read_jsonl;
use ipso_steer::ipso::SamplePick;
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
    #[arg(long, default_value_t = 2, value_parser = super::at_least_one)]
    pub jobs: usize,
    /// Output directory (per-column results, table.md, table.json, timing.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write GIFs of the first trials of every column under DIR/COLUMN/.
    #[arg(long)]
    pub render: Option<PathBuf>,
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
    /// What IPSO gets beyond the table's settings ([`column_settings`]).
    extras: Extras,
}

/// What a column's IPSO adds to the table's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extras {
    /// Nothing.
    None,
    /// The terms beyond the reference method (`configs/methods/pusht_finish.toml`): the
    /// policy-sample variants, the goal distance in CEM's objective, the finish pick of the
    /// policy's draws and the swept agent check.
    Finish,
    /// [`Extras::Finish`] with 16 policy draws per replan instead of 8
    /// (`configs/methods/pusht_finish16.toml`).
    Finish16,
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
    with_obstacle(
        "IPSO + finish (keypoint model)",
        "ipso",
        "full",
        None,
        Extras::Finish,
    ),
    with_obstacle(
        "IPSO + finish (weak model)",
        "ipso",
        "weak",
        None,
        Extras::Finish,
    ),
    with_obstacle(
        "IPSO + finish (simulator oracle)",
        "ipso",
        "oracle",
        None,
        Extras::Finish,
    ),
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO + finish (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Finish,
        )
    },
    Column {
        check_models: &["full"],
        ..with_obstacle(
            "IPSO + finish, 16 draws (own-data model, full as checker)",
            "ipso",
            OWN_DATA_MODEL,
            None,
            Extras::Finish16,
        )
    },
];

/// The keypoint model trained also on IPSO's own trials (`configs/pusht_dynamics_own_data.toml`).
const OWN_DATA_MODEL: &str = "models/pusht_dynamics/own_data";

/// The settings of a column: the table's, and for a finish column also 8 random-walk copies
/// of each policy sample at 10 px per step, `w_goal = 0.005`, `sample_pick = "finish"` and the
/// swept agent check (`configs/methods/pusht_finish.toml`), and 16 policy draws for
/// [`Extras::Finish16`] (`pusht_finish16.toml`), each where the table's settings leave it
/// unset (all chosen on seeds 5 and 6).
fn column_settings(settings: &MethodArgs, extras: Extras) -> MethodArgs {
    let mut s = settings.clone();
    if extras == Extras::Finish16 {
        s.policy_samples = s.policy_samples.or(Some(16));
    }
    if extras != Extras::None {
        s.policy_variants = s.policy_variants.or(Some(8));
        s.variant_std = s.variant_std.or(Some(10.0));
        s.w_goal = s.w_goal.or(Some(0.005));
        s.sample_pick = s.sample_pick.or(Some(SamplePick::Finish));
        s.swept_agent = true;
    }
    s
}

impl Column {
    /// The output directory name of the column.
    fn dir(&self) -> String {
        let extra = match self.extras {
            Extras::None => "",
            Extras::Finish => "-finish",
            Extras::Finish16 => "-finish16",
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
            ddim_steps: None,
            sampler: None,
            noise_scale: None,
            settings: column_settings(&a.settings, c.extras),
        }
    };
    // Every column's settings and models are checked before the first column runs.
    for c in &COLUMNS {
        check(&column_args(c)).with_context(|| format!("column {}", c.name))?;
    }
    for c in &COLUMNS {
        let (column, method, model, obstacles) = (c.name, c.method, c.model, c.obstacles);
        eprintln!("== {column}");
        let args = column_args(c);
        let summary = evaluate(&args)?;
        let dir = args.out.as_deref().expect("every column has its own --out");
        let t = TimingSummary::of(&read_jsonl::<TrialTiming>(&dir.join("timing.jsonl"))?);
        total += t.total_s;
        timing.insert(column.to_string(), serde_json::to_value(&t)?);
        cells.push(json!({
            "column": column,
            "method": method,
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

    /// The settings of a shipped methods file, `configs/methods/<name>.toml`, for PushT.
    fn shipped_file(name: &str) -> crate::cmd::methods::MethodSettings {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/methods");
        MethodArgs {
            methods: Some(PathBuf::from(format!("{dir}/{name}.toml"))),
            ..Default::default()
        }
        .resolve(Task::PushT)
        .unwrap()
    }

    #[test]
    fn finish_columns_add_their_settings_unless_the_table_sets_them() {
        let plain = MethodArgs::default();
        let on = column_settings(&plain, Extras::Finish)
            .resolve(Task::PushT)
            .unwrap();
        assert_eq!((on.ipso.policy_variants, on.ipso.variant_std), (8, 10.0));
        assert_eq!(
            (on.ipso.w_goal, on.ipso.sample_pick),
            (0.005, SamplePick::Finish)
        );
        assert!(on.swept_agent);
        // The same settings as the shipped methods file, so its runs resume here.
        assert_eq!(shipped_file("pusht_finish"), on);
        let wide = column_settings(&plain, Extras::Finish16)
            .resolve(Task::PushT)
            .unwrap();
        assert_eq!(shipped_file("pusht_finish16"), wide);
        assert_eq!((on.ipso.policy_samples, wide.ipso.policy_samples), (8, 16));
        assert_eq!(
            (wide.ipso.sample_pick, wide.ipso.policy_variants),
            (SamplePick::Finish, 8)
        );
        let off = column_settings(&plain, Extras::None)
            .resolve(Task::PushT)
            .unwrap();
        assert_eq!((off.ipso.policy_variants, off.ipso.w_goal), (0, 0.0));
        assert!(!off.swept_agent);
        let given = MethodArgs {
            variant_std: Some(5.0),
            sample_pick: Some(SamplePick::Goal),
            ..Default::default()
        };
        let mixed = column_settings(&given, Extras::Finish)
            .resolve(Task::PushT)
            .unwrap();
        assert_eq!(
            (mixed.ipso.policy_variants, mixed.ipso.variant_std),
            (8, 5.0)
        );
        assert_eq!(mixed.ipso.sample_pick, SamplePick::Goal);
        // Every column writes to its own directory.
        let mut dirs: Vec<String> = COLUMNS.iter().map(Column::dir).collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), COLUMNS.len());
        assert_eq!(COLUMNS[2].dir(), "ipso-full-sampled");
        assert_eq!(COLUMNS[10].dir(), "ipso-finish-weak-sampled");
        assert_eq!(COLUMNS[12].dir(), "ipso-finish-own_data+full-sampled");
        assert_eq!(COLUMNS[13].dir(), "ipso-finish16-own_data+full-sampled");
    }
}
