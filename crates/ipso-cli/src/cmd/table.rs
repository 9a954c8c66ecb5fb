//! `ipso table maze`: the maze row of Table 1 — every method on the same seeded trials under
//! each obstacle protocol (`horizon`, the paper's reading, and `policy-path`, the harder one),
//! plus the policy without obstacle — pooled over `--seeds` with 95 % intervals, the split on
//! the trials whose obstacle blocks the policy's path, and IPSO's paired comparison against
//! PHR and Policy; as markdown and JSON with the reference paper's row beside it. Besides the
//! paper's method, the paper-literal objective (preset `ipso_literal`) and one extension
//! column, IPSO+ (preset `maze_ipso_plus`: redirected draws, committed detours, 2-step
//! replans), marked as such. Each column of each seed resumes independently.

use super::eval_maze::{EvalMazeArgs, OBSTACLES, check, evaluate};
use super::methods::{MethodArgs, Task};
use super::pooled::{
    Outcomes, Seeds, ipso_caption, markdown_rows, parse_seeds, seeds_label, table_seeds,
};
use super::run_dir::spec_label;
use super::shard::{Shard, merge_column};
use super::table_reports::{report_timing, write_figure1};
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_envs::maze::MazeLayout;
use ipso_eval::maze::{TrialRecord, horizon_moves};
use ipso_eval::stats::Count;
use serde_json::json;
use std::path::PathBuf;

/// Arguments of `ipso table maze`.
#[derive(Args, Debug)]
pub struct TableMazeArgs {
    /// Policy directory.
    #[arg(long, default_value = "models/maze")]
    pub policy: PathBuf,
    /// Trials per method and seed.
    #[arg(long, default_value_t = 33, value_parser = super::at_least_one)]
    pub trials: usize,
    /// Run seed.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Several run seeds, pooled into one row per protocol, e.g. `0,1,2`.
    #[arg(long, value_name = "LIST", value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// Layout name or file.
    #[arg(long, default_value = "large")]
    pub layout: String,
    /// Output directory (per-seed, per-column results under sSEED/, table.md, table.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write per-trial pictures under DIR/sSEED/COLUMN/ and Figure-1-style pictures
    /// (policy | planner | IPSO, left to right) under DIR/figure1/sSEED-PROTOCOL/.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Obstacle protocols, one row each, comma-separated: `horizon` (a free cell within one
    /// planning horizon of the start, the paper's reading), `policy-path` (a cell of the
    /// policy's predicted path), `policy-path-nearest` (its first such cell).
    #[arg(long, default_value = "horizon,policy-path")]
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
    /// The reference paper's successes out of 33.
    paper: Option<usize>,
    /// The preset the column lays over the table's settings, if any.
    preset: Option<&'static str>,
}

/// A column of the paper's row (no preset).
const fn paper_column(name: &'static str, method: &'static str, paper: usize) -> Column {
    Column {
        name,
        method,
        paper: Some(paper),
        preset: None,
    }
}

/// The columns run under every obstacle protocol, left to right.
const OBSTACLE_COLUMNS: [Column; 7] = [
    paper_column("Policy", "policy", 17),
    paper_column("Planner", "planner", 1),
    paper_column("IPSO", "ipso", 25),
    Column {
        name: "IPSO, paper-literal",
        method: "ipso",
        paper: None,
        preset: Some("ipso_literal"),
    },
    paper_column("PHR", "phr", 20),
    paper_column("Guided", "guided", 19),
    Column {
        name: "IPSO+",
        method: "ipso",
        paper: None,
        preset: Some("maze_ipso_plus"),
    },
];

/// The last column: the policy without the new obstacle.
const NO_OBSTACLE: Column = paper_column("Policy, no obstacle", "policy", 33);

/// The columns IPSO is compared with on the same trials (McNemar).
const PAIRED_WITH: [&str; 2] = ["PHR", "Policy"];

impl Column {
    /// The output directory of this column's seed `seed` under `obstacles`.
    fn dir(&self, seed: u64, obstacles: &str) -> String {
        let name = self.preset.unwrap_or(self.method);
        format!("s{seed}/{name}-{obstacles}")
    }
}

