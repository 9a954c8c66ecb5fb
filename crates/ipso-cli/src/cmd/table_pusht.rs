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
use anyhow::{Context, Result};
use clap::Args;
use ipso_eval::maze::{TimingSummary, TrialTiming};
use ipso_eval::pusht::PushTTrialRecord;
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

/// The preset a column lays over the table's settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extras {
    /// None: the paper's method.
    None,
    /// `ipso_literal`: the paper's method with its objective taken literally (C_π + G).
    Literal,
    /// `pusht_policy_finish`: the finish pick among the policy's draws, CEM never runs (the
    /// control column, an extension).
    Finish,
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
            Extras::Literal => Some("ipso_literal"),
            Extras::Finish => Some("pusht_policy_finish"),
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
const COLUMNS: [Column; 16] = [
    with_obstacle("Policy", "policy", "full", Some(13), Extras::None),
    with_obstacle("Planner", "planner", "full", Some(0), Extras::None),
    with_obstacle(
        "IPSO (keypoint model)",
        "ipso",
        "full",
        Some(37),
        Extras::None,
    ),
    with_obstacle(
        "IPSO, paper-literal (keypoint model)",
        "ipso",
        "full",
        None,
        Extras::Literal,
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
    with_obstacle("Policy + finish pick", "ipso", "full", None, Extras::Finish),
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
    /// The output directory of the column's seed `seed`.
    fn dir(&self, seed: u64) -> String {
        let extra = match self.extras {
            Extras::None => "",
            Extras::Literal => "-literal",
            Extras::Finish => "-finish",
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
            "s{seed}/{}{extra}-{}-{}",
            self.method,
            models.join("+"),
            self.obstacles
        )
    }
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
    let mut total = 0.0;
    let mut timing = serde_json::Map::new();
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
        let mut lines = Vec::new();
        let (mut coverage, mut reward) = (0.0, 0.0);
        for &seed in &seeds {
            eprintln!("== {} (seed {seed})", c.name);
            let args = column_args(c, seed);
            let summary = evaluate(&args)?;
            let dir = args.out.as_deref().expect("every column has its own --out");
            lines.extend(read_jsonl::<TrialTiming>(&dir.join("timing.jsonl"))?);
            let records: Vec<PushTTrialRecord> = read_jsonl(&dir.join("results.jsonl"))?;
            outcomes.add(
                seed,
                records
                    .iter()
                    .filter(|r| r.trial < a.trials)
                    .map(|r| (r.trial, r.success, None)),
            );
            let n = summary["trials"].as_f64().unwrap_or(0.0);
            coverage += summary["mean_max_coverage"].as_f64().unwrap_or(0.0) * n;
            reward += summary["mean_max_reward"].as_f64().unwrap_or(0.0) * n;
        }
        let t = TimingSummary::of(&lines);
        total += t.total_s;
        timing.insert(c.name.to_string(), serde_json::to_value(&t)?);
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
        let mut dirs: Vec<String> = COLUMNS.iter().map(|c| c.dir(0)).collect();
        dirs.sort();
        dirs.dedup();
        assert_eq!(dirs.len(), COLUMNS.len());
        assert_eq!(COLUMNS[2].dir(0), "s0/ipso-full-sampled");
        assert_eq!(COLUMNS[3].dir(1), "s1/ipso-literal-full-sampled");
        assert_eq!(COLUMNS[10].dir(0), "s0/ipso-finish-full-sampled");
        assert_eq!(COLUMNS[12].dir(0), "s0/ipso-plus-weak-sampled");
        assert_eq!(COLUMNS[14].dir(0), "s0/ipso-plus-own_data+full-sampled");
        assert_eq!(COLUMNS[15].dir(0), "s0/ipso-plus16-own_data+full-sampled");
        for c in &COLUMNS {
            let s = MethodArgs {
                preset: c.extras.preset(),
                ..Default::default()
            }
            .resolve(Task::PushT)
            .unwrap();
            // A column is an extension exactly when its preset goes beyond the paper's method
            // (all but the paper-literal objective), and then says so.
            let reference = matches!(c.extras, Extras::None | Extras::Literal);
            assert_eq!(s.extensions().is_empty(), reference, "{}", c.name);
            assert_eq!(
                c.name.starts_with("IPSO+") || c.name.contains("finish pick"),
                !reference
            );
        }
    }
}
