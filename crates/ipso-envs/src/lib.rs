//! Tasks and their physics, with no neural code: the 2-D maze and PushT.
//!
//! Every task implements [`Env`]: a deterministic, seeded environment whose `step` reports
//! success and constraint violations (the run-time obstacle of IPSO).

pub mod atomic;
pub mod maze;
pub mod numpy_rng;
pub mod pusht;

/// What one environment step returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Step<O> {
    /// Observation after the step.
    pub obs: O,
    /// The task is solved (the episode ends).
    pub success: bool,
    /// A constraint was broken during the step (the episode ends as a failure).
    pub violation: Option<Violation>,
}

/// Why an episode failed on a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Violation {
    /// The agent (or, in PushT, the block) touched a run-time obstacle.
    Obstacle,
    /// The agent entered a wall.
    Wall,
}

/// A seeded, deterministic task environment.
pub trait Env {
    /// Observation type.
    type Obs;
    /// Action type (one control step).
    type Action;
    /// Start a new episode; the same seed gives the same episode.
    fn reset(&mut self, seed: u64) -> Self::Obs;
    /// Apply one action.
    fn step(&mut self, action: &Self::Action) -> Step<Self::Obs>;
}