/// The obstacle protocols of `--obstacles`, checked.
fn protocols(spec: &str) -> Result<Vec<String>> {
    let mut out: Vec<String> = Vec::new();
    for p in spec.split(',').map(str::trim) {
        if p == "none" || !OBSTACLES.contains(&p) {
            bail!(
                "--obstacles {spec}: `{p}` is not a placement (use horizon, policy-path or \
                 policy-path-nearest, comma-separated)"
            );
        }
        if out.iter().any(|q| q == p) {
            bail!("--obstacles {spec}: `{p}` is given twice");
        }
        out.push(p.to_string());
    }
    Ok(out)
}

/// Build the table.
pub fn run(a: TableMazeArgs) -> Result<()> {
    let seeds = table_seeds(a.seed, &a.seeds);
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/table/maze-{}-{}",
            spec_label(&a.layout),
            seeds_label(&seeds)
        ))
    });
    let protocols = protocols(&a.obstacles)?;
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let column_args = |column: &Column, seed: u64, obstacles: &str| {
        let dir = column.dir(seed, obstacles);
        EvalMazeArgs {
            policy: a.policy.clone(),
            method: column.method.to_string(),
            trials: a.trials,
            seed,
            layout: a.layout.clone(),
            obstacles: obstacles.to_string(),
            render: a.render.as_ref().map(|d| d.join(&dir)),
            out: Some(out.join(&dir)),
            reference_unet: false,
            realtime: false,
            shard: a.shard,
            settings: MethodArgs {
                preset: column.preset,
                ..a.settings.clone()
            },
        }
    };
    // Every run: (column, protocol or "none"), for every seed.
    let mut runs: Vec<(&Column, String)> = Vec::new();
    for p in &protocols {
        runs.extend(OBSTACLE_COLUMNS.iter().map(|c| (c, p.clone())));
    }
    runs.push((&NO_OBSTACLE, "none".to_string()));
    // Every column's settings are checked before the first column runs.
    for (column, p) in &runs {
        check(&column_args(column, seeds[0], p))
            .with_context(|| format!("column {}", column.name))?;
    }
    if !a.merge.is_empty() {
        for &seed in &seeds {
            for (column, p) in &runs {
                merge_column(&a.merge, &column.dir(seed, p), &out)?;
            }
        }
    }
    let mut pooled: Vec<Outcomes> = Vec::new();
    for (column, p) in &runs {
        let mut outcomes = Outcomes::default();
        for &seed in &seeds {
            eprintln!("== {} ({p}, seed {seed})", column.name);
            let args = column_args(column, seed, p);
            evaluate(&args)?;
            let dir = args.out.as_deref().expect("every column has its own --out");
            outcomes.add_results(seed, dir, a.trials, |r: &TrialRecord| {
                (r.success, r.blocks_policy)
            })?;
        }
        pooled.push(outcomes);
    }
    let settings = a.settings.resolve(Task::Maze)?;
    let literal = MethodArgs {
        preset: Some("ipso_literal"),
        ..a.settings.clone()
    }
    .resolve(Task::Maze)?;
    let policy = super::run_dir::load_eval_policy(&a.policy, false, 4, "maze")?;
    let moves = horizon_moves(&policy);
    let md_and_json = write_maze_table(
        &a,
        &seeds,
        &protocols,
        &runs,
        &pooled,
        moves,
        (&settings, &literal),
    );
    let (md, table) = md_and_json?;
    super::run_dir::write_table(&out, &md, &table)?;
    let timed: Vec<(String, Vec<PathBuf>)> = runs
        .iter()
        .map(|(c, p)| {
            let dirs = seeds.iter().map(|&s| out.join(c.dir(s, p))).collect();
            (format!("{} ({p})", c.name), dirs)
        })
        .collect();
    report_timing(&out, &timed)?;
    if let Some(dir) = &a.render {
        let layout = MazeLayout::named_or_file(&a.layout)?;
        for &seed in &seeds {
            for p in &protocols {
                let to = dir.join("figure1").join(format!("s{seed}-{p}"));
                let n = write_figure1(&layout, &out.join(format!("s{seed}")), p, &to)?;
                eprintln!(
                    "{n} Figure-1 pictures (policy | planner | IPSO) in {}",
                    to.display()
                );
            }
        }
    }
    Ok(())
}

