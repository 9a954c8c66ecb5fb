//! Replans recorded by `ipso bench ipso --record` (bench/states/TASK.json) as IPSO controllers
//! for the shipped policies: the maze with its obstacle cell, PushT with its disc and the
//! shipped keypoint model.

use ipso_dynamics::pusht::model::LearnedDynamics;
use ipso_envs::maze::MazeLayout;
use ipso_envs::pusht::keypoints::world_keypoints;
use ipso_envs::pusht::{Obstacle, PushTParams};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Context, Controller, Decision};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use ipso_steer::pusht::PushTObstacleCost;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Arc;

fn root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."))
}

/// One recorded replan: observation history, planning state, obstacles (as stored).
pub struct State {
    pub obs_history: Vec<f32>,
    pub plan_state: Vec<f64>,
    pub obstacles: serde_json::Value,
}

/// The first `n` recorded states of `task`.
pub fn states(task: &str, n: usize) -> Vec<State> {
    let path = root().join(format!("bench/states/{task}.json"));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["states"]
        .as_array()
        .unwrap()
        .iter()
        .take(n)
        .map(|s| State {
            obs_history: serde_json::from_value(s["obs_history"].clone()).unwrap(),
            plan_state: serde_json::from_value(s["plan_state"].clone()).unwrap(),
            obstacles: s["obstacles"].clone(),
        })
        .collect()
}

fn policy(task: &str) -> Arc<DiffusionPolicy> {
    Arc::new(DiffusionPolicy::load(&root().join("models").join(task)).unwrap())
}

/// The reference IPSO of `task` (`cfg` adjusts its settings) for state `s`.
pub fn ipso(task: &str, s: &State, cfg: impl Fn(&mut IpsoConfig)) -> Box<dyn Controller> {
    let policy = policy(task);
    if task == "maze" {
        let cells: Vec<(usize, usize)> = serde_json::from_value(s.obstacles.clone()).unwrap();
        let mut c = IpsoConfig::default();
        cfg(&mut c);
        let cost = MazeObstacleCost::new(&MazeLayout::large(), cells);
        Box::new(IpsoController::new(policy, cost, c, Objective::Ipso).unwrap())
    } else {
        let obstacles: Vec<Obstacle> = serde_json::from_value(s.obstacles.clone()).unwrap();
        let dynamics: LearnedDynamics =
            ipso_dynamics::pusht::io::load(&root().join("models/pusht_dynamics/full")).unwrap();
        let params = PushTParams::default();
        let cost = PushTObstacleCost {
            dynamics,
            obstacles,
            agent_radius: params.agent_radius,
            margin: 10.0,
            goal: Some(world_keypoints(&params.goal())),
            finish: None,
            swept: false,
            checkers: Vec::new(),
        };
        let mut c = IpsoConfig::pusht();
        cfg(&mut c);
        Box::new(IpsoController::new(policy, cost, c, Objective::Ipso).unwrap())
    }
}

/// One decision of `ctrl` on `s`, with a generator seeded by `seed`.
pub fn decide(ctrl: &mut dyn Controller, s: &State, seed: u64) -> Decision {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    ctrl.decide(Context {
        obs_history: &s.obs_history,
        frames: None,
        plan_state: &s.plan_state,
        rng: &mut rng,
    })
    .unwrap()
}
