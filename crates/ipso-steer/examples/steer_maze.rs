//! Steer the shipped maze policy around a new obstacle with IPSO, beside the policy alone.
//! `cargo run --release -p ipso-steer --example steer_maze`
use ipso_envs::Env;
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Context, Controller, PolicyController};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use rand::SeedableRng;
use std::sync::Arc;

/// Start, goal and the new obstacle (cells): the obstacle blocks the corridor between them.
const START: (usize, usize) = (1, 1);
const GOAL: (usize, usize) = (1, 4);
const OBSTACLE: (usize, usize) = (1, 2);

/// Run `ctrl` until the goal, a contact or the step limit; the outcome in words.
fn run(ctrl: &mut dyn Controller) -> Result<String, Box<dyn std::error::Error>> {
    let mut env = MazeEnv::new(MazeLayout::large(), MazeParams::default())?;
    let mut history = vec![env.reset_to_cells(START, GOAL)?.to_f32(); 2]; // 2 observation steps
    env.add_obstacle(OBSTACLE)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    while env.steps() < env.max_steps() {
        let (obs_history, plan_state) = (history.concat(), env.obs().pos);
        let ctx = Context {
            obs_history: &obs_history,
            frames: None,
            plan_state: &plan_state,
            rng: &mut rng,
        };
        for a in ctrl.decide(ctx)?.actions.chunks_exact(2) {
            let step = env.step(&[a[0] as f64, a[1] as f64]);
            history = vec![history[1], step.obs.to_f32()];
            if let Some(v) = step.violation {
                return Ok(format!("hit the {v:?} after {} steps", env.steps()));
            } else if step.success {
                return Ok(format!("reached the goal after {} steps", env.steps()));
            }
        }
    }
    Ok("ran out of time".to_string())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(dir))?);
    // G: what the planner knows — the new obstacle, not the walls (those only the policy knows).
    let cost = MazeObstacleCost::new(&MazeLayout::large(), [OBSTACLE]);
    let mut ipso =
        IpsoController::new(policy.clone(), cost, IpsoConfig::default(), Objective::Ipso)?;
    println!("policy alone: {}", run(&mut PolicyController::new(policy))?);
    println!("IPSO:         {}", run(&mut ipso)?);
    Ok(())
}