/// The markdown and JSON of the table from every run's pooled outcomes (in `runs` order).
fn write_maze_table(
    a: &TableMazeArgs,
    seeds: &[u64],
    protocols: &[String],
    runs: &[(&Column, String)],
    pooled: &[Outcomes],
    moves: usize,
    (settings, literal): (
        &super::methods::MethodSettings,
        &super::methods::MethodSettings,
    ),
) -> Result<(String, serde_json::Value)> {
    let n = OBSTACLE_COLUMNS.len();
    let no_obstacle = &pooled[runs.len() - 1];
    let mut header: Vec<&str> = OBSTACLE_COLUMNS.iter().map(|c| c.name).collect();
    header.push(NO_OBSTACLE.name);
    let mut extensions = Vec::new();
    for c in &OBSTACLE_COLUMNS {
        let s = MethodArgs {
            preset: c.preset,
            ..a.settings.clone()
        }
        .resolve(Task::Maze)?;
        let e = s.extensions();
        if !e.is_empty() {
            extensions.push((c.name, e));
        }
    }
    let mut rows = Vec::new();
    let mut json_rows = Vec::new();
    let mut notes = Vec::new();
    let per_seed = seeds.len() * a.trials;
    for (k, p) in protocols.iter().enumerate() {
        let cols = &pooled[k * n..(k + 1) * n];
        let mut cells: Vec<String> = cols.iter().map(|o| o.count().label()).collect();
        cells.push(no_obstacle.count().label());
        rows.push((format!("{p}, all trials"), cells));
        let blocking: Vec<Option<Count>> = cols.iter().map(Outcomes::blocking).collect();
        if p == "horizon"
            && let Some(b) = blocking[0]
        {
            let mut cells: Vec<String> = blocking
                .iter()
                .map(|b| b.map_or("-".to_string(), |b| b.label()))
                .collect();
            cells.push("-".to_string());
            rows.push((format!("{p}, obstacle on the policy's path"), cells));
            notes.push(format!(
                "horizon: the obstacle fills a free cell within {moves} grid moves of the start \
                 along free cells (one planning horizon at the demonstrations' mean speed); it lies \
                 on the policy's predicted path in {} of {} trials.",
                b.trials, per_seed
            ));
        }
        let ipso = &cols[2];
        let mut paired = Vec::new();
        for other in PAIRED_WITH {
            let j = OBSTACLE_COLUMNS
                .iter()
                .position(|c| c.name == other)
                .expect("a column");
            let mut v = ipso.paired(&cols[j]);
            v["a"] = json!("IPSO");
            v["b"] = json!(other);
            notes.push(format!(
                "{p}: IPSO vs {other} on the same {} trials: {} won by IPSO only, {} by {other} \
                 only; exact McNemar p = {:.3}.",
                v["trials"],
                v["only_a"],
                v["only_b"],
                v["p_value"].as_f64().unwrap_or(1.0)
            ));
            paired.push(v);
        }
        let json_cells: Vec<serde_json::Value> = OBSTACLE_COLUMNS
            .iter()
            .zip(cols)
            .map(|(c, o)| column_json(c, o, &extensions))
            .collect();
        json_rows.push(json!({
            "obstacles": p,
            "horizon_moves": (p == "horizon").then_some(moves),
            "cells": json_cells,
            "paired": paired,
        }));
    }
    let mut paper: Vec<String> = OBSTACLE_COLUMNS
        .iter()
        .map(|c| c.paper.map_or("-".to_string(), |p| format!("{p}/33")))
        .collect();
    paper.push("33/33".to_string());
    rows.push(("paper (one run of 33)".to_string(), paper));
    notes.insert(0, ipso_caption(settings, Some(literal)));
    let shard = a
        .shard
        .map_or(String::new(), |s| format!(", shard {}", s.label()));
    let title = format!(
        "maze, {} trials × seeds {}{shard}",
        a.trials,
        seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(",")
    );
    let md = markdown_rows(&title, &header, &extensions, &rows, &notes);
    let table = json!({
        "task": "maze",
        "seeds": seeds,
        "trials_per_seed": a.trials,
        "rows": json_rows,
        "no_obstacle": column_json(&NO_OBSTACLE, no_obstacle, &extensions),
        "caption": notes,
    });
    Ok((md, table))
}

/// One cell of table.json.
fn column_json(c: &Column, o: &Outcomes, extensions: &[(&str, Vec<&str>)]) -> serde_json::Value {
    let mut v = o.cell();
    v["column"] = json!(c.name);
    v["method"] = json!(c.method);
    v["preset"] = json!(c.preset);
    v["extension"] = json!(
        extensions
            .iter()
            .find(|(n, _)| *n == c.name)
            .map_or(Vec::new(), |(_, e)| e.clone())
    );
    v["paper"] = json!(c.paper.map_or("-".to_string(), |p| format!("{p}/33")));
    v
}
