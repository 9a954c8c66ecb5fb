//! `ipso table maze`: the maze row of Table 1 — every method on the same seeded trials with the
//! obstacle on the policy's path, plus the policy without obstacle — as markdown and JSON, the
//! reference paper's row beside it, and one extension column, IPSO+ (the preset
//! `maze_ipso_plus`: redirected draws, committed detours, 2-step replans), marked as such.
//! Each column resumes independently.

use super::eval_maze::{EvalMazeArgs, check, evaluate};
use super::methods::{MethodArgs, Task};
use super::run_dir::{markdown_table, spec_label, write_table};
use super::shard::{Shard, merge_column};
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
    #[arg(long, default_value_t = 33, value_parser = super::at_least_one)]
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
    /// Write per-trial pictures under DIR/METHOD-OBSTACLES/ and Figure-1-style
    /// pictures (policy | planner | IPSO, left to right) under DIR/figure1/.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Obstacle placement of the obstacle columns: `policy-path` (a cell drawn from the
    /// policy's predicted path) or `policy-path-nearest` (its first cell a few steps ahead).
    #[arg(long, default_value = "policy-path")]
    pub obstacles: String,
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

/// One column of the maze table.
struct Column {
    /// Heading.
    name: &'static str,
    /// Method (`--method`).
    method: &'static str,
    /// Whether the trials get the run-time obstacle.
    with_obstacle: bool,
    /// The reference paper's successes out of 33.
    paper: Option<usize>,
    /// The preset the column lays over the table's settings (an extension), if any.
    preset: Option<&'static str>,
}

/// A column of the paper's row (no extension).
const fn paper_column(
    name: &'static str,
    method: &'static str,
    with_obstacle: bool,
    paper: usize,
) -> Column {
    Column {
        name,
        method,
        with_obstacle,
        paper: Some(paper),
        preset: None,
    }
}

/// The table's columns, left to right.
const ROWS: [Column; 7] = [
    paper_column("Policy", "policy", true, 17),
    paper_column("Planner", "planner", true, 1),
    paper_column("IPSO", "ipso", true, 25),
    paper_column("PHR", "phr", true, 20),
    paper_column("Guided", "guided", true, 19),
    paper_column("Policy, no obstacle", "policy", false, 33),
    Column {
        name: "IPSO+",
        method: "ipso",
        with_obstacle: true,
        paper: None,
        preset: Some("maze_ipso_plus"),
    },
];

impl Column {
    /// The `--obstacles` value of this column under the table's placement.
    fn obstacles<'a>(&self, placement: &'a str) -> &'a str {
        if self.with_obstacle {
            placement
        } else {
            "none"
        }
    }

    /// The output directory name of this column under the table's placement.
    fn dir(&self, placement: &str) -> String {
        let obstacles = self.obstacles(placement);
        match self.preset {
            None => format!("{}-{obstacles}", self.method),
            Some(preset) => format!("{preset}-{obstacles}"),
        }
    }
}

/// Build the table.
pub fn run(a: TableMazeArgs) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/table/maze-{}-s{}",
            spec_label(&a.layout),
            a.seed
        ))
    });
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    if !a.obstacles.starts_with("policy-path") {
        anyhow::bail!(
            "--obstacles `{}` is not a placement (use `policy-path` or `policy-path-nearest`)",
            a.obstacles
        );
    }
    let column_args = |column: &Column| {
        let dir = column.dir(&a.obstacles);
        EvalMazeArgs {
            policy: a.policy.clone(),
            method: column.method.to_string(),
            trials: a.trials,
            seed: a.seed,
            layout: a.layout.clone(),
            obstacles: column.obstacles(&a.obstacles).to_string(),
            render: a.render.as_ref().map(|d| d.join(&dir)),
            out: Some(out.join(&dir)),
            reference_unet: false,
            shard: a.shard,
            settings: MethodArgs {
                preset: column.preset,
                ..a.settings.clone()
            },
        }
    };
    // Every column's settings are checked before the first column runs.
    for column in &ROWS {
        check(&column_args(column)).with_context(|| format!("column {}", column.name))?;
    }
    for column in &ROWS {
        if !a.merge.is_empty() {
            merge_column(&a.merge, &column.dir(&a.obstacles), &out)?;
        }
    }
    let mut cells = Vec::new();
    for column in &ROWS {
        eprintln!("== {}", column.name);
        let args = column_args(column);
        let summary = evaluate(&args)?;
        let extension = args.settings.resolve(Task::Maze)?.extensions();
        cells.push(json!({
            "column": column.name,
            "method": column.method,
            "extension": extension,
            "obstacles": args.obstacles,
            "successes": summary["successes"],
            "trials": summary["trials"],
            "failures": summary["failures"],
            "paper": column.paper.map_or("-".to_string(), |p| format!("{p}/33")),
        }));
    }
    let header: Vec<&str> = ROWS.iter().map(|c| c.name).collect();
    let title = match a.shard {
        None => format!("maze (seed {})", a.seed),
        Some(s) => format!("maze (seed {}, shard {})", a.seed, s.label()),
    };
    let md = markdown_table(&title, &header, &cells);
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
    let width = ROWS
        .iter()
        .map(|c| c.name.chars().count())
        .max()
        .unwrap_or(0);
    for column in &ROWS {
        let lines: Vec<TrialTiming> =
            read_jsonl(&out.join(column.dir(placement)).join("timing.jsonl"))?;
        let t = TimingSummary::of(&lines);
        total += t.total_s;
        eprintln!(
            "{:>width$}: {:7.1} s of trials, median trial {:.2} s, median planner call {}",
            column.name,
            t.total_s,
            t.median_trial_s.unwrap_or(0.0),
            t.median_planned_call_s.map_or("-".to_string(), |s| format!(
                "{s:.3} s ({} calls)",
                t.planned_calls
            ))
        );
        all.insert(column.name.to_string(), serde_json::to_value(&t)?);
    }
    eprintln!("{:>width$}: {total:7.1} s", "whole table");
    all.insert("total_s".to_string(), json!(total));
    ipso_envs::atomic::write(out.join("timing.json"), serde_json::to_string_pretty(&all)?)?;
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
