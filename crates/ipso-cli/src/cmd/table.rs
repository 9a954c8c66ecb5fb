//! `ipso table maze`: the maze row of Table 1 — every method on the same seeded trials with the
//! obstacle on the policy's path, plus the policy without obstacle — as markdown and JSON, the
//! reference paper's row beside it, and two extra columns: IPSO with the proposals and the plan
//! pulled towards the policy (the `project_level` options), and IPSO with policy samples asked
//! for other goals among its proposals (`redirected_samples`). Each column resumes
//! independently.

use super::eval_maze::{EvalMazeArgs, evaluate};
use super::methods::MethodArgs;
use super::run_dir::{markdown_table, write_table};
use anyhow::{Context, Result};
use clap::Args;
use ipso_envs::maze::{MazeLayout, save_image_png};
use ipso_eval::maze::{Panel, TimingSummary, TrialPath, TrialRecord, TrialTiming, figure1};
use ipso_eval::results::read_jsonl;
use serde_json::json;
use std::path::Path;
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
    /// Write per-trial pictures under DIR/<method>-<obstacles>/ and Figure-1-style
    /// pictures (policy | planner | IPSO, left to right) under DIR/figure1/.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Obstacle placement of the obstacle columns: `policy-path` (a cell drawn from the
    /// policy's predicted path) or `policy-path-nearest` (its first cell a few steps ahead).
    #[arg(long, default_value = "policy-path")]
    pub obstacles: String,
    /// Method settings.
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// (column, method, with the obstacle, the paper's successes out of 33).
const ROWS: [(&str, &str, bool, Option<usize>); 8] = [
    ("Policy", "policy", true, Some(17)),
    ("Planner", "planner", true, Some(1)),
    ("IPSO", "ipso", true, Some(25)),
    ("PHR", "phr", true, Some(20)),
    ("Guided", "guided", true, Some(19)),
    ("Policy, no obstacle", "policy", false, Some(33)),
    (PROJECTED, "ipso", true, None),
    (REDIRECTED, "ipso", true, None),
];

/// The extra column: IPSO with proposals and plan pulled towards the policy
/// (`configs/methods/maze_projected.toml`; levels chosen on seed 7).
const PROJECTED: &str = "IPSO + projection";

/// The other extra column: IPSO with 32 policy samples asked for goals around the agent among
/// its proposals (`configs/methods/maze_redirected.toml`; chosen on seed 7).
const REDIRECTED: &str = "IPSO + redirected samples";

/// The method settings of a column: the table's, plus the projection levels for
/// [`PROJECTED`] and the redirected samples for [`REDIRECTED`] (where the table's settings
/// leave them unset).
fn column_settings(column: &str, settings: &MethodArgs) -> MethodArgs {
    let mut s = settings.clone();
    if column == PROJECTED {
        s.project_level = s.project_level.or(Some(0.4));
        s.project_plan_level = s.project_plan_level.or(Some(0.1));
    }
    if column == REDIRECTED {
        s.redirected_samples = s.redirected_samples.or(Some(32));
    }
    s
}

/// The output directory name of a column.
fn column_dir(column: &str, method: &str, obstacles: &str) -> String {
    match column {
        PROJECTED => format!("{method}-projected-{obstacles}"),
        REDIRECTED => format!("{method}-redirected-{obstacles}"),
        _ => format!("{method}-{obstacles}"),
    }
}

/// The `--obstacles` value of a column.
fn column_obstacles(with_obstacle: bool, placement: &str) -> &str {
    if with_obstacle { placement } else { "none" }
}

