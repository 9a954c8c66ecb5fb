//! `ipso table pusht`: the PushT row of Table 1 — Policy, Planner, IPSO (keypoint model), PHR,
//! Guided, Policy without obstacle — plus IPSO with the paper-literal objective (preset
//! `ipso_literal`), the model-error columns (IPSO and PHR with the weak keypoint model), the
//! simulator-oracle column, the control column "Policy + finish pick" (preset
//! `pusht_policy_finish`: the finish pick among the policy's draws, no CEM) and the extension
//! columns IPSO+ (the presets `pusht_ipso_plus` and `pusht_ipso_plus16`: policy-sample
//! variants, the goal term, the finish pick; all three models, and the model trained also on
//! IPSO's own trials with the shipped one as a second checker), on the same seeded trials,
//! pooled over `--seeds` with 95 % intervals and IPSO's paired comparison against PHR and
//! Policy, as markdown and JSON with the reference paper's numbers beside ours. Each column of
//! each seed resumes independently.

use super::eval_pusht::{EvalPushTArgs, check, evaluate};
use super::methods::{MethodArgs, Task};
use super::pooled::{
    Outcomes, Seeds, ipso_caption, markdown_rows, parse_seeds, seeds_label, table_seeds,
};
use super::shard::{Shard, merge_column};
use super::table_pusht_columns::{COLUMNS, Column};
use super::table_reports::report_timing;
use anyhow::{Context, Result};
use clap::Args;
use ipso_eval::pusht::PushTTrialRecord;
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
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    pub seed: u64,
    /// Several run seeds, pooled into one row, e.g. `0,1,2`.
    #[arg(long, value_name = "LIST", value_parser = parse_seeds)]
    pub seeds: Option<Seeds>,
    /// Trials run at the same time.
    #[arg(long, default_value_t = 2, value_parser = super::jobs_count)]
    pub jobs: usize,
    /// Output directory (per-seed, per-column results under sSEED/, table.md, table.json,
    /// timing.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write GIFs of the first trials of every column under DIR/sSEED/COLUMN/.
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

/// The columns IPSO (keypoint model) is compared with on the same trials (McNemar).
const PAIRED_WITH: [&str; 2] = ["PHR", "Policy"];

