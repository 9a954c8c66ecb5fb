//! `ipso eval maze`: run a method on seeded maze trials; results as JSONL (resumable),
//! timings apart (so results are byte-identical for a seed), a summary, optional pictures.

use super::methods::{MethodArgs, MethodSettings, Task};
use super::run_dir::{
    Resumed, check_same_settings, check_writable_dir, load_eval_policy, policy_fingerprint,
    resume_run, spec_label, write_summaries,
};
use super::shard::Shard;
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_dynamics::maze::MazeDynamics;
use ipso_envs::maze::{Cell, MazeEnv, MazeLayout, MazeParams, ObstacleSet};
use ipso_eval::maze::{
    MazeRunOptions, MazeTrial, Placement, TrialPath, TrialRecord, TrialTiming, TrialTrace,
    make_trials, obstacle_trials, run_maze_trial,
};
use ipso_eval::results::{append_jsonl, resume_jsonl};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Controller, PolicyController};
use ipso_steer::guided::GuidedController;
use ipso_steer::ipso::{IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use ipso_steer::phr::PhrController;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Arguments of `ipso eval maze`.
#[derive(Args, Debug, Clone)]
pub struct EvalMazeArgs {
    /// Policy directory (policy.json + model.safetensors).
    #[arg(long, default_value = "models/maze")]
    pub policy: PathBuf,
    /// Method: `policy`, `planner`, `ipso`, `phr` or `guided`.
    #[arg(long, default_value = "policy")]
    pub method: String,
    /// Number of trials.
    #[arg(long, default_value_t = 33, value_parser = super::at_least_one)]
    pub trials: usize,
    /// Run seed (trials and all controller randomness derive from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Layout name (large, medium, umaze) or a layout file.
    #[arg(long, default_value = "large")]
    pub layout: String,
    /// Run-time obstacles: `none`, `policy-path` (one free cell drawn from the policy's
    /// predicted path within its horizon, never start or goal, never cutting the goal off —
    /// start and goal are redrawn when no path cell qualifies; the same for every method) or
    /// `policy-path-nearest` (the path's first such cell a few steps ahead: harder).
    #[arg(long, default_value = "none")]
    pub obstacles: String,
    /// Write one PNG per trial into this directory.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// Output directory (results.jsonl, timing.jsonl, paths.jsonl, summary.json,
    /// timing.json, methods.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the policy's noise model on the burn reference path instead of the fast one
    /// (slower, same results to 1e-5): to time what the fast path saves.
    #[arg(long)]
    pub reference_unet: bool,
    /// Run only the trials with index ≡ K (mod N), e.g. `0/4` (one job of a job array; a
    /// table's `--merge` joins the shards).
    #[arg(long, value_name = "K/N", value_parser = super::shard::parse_shard)]
    pub shard: Option<Shard>,
    /// Method settings.
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// Methods `ipso eval maze` knows.
pub const METHODS: [&str; 5] = ["policy", "planner", "ipso", "phr", "guided"];

/// Build the controller of a method; planners know only the obstacles (and the maze's size).
pub fn controller(
    method: &str,
    policy: &Arc<DiffusionPolicy>,
    layout: &MazeLayout,
    obstacles: &[(usize, usize)],
    settings: &MethodSettings,
) -> Result<Box<dyn Controller>> {
    let cost = MazeObstacleCost {
        dynamics: MazeDynamics {
            max_step: MazeParams::default().max_step,
        },
        obstacles: ObstacleSet::from_cells(obstacles.iter().copied()),
        agent_radius: MazeParams::default().agent_radius,
        margin: settings.margin,
        extent: [layout.rows() as f64, layout.cols() as f64],
    };
    let ipso = |objective| -> Result<Box<dyn Controller>> {
        let c = IpsoController::new(
            policy.clone(),
            cost.clone(),
            settings.ipso.clone(),
            objective,
        );
        Ok(Box::new(c.map_err(anyhow::Error::msg)?))
    };
    match method {
        "policy" => Ok(Box::new(PolicyController::new(policy.clone()))),
        "planner" => ipso(Objective::PlannerOnly),
        "ipso" => ipso(Objective::Ipso),
        "phr" => Ok(Box::new(PhrController::new(
            policy.clone(),
            cost.clone(),
            settings.phr_samples,
        ))),
        "guided" => Ok(Box::new(GuidedController::new(
            policy.clone(),
            cost.obstacles.clone(),
            settings.guided.clone(),
        ))),
        other => bail!(
            "unknown method `{other}` (available: {})",
            METHODS.join(", ")
        ),
    }
}

/// Draw one trial's picture.
pub fn render_trial(
    layout: &MazeLayout,
    record: &TrialRecord,
    trace: &TrialTrace,
    path: &Path,
) -> Result<()> {
    ipso_envs::maze::MazeFigure::new(layout)
        .obstacles(record.obstacles.iter().copied())
        .samples(&trace.samples)
        .path(&trace.path)
        .start(MazeLayout::centre(record.start))
        .goal(MazeLayout::centre(record.goal))
        .save_png(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Run the evaluation and print its summary.
pub fn run(a: EvalMazeArgs) -> Result<()> {
    let summary = evaluate(&a)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

/// What an evaluation builds from its arguments before the first trial.
struct Prepared {
    placement: Option<Placement>,
    layout: MazeLayout,
    policy: Arc<DiffusionPolicy>,
    settings: MethodSettings,
}

/// Read and check everything the arguments name (placement, layout, policy, settings) and
/// build the method's controller once, so a bad one fails before any trial runs.
fn prepare(a: &EvalMazeArgs) -> Result<Prepared> {
    let placement = match a.obstacles.as_str() {
        "none" => None,
        "policy-path" => Some(Placement::Uniform),
        "policy-path-nearest" => Some(Placement::Nearest),
        other => bail!(
            "--obstacles `{other}` is not known (use `none`, `policy-path` or `policy-path-nearest`)"
        ),
    };
    let layout = MazeLayout::named_or_file(&a.layout)?;
    let policy = load_eval_policy(&a.policy, a.reference_unet, 4, "maze")?;
    let settings = a.settings.resolve(Task::Maze)?;
    controller(&a.method, &policy, &layout, &[], &settings)?;
    Ok(Prepared {
        placement,
        layout,
        policy,
        settings,
    })
}

/// Check the arguments as [`evaluate`] would, without running a trial (a table checks all its
/// columns first).
pub fn check(a: &EvalMazeArgs) -> Result<()> {
    prepare(a).map(|_| ())
}

/// Run (or resume) the evaluation; returns the summary written to `summary.json`.
pub fn evaluate(a: &EvalMazeArgs) -> Result<serde_json::Value> {
    let Prepared {
        placement,
        layout,
        policy,
        settings,
    } = prepare(a)?;
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/eval/maze-{}-{}-s{}",
            spec_label(&a.layout),
            a.method,
            a.seed
        ))
    });
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let mut identity = json!({
    "method": a.method,
    "obstacles": a.obstacles,
    "placement": format!("{placement:?}, goal kept reachable"),
    "layout": a.layout,
    "layout_cells": layout.to_text(),
    "seed": a.seed,
    "policy": a.policy.display().to_string(),
    "policy_fnv1a": policy_fingerprint(&a.policy)?,
    "reference_unet": a.reference_unet,
    "settings": settings,
    });
    if let Some(shard) = a.shard {
        identity["shard"] = json!(shard.label());
    }
    check_same_settings(&out, &identity)?;
    if let Some(dir) = &a.render {
        check_writable_dir("--render", dir)?;
    }
    let results_path = out.join("results.jsonl");
    let timing_path = out.join("timing.jsonl");
    let paths_path = out.join("paths.jsonl");
    let Resumed {
        mut done,
        mut timings,
        on_disk,
    } = resume_run::<TrialRecord>(&out, a.trials)?;
    // Path lines of a trial without a result (cut off mid-trial) are dropped too.
    resume_jsonl::<TrialPath>(&paths_path, |t| on_disk.contains(&t))?;
    let mut env = MazeEnv::new(layout.clone(), MazeParams::default())?;
    let opts = MazeRunOptions {
        obs_steps: policy.meta.obs_steps,
        seed: a.seed,
        keep_samples_every: if a.render.is_some() { 4 } else { 0 },
    };
    let trials: Vec<(MazeTrial, Option<Cell>)> = match placement {
        Some(p) => obstacle_trials(&layout, &policy, a.trials, a.seed, p)?
            .into_iter()
            .map(|(t, c)| (t, Some(c)))
            .collect(),
        None => make_trials(&layout, a.trials, a.seed)
            .into_iter()
            .map(|t| (t, None))
            .collect(),
    };
    let owned = |t: usize| a.shard.is_none_or(|s| s.owns(t));
    let total = (0..a.trials).filter(|&t| owned(t)).count();
    let bar = super::progress::trials_bar(total, done.len(), &format!("maze {}", a.method));
    for (trial, obstacle) in trials {
        if !owned(trial.index) || done.iter().any(|r| r.trial == trial.index) {
            continue;
        }
        env.clear_obstacles();
        if let Some(c) = obstacle {
            env.add_obstacle(c)?;
        }
        let cells: Vec<(usize, usize)> = obstacle.into_iter().collect();
        let mut ctrl = controller(&a.method, &policy, &layout, &cells, &settings)?;
        let (record, trace) = run_maze_trial(&mut env, &trial, ctrl.as_mut(), &opts)?;
        bar.suspend(|| {
            eprintln!(
                "trial {:3}: {:?} -> {:?} {} in {} steps ({:.1} s)",
                trial.index,
                trial.start,
                trial.goal,
                if record.success {
                    "success".to_string()
                } else {
                    record.reason.clone().unwrap_or_default()
                },
                record.steps,
                trace.wall_s
            )
        });
        bar.inc(1);
        if let Some(dir) = &a.render {
            render_trial(
                &layout,
                &record,
                &trace,
                &dir.join(format!("trial_{:03}.png", trial.index)),
            )?;
        }
        let timing = TrialTiming {
            trial: trial.index,
            wall_s: trace.wall_s,
            replans: trace.replans.clone(),
        };
        append_jsonl(&timing_path, &timing)?;
        append_jsonl(
            &paths_path,
            &TrialPath {
                trial: trial.index,
                path: trace.path.clone(),
            },
        )?;
        append_jsonl(&results_path, &record)?;
        timings.push(timing);
        done.push(record);
    }
    bar.finish_and_clear();
    done.sort_by_key(|r| r.trial);
    let successes = done.iter().filter(|r| r.success).count();
    let count = |why: &str| {
        done.iter()
            .filter(|r| r.reason.as_deref() == Some(why))
            .count()
    };
    let mut summary = json!({
        "method": a.method,
        "obstacles": a.obstacles,
        "layout": a.layout,
        "seed": a.seed,
        "trials": done.len(),
        "successes": successes,
        "failures": {"obstacle": count("obstacle"), "wall": count("wall"), "timeout": count("timeout")},
        "mean_steps": done.iter().map(|r| r.steps as f64).sum::<f64>() / done.len().max(1) as f64,
        "policy": a.policy.display().to_string(),
    });
    super::run_dir::note_results_on_disk(&mut summary, on_disk.len(), a.trials);
    let timing = write_summaries(&out, &summary, &timings)?;
    eprintln!(
        "{successes}/{} successes; {:.1} s of trials; median planner call {}; results in {}",
        done.len(),
        timing.total_s,
        timing
            .median_planned_call_s
            .map_or("-".to_string(), |s| format!("{:.3} s", s)),
        out.display()
    );
    Ok(summary)
}
