//! Where does IPSO spend a PushT trial? Runs IPSO (simulator oracle as its model) on one trial
//! with a sampled obstacle and prints one line per controller call: the step, whether it
//! planned, the agent and block (position, angle), the coverage, and the agent's and the
//! block's clearance to the obstacle — enough to see a trial stall or circle.
//!
//! `cargo run --release -p ipso-eval --example pusht_trace -- TRIAL [SEED] [POLICY_DIR]
//! [VARIANTS] [VARIANT_STD]` (defaults: seed 5, `models/pusht`, no policy-sample variants).
//! In place of VARIANTS, a methods file (`.toml`, as `ipso eval --methods` reads: its `[ipso]`
//! table over PushT's defaults) sets everything; a `C` after the plan mark shows a call that
//! leaves IPSO committed to a redirected target (`commit_replans`). In place of VARIANTS,
//! `policy` runs the policy alone on the same reset without an obstacle; its lines then show
//! how far the agent travels during the call's chunk (px) in place of the clearances.

use ipso_dynamics::pusht::oracle::OracleDynamics;
use ipso_envs::pusht::PushTParams;
use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::obstacle::t_signed_distance;
use ipso_envs::pusht::shape::Pose;
use ipso_eval::pusht::{EnvSeeds, SceneState, make_pusht_trials};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller, Decision};
use ipso_steer::cost::TaskCost;
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use std::sync::Arc;

mod common;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let index: usize = args
        .get(1)
        .ok_or("usage: pusht_trace TRIAL [SEED] [POLICY_DIR] [VARIANTS] [VARIANT_STD]")?
        .parse()?;
    let seed: u64 = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let dir = args.get(3).map_or("models/pusht", String::as_str);
    if args.get(4).map(String::as_str) == Some("policy") {
        return trace_policy(index, seed, dir);
    }
    let cfg = match args.get(4).filter(|a| a.ends_with(".toml")) {
        Some(path) => common::ipso_settings(path)?.0,
        None => {
            let mut cfg = IpsoConfig::pusht();
            cfg.policy_variants = args.get(4).map_or(Ok(0), |s| s.parse())?;
            cfg.variant_std = args.get(5).map_or(Ok(0.0), |s| s.parse())?;
            cfg
        }
    };
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(dir))?);
    let params = PushTParams::default();
    let (trial, obstacle) = common::obstacle_trial(index, seed)?;
    let cost = common::pusht_cost(OracleDynamics::default(), obstacle, false);
    let mut ctrl = Logged {
        inner: IpsoController::new(policy.clone(), cost, cfg, Objective::Ipso)?,
        committed: Vec::new(),
    };
    let goal = params.goal();
    let (rec, trace) = common::run_kept_trial(&policy, &trial, &mut ctrl, seed)?;
    println!(
        "trial {index} of seed {seed}: obstacle at ({:.0}, {:.0}) r {:.0}; goal ({:.0}, {:.0}, {:.2})",
        obstacle.center[0], obstacle.center[1], obstacle.radius, goal.x, goal.y, goal.angle
    );
    println!("step planned agent(x, y) block(x, y, angle) coverage clearance(agent, block)");
    let every = policy.meta.action_steps;
    for (k, call) in trace.replans.iter().enumerate() {
        let Some(s) = trace.scenes.get(k * every) else {
            break;
        };
        let agent_gap = obstacle.signed_distance(s.agent) - params.agent_radius;
        let block_gap = t_signed_distance(obstacle.center, &s.block) - obstacle.radius;
        println!(
            "{:4} {}{} {} ({:6.1}, {:6.1})",
            k * every,
            if call.planned { "P" } else { "." },
            if ctrl.committed.get(k) == Some(&true) {
                "C"
            } else {
                " "
            },
            scene_columns(s, &goal),
            agent_gap,
            block_gap
        );
    }
    println!(
        "success {} reason {:?} steps {} planned {} max coverage {:.3}",
        rec.success, rec.reason, rec.steps, rec.planner_calls, rec.max_coverage
    );
    Ok(())
}

/// The policy alone on trial `index` of `seed` without an obstacle, one line per call.
fn trace_policy(index: usize, seed: u64, dir: &str) -> Result<(), Box<dyn std::error::Error>> {
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(dir))?);
    let trials = make_pusht_trials(index + 1, seed, EnvSeeds::Random, None)?;
    let mut ctrl = ipso_steer::PolicyController::new(policy.clone());
    let goal = PushTParams::default().goal();
    let (rec, trace) = common::run_kept_trial(&policy, &trials[index], &mut ctrl, seed)?;
    println!("trial {index} of seed {seed}, policy alone, no obstacle");
    println!("step agent(x, y) block(x, y, angle) coverage agent-travel");
    let every = policy.meta.action_steps;
    for k in 0..trace.replans.len() {
        let Some(s) = trace.scenes.get(k * every) else {
            break;
        };
        let end = ((k + 1) * every).min(trace.scenes.len() - 1);
        let travel: f64 = trace.scenes[k * every..=end]
            .windows(2)
            .map(|w| (w[1].agent[0] - w[0].agent[0]).hypot(w[1].agent[1] - w[0].agent[1]))
            .sum();
        println!("{:4} {} {travel:6.1}", k * every, scene_columns(s, &goal));
    }
    println!(
        "success {} reason {:?} steps {} max coverage {:.3}",
        rec.success, rec.reason, rec.steps, rec.max_coverage
    );
    Ok(())
}

/// The agent (x, y), the block (x, y, angle) and the coverage of one scene, as the trace prints
/// them.
fn scene_columns(s: &SceneState, goal: &Pose) -> String {
    format!(
        "({:5.1}, {:5.1}) ({:5.1}, {:5.1}, {:5.2}) {:.3}",
        s.agent[0],
        s.agent[1],
        s.block.x,
        s.block.y,
        s.block.angle,
        coverage(&s.block, goal)
    )
}

/// IPSO, recording after each call whether it is committed to a redirected target.
struct Logged<C: TaskCost> {
    inner: IpsoController<C>,
    committed: Vec<bool>,
}

impl<C: TaskCost> Controller for Logged<C> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let d = self.inner.decide(ctx)?;
        self.committed.push(self.inner.committed().is_some());
        Ok(d)
    }
}
