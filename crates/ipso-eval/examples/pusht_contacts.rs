//! Why does IPSO touch the PushT obstacle? Runs IPSO with a learned keypoint model on one trial
//! with a sampled obstacle (the settings of a methods file) and prints one line per controller
//! call: the step, whether it planned, and the block's smallest clearance to the obstacle over
//! the chunk it executes — as the learned model predicted it, as the simulator (the oracle
//! model, from the same planning state) predicts it, and as it came. A contact the learned
//! model did not see but the simulator does is the model's error.
//!
//! `cargo run --release -p ipso-eval --example pusht_contacts -- TRIAL SEED MODEL_DIR METHODS
//! [POLICY_DIR]` (policy default `models/pusht`); the methods file's top-level `swept_agent`
//! and `[ipso]` table are read, other keys ignored.

use ipso_dynamics::DynamicsModel;
use ipso_dynamics::pusht::oracle::OracleDynamics;
use ipso_envs::pusht::Obstacle;
use ipso_envs::pusht::keypoints::{KEYPOINT_OBS_DIM, pose_from_obs};
use ipso_envs::pusht::obstacle::t_signed_distance;
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller, Decision};
use ipso_steer::ipso::{IpsoController, Objective};
use std::path::Path;
use std::sync::Arc;

mod common;

const USAGE: &str = "usage: pusht_contacts TRIAL SEED MODEL_DIR METHODS [POLICY_DIR]";

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let arg = |i: usize| args.get(i).ok_or(USAGE);
    let index: usize = arg(1)?.parse()?;
    let seed: u64 = arg(2)?.parse()?;
    let model = ipso_dynamics::pusht::io::load(Path::new(arg(3)?))?;
    let (cfg, swept) = common::ipso_settings(arg(4)?)?;
    let dir = args.get(5).map_or("models/pusht", String::as_str);
    let policy = Arc::new(DiffusionPolicy::load(Path::new(dir))?);
    let (trial, obstacle) = common::obstacle_trial(index, seed)?;
    let cost = common::pusht_cost(model.clone(), obstacle, swept);
    let mut ctrl = Probe {
        inner: IpsoController::new(policy.clone(), cost, cfg, Objective::Ipso)?,
        model,
        oracle: OracleDynamics::default(),
        obstacle,
        lines: Vec::new(),
    };
    let (rec, trace) = common::run_kept_trial(&policy, &trial, &mut ctrl, seed)?;
    println!(
        "trial {index} of seed {seed}: obstacle at ({:.0}, {:.0}) r {:.0}",
        obstacle.center[0], obstacle.center[1], obstacle.radius
    );
    println!("step planned | block clearance over the chunk: learned, simulator, came");
    let every = policy.meta.action_steps;
    for (k, (planned, learned, sim)) in ctrl.lines.iter().enumerate() {
        let from = (k * every + 1).min(trace.scenes.len());
        let to = ((k + 1) * every + 1).min(trace.scenes.len());
        let came = trace.scenes[from..to]
            .iter()
            .map(|s| t_signed_distance(obstacle.center, &s.block) - obstacle.radius)
            .fold(f64::INFINITY, f64::min);
        let flag = if came < 0.0 && *learned >= 0.0 {
            "  <- unseen"
        } else {
            ""
        };
        println!(
            "{:4} {} | {learned:6.1} {sim:6.1} {came:6.1}{flag}",
            k * every,
            if *planned { "P" } else { "." }
        );
    }
    println!(
        "success {} reason {:?} contact {:?} steps {} planned {}",
        rec.success, rec.reason, rec.contact, rec.steps, rec.planner_calls
    );
    Ok(())
}

/// The block's smallest clearance to `o` over predicted keypoint observations (n, 20).
fn block_clearance(o: &Obstacle, predicted: &[f64]) -> f64 {
    predicted
        .chunks_exact(KEYPOINT_OBS_DIM)
        .map(|obs| t_signed_distance(o.center, &pose_from_obs(obs).0) - o.radius)
        .fold(f64::INFINITY, f64::min)
}

/// IPSO, predicting after each call the executed chunk with its own model and the simulator.
struct Probe<C: ipso_steer::cost::TaskCost> {
    inner: IpsoController<C>,
    model: ipso_dynamics::pusht::model::LearnedDynamics,
    oracle: OracleDynamics,
    obstacle: Obstacle,
    /// Per call: planned, learned and simulator block clearance.
    lines: Vec<(bool, f64, f64)>,
}

impl<C: ipso_steer::cost::TaskCost> Controller for Probe<C> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let state = ctx.plan_state.to_vec();
        let d = self.inner.decide(ctx)?;
        let n = d.actions.len() / 2;
        let (mut a, mut b) = (Vec::new(), Vec::new());
        self.model.predict(&state, &d.actions, n, &mut a);
        self.oracle.predict(&state, &d.actions, n, &mut b);
        self.lines.push((
            d.planned,
            block_clearance(&self.obstacle, &a),
            block_clearance(&self.obstacle, &b),
        ));
        Ok(d)
    }
}
