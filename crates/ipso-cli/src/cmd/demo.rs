//! `ipso demo`: one maze episode with the shipped policy, written as a PNG.

use super::eval_maze::render_trial;
use super::run_dir::load_eval_policy;
use anyhow::Result;
use clap::Args;
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};
use ipso_eval::maze::{MazeRunOptions, make_trial, run_maze_trial};
use ipso_steer::controller::PolicyController;
use std::path::PathBuf;

/// Arguments of `ipso demo` (all optional).
#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Policy directory.
    #[arg(long, default_value = "models/maze")]
    pub policy: PathBuf,
    /// Which trial of seed 0 to run.
    #[arg(long, default_value_t = 0)]
    pub trial: usize,
    /// Output picture.
    #[arg(long, default_value = "demo.png")]
    pub out: PathBuf,
}

/// Run the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let layout = MazeLayout::large();
    let policy = load_eval_policy(&a.policy, false, 4, "maze")?;
    let trial = make_trial(&layout, a.trial, 0);
    let mut env = MazeEnv::new(layout.clone(), MazeParams::default())?;
    let mut ctrl = PolicyController::new(policy.clone());
    let opts = MazeRunOptions {
        obs_steps: policy.meta.obs_steps,
        seed: 0,
        keep_samples_every: 4,
    };
    let (record, trace) = run_maze_trial(&mut env, &trial, &mut ctrl, &opts)?;
    render_trial(&layout, &record, &trace, &a.out)?;
    println!(
        "maze demo: {:?} -> {:?}: {} after {} steps ({} replans, {:.1} s); picture: {}",
        record.start,
        record.goal,
        if record.success {
            "reached the goal".to_string()
        } else {
            format!("failed ({})", record.reason.unwrap_or_default())
        },
        record.steps,
        record.replans,
        trace.wall_s,
        a.out.display()
    );
    Ok(())
}
