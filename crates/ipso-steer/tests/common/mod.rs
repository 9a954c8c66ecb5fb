//! What the maze controller tests share: the shipped maze policy, the obstacle cost, and a few
//! corridor situations with a free cell ahead of the agent.
#![allow(dead_code)]

pub mod recorded;

use ipso_dynamics::maze::MazeDynamics;
use ipso_envs::maze::ObstacleSet;
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Context, Controller, Decision};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

pub fn policy() -> Arc<DiffusionPolicy> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    Arc::new(DiffusionPolicy::load(std::path::Path::new(dir)).expect("the shipped policy loads"))
}

pub fn cost(cells: &[(usize, usize)]) -> MazeObstacleCost {
    MazeObstacleCost {
        dynamics: MazeDynamics { max_step: 0.2 },
        obstacles: ObstacleSet::from_cells(cells.iter().copied()),
        agent_radius: 0.0,
        margin: 0.3,
        extent: [9.0, 12.0],
    }
}

/// An agent position, a goal, and a cell ahead of the agent.
pub type Case = ([f32; 2], [f32; 2], (usize, usize));

/// Situations in the large maze's corridors: the cell is free and on the only shortest route.
pub const CASES: [Case; 4] = [
    ([1.0, 1.0], [1.0, 4.0], (1, 2)),
    ([5.0, 4.0], [7.0, 5.0], (6, 4)),
    ([3.0, 9.0], [1.0, 10.0], (3, 10)),
    ([7.0, 1.0], [5.0, 1.0], (7, 2)),
];

pub fn obs(agent: [f32; 2], goal: [f32; 2]) -> Vec<f32> {
    [agent, goal, agent, goal].concat()
}

/// One IPSO decision from a fresh controller, its generator seeded with `seed`.
pub fn ipso_decide(
    p: &Arc<DiffusionPolicy>,
    c: &MazeObstacleCost,
    cfg: &IpsoConfig,
    o: &[f32],
    state: [f64; 2],
    seed: u64,
) -> Decision {
    let mut ctrl = IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::Ipso).unwrap();
    decide_at(&mut ctrl, o, &state, &mut ChaCha8Rng::seed_from_u64(seed))
}

/// One decision of `ctrl` at observation history `o` and planning state `state`.
pub fn decide_at(
    ctrl: &mut impl Controller,
    o: &[f32],
    state: &[f64; 2],
    rng: &mut ChaCha8Rng,
) -> Decision {
    ctrl.decide(Context {
        obs_history: o,
        frames: None,
        plan_state: state,
        rng,
    })
    .unwrap()
}