/// Build the table.
pub fn run(a: TableMazeArgs) -> Result<()> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/maze-{}-s{}", a.layout, a.seed)));
    if !a.obstacles.starts_with("policy-path") {
        anyhow::bail!(
            "--obstacles `{}` is not a placement (use `policy-path` or `policy-path-nearest`)",
            a.obstacles
        );
    }
    let mut cells = Vec::new();
    for (column, method, with_obstacle, paper) in ROWS {
        let obstacles = column_obstacles(with_obstacle, &a.obstacles);
        let dir = column_dir(column, method, obstacles);
        eprintln!("== {column}");
        let summary = evaluate(&EvalMazeArgs {
            policy: a.policy.clone(),
            method: method.to_string(),
            trials: a.trials,
            seed: a.seed,
            layout: a.layout.clone(),
            obstacles: obstacles.to_string(),
            render: a.render.as_ref().map(|d| d.join(&dir)),
            out: Some(out.join(&dir)),
            reference_unet: false,
            settings: column_settings(column, &a.settings),
        })?;
        cells.push(json!({
            "column": column,
            "method": method,
            "obstacles": obstacles,
            "successes": summary["successes"],
            "trials": summary["trials"],
            "failures": summary["failures"],
            "paper": paper.map_or("-".to_string(), |p| format!("{p}/33")),
        }));
    }
    let header: Vec<&str> = ROWS.iter().map(|r| r.0).collect();
    let md = markdown_table(&format!("maze (seed {})", a.seed), &header, &cells);
    write_table(&out, "maze", a.seed, &md, &cells)?;
    report_timing(&out, &a.obstacles)?;
    if let Some(dir) = &a.render {
        let layout = MazeLayout::named_or_file(&a.layout)?;
        let n = write_figure1(&layout, &out, &a.obstacles, &dir.join("figure1"))?;
        eprintln!(
            "{n} Figure-1 pictures (policy | planner | IPSO) in {}",
            dir.join("figure1").display()
        );
    }
    Ok(())
}

/// Print the wall times of every column and write them to `timing.json` (apart from the
/// table, which is identical for a seed).
fn report_timing(out: &Path, placement: &str) -> Result<()> {
    let mut all = serde_json::Map::new();
    let mut total = 0.0;
    for (column, method, with_obstacle, _) in ROWS {
        let obstacles = column_obstacles(with_obstacle, placement);
        let lines: Vec<TrialTiming> = read_jsonl(
            &out.join(column_dir(column, method, obstacles))
                .join("timing.jsonl"),
        )?;
        let t = TimingSummary::of(&lines);
        total += t.total_s;
        eprintln!(
            "{column:>20}: {:7.1} s of trials, median trial {:.2} s, median planner call {}",
            t.total_s,
            t.median_trial_s.unwrap_or(0.0),
            t.median_planned_call_s.map_or("-".to_string(), |s| format!(
                "{s:.3} s ({} calls)",
                t.planned_calls
            ))
        );
        all.insert(column.to_string(), serde_json::to_value(&t)?);
    }
    eprintln!("{:>20}: {total:7.1} s", "whole table");
    all.insert("total_s".to_string(), json!(total));
    std::fs::write(out.join("timing.json"), serde_json::to_string_pretty(&all)?)?;
    Ok(())
}

/// Draw policy | planner | IPSO for every trial all three finished; returns how many.
fn write_figure1(layout: &MazeLayout, out: &Path, placement: &str, dir: &Path) -> Result<usize> {
    let load = |method: &str| -> Result<(Vec<TrialRecord>, Vec<TrialPath>)> {
        let d = out.join(format!("{method}-{placement}"));
        Ok((
            read_jsonl(&d.join("results.jsonl"))?,
            read_jsonl(&d.join("paths.jsonl"))?,
        ))
    };
    let runs = [load("policy")?, load("planner")?, load("ipso")?];
    let mut written = 0;
    for first in &runs[0].0 {
        let mut panels = Vec::new();
        for (records, paths) in &runs {
            let rec = records.iter().find(|r| r.trial == first.trial);
            let path = paths.iter().find(|p| p.trial == first.trial);
            if let (Some(rec), Some(path)) = (rec, path) {
                panels.push(Panel {
                    path: &path.path,
                    success: rec.success,
                });
            }
        }
        if panels.len() < runs.len() {
            continue;
        }
        let img = figure1(layout, &first.obstacles, first.start, first.goal, &panels)?;
        let file = dir.join(format!("trial_{:03}.png", first.trial));
        save_image_png(&img, &file).with_context(|| format!("cannot write {}", file.display()))?;
        written += 1;
    }
    Ok(written)
}
