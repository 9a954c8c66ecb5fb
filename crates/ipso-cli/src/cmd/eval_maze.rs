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
    MazeRunOptions, MazeTrial, PlacedTrial, Placement, TrialPath, TrialRecord, TrialTiming,
    TrialTrace, make_trials, placed_trials, run_maze_trial,
};
use ipso_eval::realtime::{MAZE_STEP_S, control_period_s, late_calls};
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
    /// Run-time obstacles: `none`; `horizon` (the paper's reading: one free cell drawn from
    /// those within one planning horizon of the start along free cells, whether or not it lies
    /// on the policy's path); `policy-path` (one free cell drawn from the policy's predicted
    /// path within its horizon: harder); `policy-path-nearest` (the path's first such cell a
    /// few steps ahead: harder still). Never start or goal, never cutting the goal off (start
    /// and goal are redrawn when no cell qualifies); the same for every method.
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
    /// Real-time check: each trial's timing line lists the calls that ran past the control
    /// period (the executed chunk's duration on the robot), and the summary counts them.
    #[arg(long)]
    pub realtime: bool,
    /// Run only the trials with index ≡ K (mod N), e.g. `0/4` (one job of a job array; a
    /// table's `--merge` joins the shards).
    #[arg(long, value_name = "K/N", value_parser = super::shard::parse_shard)]
    pub shard: Option<Shard>,
    /// Method settings.
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// Values of `--obstacles`.
pub const OBSTACLES: [&str; 4] = ["none", "horizon", "policy-path", "policy-path-nearest"];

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
    if !OBSTACLES.contains(&a.obstacles.as_str()) {
        bail!(
            "--obstacles `{}` is not known (use {})",
            a.obstacles,
            OBSTACLES.map(|o| format!("`{o}`")).join(", ")
        );
    }
    let layout = MazeLayout::named_or_file(&a.layout)?;
    let policy = load_eval_policy(&a.policy, a.reference_unet, 4, "maze")?;
    let placement = Placement::named(&a.obstacles, &policy);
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
    "settings": settings.record_for(&a.method),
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
    let period = a
        .realtime
        .then(|| control_period_s(MAZE_STEP_S, policy.meta.action_steps));
    let opts = MazeRunOptions {
        obs_steps: policy.meta.obs_steps,
        seed: a.seed,
        keep_samples_every: if a.render.is_some() { 4 } else { 0 },
    };
    let trials: Vec<(MazeTrial, Option<PlacedTrial>)> = match placement {
        Some(p) => placed_trials(&layout, &policy, a.trials, a.seed, p)?
            .into_iter()
            .map(|t| (t.trial, Some(t)))
            .collect(),
        None => make_trials(&layout, a.trials, a.seed)
            .into_iter()
            .map(|t| (t, None))
            .collect(),
    };
    let owned = |t: usize| a.shard.is_none_or(|s| s.owns(t));
    let total = (0..a.trials).filter(|&t| owned(t)).count();
    let bar = super::progress::trials_bar(total, done.len(), &format!("maze {}", a.method));
    for (trial, placed) in trials {
        if !owned(trial.index) || done.iter().any(|r| r.trial == trial.index) {
            continue;
        }
        env.clear_obstacles();
        let cells: Vec<Cell> = placed.iter().map(|p| p.cell).collect();
        for &c in &cells {
            env.add_obstacle(c)?;
        }
        let mut ctrl = controller(&a.method, &policy, &layout, &cells, &settings)?;
        let (mut record, trace) = run_maze_trial(&mut env, &trial, ctrl.as_mut(), &opts)?;
        record.blocks_policy = placed.map(|p| p.blocks_policy);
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
            late_calls: period
                .map(|p| late_calls(&trace.replans, p))
                .unwrap_or_default(),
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
    if placement.is_some() {
        let blocking: Vec<&TrialRecord> = done
            .iter()
            .filter(|r| r.blocks_policy == Some(true))
            .collect();
        summary["blocking_trials"] = json!(blocking.len());
        summary["blocking_successes"] = json!(blocking.iter().filter(|r| r.success).count());
    }
    super::run_dir::note_results_on_disk(&mut summary, on_disk.len(), a.trials);
    super::run_dir::note_realtime(&mut summary, &timings, period);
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
