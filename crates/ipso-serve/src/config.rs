//! What a server is started with: the maze layout and its preset scene, how each task's
//! controllers are built, and the limits on what one request may ask for.

use ipso_envs::maze::{Cell, MazeLayout};
use ipso_envs::pusht::Obstacle;
use ipso_steer::controller::Controller;
use std::sync::Arc;

/// The maze methods the page offers, in the order it shows them.
pub const METHODS: [&str; 4] = ["policy", "phr", "guided", "ipso"];

/// The PushT methods the page offers.
pub const PUSHT_METHODS: [&str; 2] = ["policy", "ipso"];

/// Builds a maze method's controller for a set of obstacle cells (`Err`: a message for the
/// page).
pub type ControllerFactory =
    Arc<dyn Fn(&str, &[Cell]) -> Result<Box<dyn Controller>, String> + Send + Sync>;

/// Builds a PushT method's controller for the obstacles it is told of.
pub type PushTControllerFactory =
    Arc<dyn Fn(&str, &[Obstacle]) -> Result<Box<dyn Controller>, String> + Send + Sync>;

/// What the PushT view runs on.
#[derive(Clone)]
pub struct PushTSetup {
    /// Observation steps To of the PushT policy.
    pub obs_steps: usize,
    /// How a PushT method's controller is built.
    pub controllers: PushTControllerFactory,
}

/// The scene the preset button loads (the demo's Figure-1 scene).
#[derive(Debug, Clone, PartialEq)]
pub struct Preset {
    /// Start cell.
    pub start: Cell,
    /// Goal cell.
    pub goal: Cell,
    /// New obstacle cells.
    pub obstacles: Vec<Cell>,
}

/// Bounds on requests and runs.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Most obstacle cells in one request.
    pub max_obstacles: usize,
    /// Most environment steps of one method's maze trial (a request may ask for fewer).
    pub max_steps: usize,
    /// Most environment steps of one method's PushT trial.
    pub max_pusht_steps: usize,
    /// Largest request body, bytes.
    pub max_body_bytes: usize,
    /// Most runs open at once over all clients (one per client besides).
    pub max_runs: usize,
    /// Most runs computing at once; the others wait their turn (CPU-bound work).
    pub max_computing: usize,
    /// Longest wall time of one run (all its methods), seconds.
    pub max_run_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_obstacles: 16,
            max_steps: 380,
            max_pusht_steps: 300,
            max_body_bytes: 16 * 1024,
            max_runs: 32,
            max_computing: 2,
            max_run_s: 300.0,
        }
    }
}

/// Everything a server needs.
#[derive(Clone)]
pub struct ServeConfig {
    /// The maze the page shows and the runs use.
    pub layout: MazeLayout,
    /// Observation steps To of the policy (history length of the runner).
    pub obs_steps: usize,
    /// How a maze method's controller is built.
    pub controllers: ControllerFactory,
    /// The scene the preset button loads.
    pub preset: Preset,
    /// The PushT view (None: the page shows the maze only).
    pub pusht: Option<PushTSetup>,
    /// Bounds on requests and runs.
    pub limits: Limits,
}