/// Build the table.
pub fn run(a: TablePushTArgs) -> Result<()> {
    let seeds = table_seeds(a.seed, &a.seeds);
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(format!("runs/table/pusht-{}", seeds_label(&seeds))));
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let column_args = |c: &Column, seed: u64| {
        let name = c.dir(seed);
        EvalPushTArgs {
            policy: a.policy.clone(),
            method: c.method.to_string(),
            model: c.model.to_string(),
            check_models: c.check_models.iter().map(|m| m.to_string()).collect(),
            trials: a.trials,
            seed,
            env_seeds: "random".to_string(),
            obstacles: c.obstacles.to_string(),
            obstacle_radius: None,
            jobs: a.jobs,
            render: a.render.as_ref().map(|d| d.join(&name)),
            render_count: 3,
            episodes: None,
            out: Some(out.join(&name)),
            reference_unet: false,
            realtime: false,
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
        check(&column_args(c, seeds[0])).with_context(|| format!("column {}", c.name))?;
    }
    if !a.merge.is_empty() {
        for &seed in &seeds {
            for c in &COLUMNS {
                merge_column(&a.merge, &c.dir(seed), &out)?;
            }
        }
    }
    let mut pooled = Vec::new();
    let mut extensions = Vec::new();
    let mut cells = Vec::new();
    for c in &COLUMNS {
        let mut outcomes = Outcomes::default();
        let (mut coverage, mut reward) = (0.0, 0.0);
        for &seed in &seeds {
            eprintln!("== {} (seed {seed})", c.name);
            let args = column_args(c, seed);
            let summary = evaluate(&args)?;
            let dir = args.out.as_deref().expect("every column has its own --out");
            outcomes.add_results(seed, dir, a.trials, |r: &PushTTrialRecord| {
                (r.success, None)
            })?;
            let n = summary["trials"].as_f64().unwrap_or(0.0);
            coverage += summary["mean_max_coverage"].as_f64().unwrap_or(0.0) * n;
            reward += summary["mean_max_reward"].as_f64().unwrap_or(0.0) * n;
        }
        let extension = MethodArgs {
            preset: c.extras.preset(),
            ..a.settings.clone()
        }
        .resolve(Task::PushT)?
        .extensions();
        let n = outcomes.count().trials.max(1) as f64;
        let mut cell = outcomes.cell();
        for (k, v) in [
            ("column", json!(c.name)),
            ("method", json!(c.method)),
            ("preset", json!(c.extras.preset())),
            ("extension", json!(extension)),
            ("model", json!(c.model)),
            ("check_models", json!(c.check_models)),
            ("obstacles", json!(c.obstacles)),
            ("mean_max_coverage", json!(coverage / n)),
            ("mean_max_reward", json!(reward / n)),
            (
                "paper",
                json!(c.paper.map_or("-".to_string(), |p| format!("{p}/60"))),
            ),
        ] {
            cell[k] = v;
        }
        cells.push(cell);
        if !extension.is_empty() {
            extensions.push((c.name, extension));
        }
        pooled.push(outcomes);
    }
    let position = |name: &str| {
        COLUMNS
            .iter()
            .position(|c| c.name == name)
            .expect("a column")
    };
    let ipso = &pooled[position("IPSO (keypoint model)")];
    let mut notes = vec![ipso_caption(
        &a.settings.resolve(Task::PushT)?,
        Some(
            &MethodArgs {
                preset: Some("ipso_literal"),
                ..a.settings.clone()
            }
            .resolve(Task::PushT)?,
        ),
    )];
    let o = ipso_envs::pusht::ObstacleSampler::default();
    notes.push(format!(
        "Obstacle: a disc of radius {} px, its centre within {} px of both the block's start and \
         the goal's centres of gravity, clear of the agent, block and goal T by {} px \
         (docs/protocol.md).",
        o.radius, o.max_distance, o.clearance
    ));
    let mut paired = Vec::new();
    for other in PAIRED_WITH {
        let mut v = ipso.paired(&pooled[position(other)]);
        v["a"] = json!("IPSO (keypoint model)");
        v["b"] = json!(other);
        notes.push(format!(
            "IPSO vs {other} on the same {} trials: {} won by IPSO only, {} by {other} only; \
             exact McNemar p = {:.3}.",
            v["trials"],
            v["only_a"],
            v["only_b"],
            v["p_value"].as_f64().unwrap_or(1.0)
        ));
        paired.push(v);
    }
    let header: Vec<&str> = COLUMNS.iter().map(|c| c.name).collect();
    let shard = a
        .shard
        .map_or(String::new(), |s| format!(", shard {}", s.label()));
    let seed_list: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let title = format!(
        "PushT, {} trials × seeds {}{shard}",
        a.trials,
        seed_list.join(",")
    );
    let rows = vec![
        (
            "ours".to_string(),
            pooled.iter().map(|o| o.count().label()).collect(),
        ),
        (
            "paper (one run of 60)".to_string(),
            COLUMNS
                .iter()
                .map(|c| c.paper.map_or("-".to_string(), |p| format!("{p}/60")))
                .collect(),
        ),
    ];
    let md = markdown_rows(&title, &header, &extensions, &rows, &notes);
    let table = json!({
        "task": "pusht",
        "seeds": seeds,
        "trials_per_seed": a.trials,
        "rows": cells,
        "paired": paired,
        "caption": notes,
    });
    super::run_dir::write_table(&out, &md, &table)?;
    let timed: Vec<(String, Vec<PathBuf>)> = COLUMNS
        .iter()
        .map(|c| {
            let dirs = seeds.iter().map(|&s| out.join(c.dir(s))).collect();
            (c.name.to_string(), dirs)
        })
        .collect();
    report_timing(&out, &timed)
}
