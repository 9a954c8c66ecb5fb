//! `ipso demo`: the method at a glance on the shipped weights. Maze (default): a start and goal
//! whose route a new obstacle blocks (trial 7 of seed 0's `policy-path` protocol, the scene of
//! Figure 1); Policy, PHR and IPSO run from the same start, one printed line each, and one
//! picture with their paths side by side. `ipso demo pusht`: Policy and IPSO on one PushT trial
//! with a sampled obstacle, as an animated GIF side by side.

use super::eval_maze::controller;
use super::methods::MethodSettings;
use super::planning_model::PlanningModel;
use super::pusht_methods::pusht_controller;
use super::run_dir::load_eval_policy;
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_envs::maze::{Cell, MazeEnv, MazeLayout, MazeParams, save_image_png};
use ipso_envs::pusht::{ObstacleSampler, PushT, PushTParams};
use ipso_eval::maze::{
    MazeRunOptions, MazeTrial, Panel, Placement, ReplanTime, figure1, obstacle_trials,
    run_maze_trial,
};
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, make_pusht_trials, run_pusht_trial,
    write_gif_side_by_side,
};
use ipso_policy::DiffusionPolicy;
use std::path::PathBuf;

/// Arguments of `ipso demo` (all optional).
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Task: `maze` or `pusht`.
    #[arg(default_value = "maze", value_parser = ["maze", "pusht"])]
    pub task: String,
    /// Policy directory (default: models/maze or models/pusht).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Which trial of seed 0's obstacle protocol to show (default: the scene chosen for the
    /// demo, maze 7, PushT 2).
    #[arg(long)]
    pub trial: Option<usize>,
    /// Output picture (default: demo.png for the maze, demo_pusht.gif for PushT).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// The demo's methods on the maze, left to right in the picture.
const MAZE_METHODS: [&str; 3] = ["policy", "phr", "ipso"];

/// The maze trial the demo shows by default (Figure 1's scene); `ipso serve` loads it too.
pub const MAZE_DEMO_TRIAL: usize = 7;

/// Trial `index` of seed 0's `policy-path` protocol: start, goal and the new obstacle cell on
/// the policy's route.
pub fn maze_demo_scene(
    layout: &MazeLayout,
    policy: &DiffusionPolicy,
    index: usize,
) -> Result<(MazeTrial, Cell)> {
    obstacle_trials(layout, policy, index + 1, 0, Placement::Uniform)?
        .pop()
        .context("no trial")
}

/// Run the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    match a.task.as_str() {
        "maze" => maze(&a),
        _ => pusht(&a),
    }
}

/// A run's outcome in words.
fn outcome(success: bool, reason: Option<&str>) -> String {
    match (success, reason) {
        (true, _) => "reached the goal".to_string(),
        (false, reason) => format!("failed ({})", reason.unwrap_or("?")),
    }
}

/// One printed line of a method's run: outcome, steps, controller calls and how many of them
/// planned, and the time spent in the planned calls.
fn report(method: &str, outcome: &str, steps: usize, calls: &[ReplanTime]) {
    let planned: Vec<f64> = calls
        .iter()
        .filter(|r| r.planned)
        .map(|r| r.wall_s)
        .collect();
    let seconds = planned.iter().fold(0.0, |a, b| a + b);
    println!(
        "{method:>7}: {outcome:<22} {steps:3} steps, {:2} replans ({} planned), {seconds:.2} s of planning",
        calls.len(),
        planned.len()
    );
}

/// The maze demo.
fn maze(a: &DemoArgs) -> Result<()> {
    let dir = a.policy.clone().unwrap_or_else(|| "models/maze".into());
    let out = a.out.clone().unwrap_or_else(|| "demo.png".into());
    let index = a.trial.unwrap_or(MAZE_DEMO_TRIAL);
    if index >= 1000 {
        bail!("--trial {index}: the demo shows one of the first 1000 trials");
    }
    let layout = MazeLayout::large();
    let policy = load_eval_policy(&dir, false, 4, "maze")?;
    let (trial, cell) = maze_demo_scene(&layout, &policy, index)?;
    println!(
        "maze demo: start {:?}, goal {:?}, a new obstacle in cell {cell:?} on the policy's route",
        trial.start, trial.goal
    );
    let settings = MethodSettings::maze();
    let opts = MazeRunOptions {
        obs_steps: policy.meta.obs_steps,
        seed: 0,
        keep_samples_every: 0,
    };
    let mut env = MazeEnv::new(layout.clone(), MazeParams::default())?;
    let mut runs = Vec::new();
    for method in MAZE_METHODS {
        env.clear_obstacles();
        env.add_obstacle(cell)?;
        let mut ctrl = controller(method, &policy, &layout, &[cell], &settings)?;
        let (record, trace) = run_maze_trial(&mut env, &trial, ctrl.as_mut(), &opts)?;
        let said = outcome(record.success, record.reason.as_deref());
        report(method, &said, record.steps, &trace.replans);
        runs.push((record, trace));
    }
    let panels: Vec<Panel> = runs
        .iter()
        .map(|(r, t)| Panel {
            path: &t.path,
            success: r.success,
        })
        .collect();
    let img = figure1(&layout, &[cell], trial.start, trial.goal, &panels)?;
    save_image_png(&img, &out)?;
    println!("picture (Policy | PHR | IPSO): {}", out.display());
    Ok(())
}

/// The PushT demo.
fn pusht(a: &DemoArgs) -> Result<()> {
    let dir = a.policy.clone().unwrap_or_else(|| "models/pusht".into());
    let out = a.out.clone().unwrap_or_else(|| "demo_pusht.gif".into());
    let index = a.trial.unwrap_or(2);
    if index >= 1000 {
        bail!("--trial {index}: the demo shows one of the first 1000 trials");
    }
    let policy = load_eval_policy(&dir, false, 20, "PushT")?;
    let (model, _) = PlanningModel::load("full")?;
    let sampler = ObstacleSampler::default();
    let trial = make_pusht_trials(index + 1, 0, EnvSeeds::Random, Some(&sampler))?
        .pop()
        .context("no trial")?;
    println!(
        "PushT demo: reset seed {}, a new obstacle at ({:.0}, {:.0}) px, radius {:.0} px",
        trial.env_seed,
        trial.obstacle.map_or(0.0, |o| o.center[0]),
        trial.obstacle.map_or(0.0, |o| o.center[1]),
        trial.obstacle.map_or(0.0, |o| o.radius),
    );
    let settings = MethodSettings::pusht();
    let obstacles: Vec<_> = trial.obstacle.into_iter().collect();
    let opts = PushTRunOptions {
        obs_steps: policy.meta.obs_steps,
        input: PolicyInput::Keypoints,
        seed: 0,
        keep_scenes: true,
    };
    let mut scenes = Vec::new();
    let mut goal = None;
    for method in ["policy", "ipso"] {
        let mut env = PushT::new(PushTParams::default());
        let mut ctrl = pusht_controller(method, &policy, (&model, &[]), &obstacles, &settings)?;
        let (record, trace) = run_pusht_trial(&mut env, &trial, ctrl.as_mut(), &opts)?;
        let said = outcome(record.success, record.reason.as_deref());
        report(method, &said, record.steps, &trace.replans);
        goal = Some(env.goal());
        scenes.push(trace.scenes);
    }
    let runs: Vec<&[_]> = scenes.iter().map(Vec::as_slice).collect();
    let goal = goal.context("no run")?;
    write_gif_side_by_side(&PushTParams::default(), goal, &obstacles, &runs, &out)?;
    println!("animation (Policy | IPSO): {}", out.display());
    Ok(())
}
