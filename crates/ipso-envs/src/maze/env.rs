//! The maze environment: a point agent with dynamics s' = s + a (a displacement clipped to a
//! maximum norm), walls and run-time obstacles checked along each step's segment, a goal
//! reached within a tolerance, and a step limit.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use super::collision::first_wall_contact;
use super::layout::{Cell, MazeLayout, Point};
use super::obstacle::ObstacleSet;
use super::path::diameter;
use super::render::MazeFigure;
use crate::{Env, Step, Violation};

/// The slowest typical demonstration speed (cells per step), used for the default step limit.
pub const SLOWEST_EXPERT_SPEED: f64 = 0.1;

/// Settings of the maze environment.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MazeParams {
    /// Largest displacement per step, in cells; longer actions are scaled down to it.
    /// Default 0.2: the reference data moves at most about 0.2 cells per step.
    pub max_step: f64,
    /// The goal is reached when the agent ends a step within this distance of it (cells).
    /// Default 0.5 (half a cell, the spec's criterion).
    pub goal_tolerance: f64,
    /// Agent radius in cells for wall and obstacle contact. Default 0: a point agent, which is
    /// exactly the spec's "entering a wall cell" rule (see `collision`).
    pub agent_radius: f64,
    /// Step limit per episode; `None` = twice the maze's longest shortest route at the slowest
    /// demonstration speed (large maze: 2 x 19 / 0.1 = 380 steps).
    pub max_steps: Option<usize>,
}

impl Default for MazeParams {
    fn default() -> Self {
        Self {
            max_step: 0.2,
            goal_tolerance: 0.5,
            agent_radius: 0.0,
            max_steps: None,
        }
    }
}

/// Why a maze environment or an episode could not be set up.
#[derive(Debug, Error, PartialEq)]
pub enum MazeError {
    /// A parameter is out of range.
    #[error("invalid maze parameter {name} = {value}: {reason}")]
    Param {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// A start or goal point that is not usable.
    #[error("{what} ({row}, {col}) is not a usable point: {reason}")]
    BadPoint {
        /// "start" or "goal".
        what: &'static str,
        /// Row coordinate.
        row: f64,
        /// Column coordinate.
        col: f64,
        /// Why.
        reason: &'static str,
    },
    /// An obstacle on a wall or outside the grid.
    #[error("obstacle cell ({0}, {1}) is not a free cell of the maze")]
    ObstacleNotFree(usize, usize),
}

/// What the maze agent observes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MazeObs {
    /// Agent position (row, col) in cells.
    pub pos: Point,
    /// Goal position (row, col) in cells.
    pub goal: Point,
}

impl MazeObs {
    /// As the demonstrations store it: [row, col, goal_row, goal_col].
    pub fn to_f32(&self) -> [f32; 4] {
        [
            self.pos[0] as f32,
            self.pos[1] as f32,
            self.goal[0] as f32,
            self.goal[1] as f32,
        ]
    }
}

/// The maze task: a point agent moving by bounded displacements among walls and obstacles.
///
/// ```
/// use ipso_envs::Env;
/// use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};
///
/// let mut env = MazeEnv::new(MazeLayout::large(), MazeParams::default())?;
/// env.reset_to_cells((1, 1), (1, 3))?;
/// env.add_obstacle((3, 1))?; // a new obstacle the policy never saw
/// // Steps of 0.2 cells to the right: the goal (within half a cell) is reached on the 8th.
/// let steps = (1..=20).find(|_| {
///     let step = env.step(&[0.0, 0.2]);
///     assert!(step.violation.is_none());
///     step.success
/// });
/// assert_eq!(steps, Some(8));
/// # Ok::<(), ipso_envs::maze::MazeError>(())
/// ```
#[derive(Debug, Clone)]
pub struct MazeEnv {
    layout: MazeLayout,
    params: MazeParams,
    max_steps: usize,
    obstacles: ObstacleSet,
    pos: Point,
    goal: Point,
    trajectory: Vec<Point>,
    steps: usize,
    last: Option<Step<MazeObs>>,
}

impl MazeEnv {
    /// An environment on `layout` with `params`; the agent starts at the first free cell with
    /// the last free cell as goal until `reset` or `reset_to` is called.
    pub fn new(layout: MazeLayout, params: MazeParams) -> Result<Self, MazeError> {
        let check = |name, value: f64, ok: bool, reason| {
            if ok {
                Ok(())
            } else {
                Err(MazeError::Param {
                    name,
                    value,
                    reason,
                })
            }
        };
        let p = &params;
        check(
            "max_step",
            p.max_step,
            p.max_step.is_finite() && p.max_step > 0.0,
            "must be > 0",
        )?;
        check(
            "goal_tolerance",
            p.goal_tolerance,
            p.goal_tolerance.is_finite() && p.goal_tolerance > 0.0,
            "must be > 0",
        )?;
        check(
            "agent_radius",
            p.agent_radius,
            p.agent_radius.is_finite() && (0.0..0.5).contains(&p.agent_radius),
            "must be in [0, 0.5)",
        )?;
        if let Some(n) = p.max_steps {
            check("max_steps", n as f64, n > 0, "must be > 0")?;
        }
        let max_steps = p.max_steps.unwrap_or_else(|| {
            (2.0 * diameter(&layout) as f64 / SLOWEST_EXPERT_SPEED).ceil() as usize
        });
        let free = layout.free_cells();
        let (start, goal) = (free[0], free[free.len() - 1]);
        let mut env = Self {
            layout,
            params,
            max_steps,
            obstacles: ObstacleSet::new(),
            pos: MazeLayout::centre(start),
            goal: MazeLayout::centre(goal),
            trajectory: Vec::new(),
            steps: 0,
            last: None,
        };
        env.trajectory.push(env.pos);
        Ok(env)
    }

    /// The layout.
    pub fn layout(&self) -> &MazeLayout {
        &self.layout
    }

    /// The parameters.
    pub fn params(&self) -> &MazeParams {
        &self.params
    }

    /// The step limit in force.
    pub fn max_steps(&self) -> usize {
        self.max_steps
    }

    /// Current observation.
    pub fn obs(&self) -> MazeObs {
        MazeObs {
            pos: self.pos,
            goal: self.goal,
        }
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Positions visited this episode, the start included.
    pub fn trajectory(&self) -> &[Point] {
        &self.trajectory
    }

    /// True once the episode ended: goal reached, a violation, or the step limit.
    pub fn is_done(&self) -> bool {
        self.last
            .as_ref()
            .is_some_and(|s| s.success || s.violation.is_some())
            || self.timed_out()
    }

    /// True when the step limit ended the episode without success or violation.
    pub fn timed_out(&self) -> bool {
        self.steps >= self.max_steps
            && self
                .last
                .as_ref()
                .is_none_or(|s| !s.success && s.violation.is_none())
    }

    /// The run-time obstacles.
    pub fn obstacles(&self) -> &ObstacleSet {
        &self.obstacles
    }

    /// Block a free cell with an obstacle (kept until `clear_obstacles` or the next reset).
    pub fn add_obstacle(&mut self, cell: Cell) -> Result<(), MazeError> {
        if !self.layout.is_free(cell) {
            return Err(MazeError::ObstacleNotFree(cell.0, cell.1));
        }
        self.obstacles.insert(cell);
        Ok(())
    }

    /// Remove every obstacle.
    pub fn clear_obstacles(&mut self) {
        self.obstacles.clear();
    }

    /// Signed distance (cells) from `p` to the obstacles; see [`ObstacleSet::signed_distance`].
    pub fn obstacle_distance(&self, p: Point) -> f64 {
        self.obstacles.signed_distance(p)
    }

    /// Signed distance to the obstacles and its gradient at `p`.
    pub fn obstacle_distance_grad(&self, p: Point) -> (f64, [f64; 2]) {
        self.obstacles.signed_distance_grad(p)
    }

    /// Start an episode at given points (each inside a free cell, off the walls for a point
    /// agent of the configured radius). Obstacles are cleared.
    pub fn reset_to(&mut self, start: Point, goal: Point) -> Result<MazeObs, MazeError> {
        for (what, p) in [("start", start), ("goal", goal)] {
            let bad = |reason| MazeError::BadPoint {
                what,
                row: p[0],
                col: p[1],
                reason,
            };
            if !(p[0].is_finite() && p[1].is_finite()) {
                return Err(bad("not finite"));
            }
            if !self.layout.is_free_point(p) {
                return Err(bad("not inside a free cell"));
            }
            if first_wall_contact(&self.layout, p, p, self.params.agent_radius).is_some() {
                return Err(bad("touches a wall"));
            }
        }
        self.obstacles.clear();
        self.pos = start;
        self.goal = goal;
        self.steps = 0;
        self.last = None;
        self.trajectory.clear();
        self.trajectory.push(start);
        Ok(self.obs())
    }

    /// Start an episode at the centres of two free cells. Obstacles are cleared.
    pub fn reset_to_cells(&mut self, start: Cell, goal: Cell) -> Result<MazeObs, MazeError> {
        self.reset_to(MazeLayout::centre(start), MazeLayout::centre(goal))
    }

    /// A figure of the current episode: obstacles, start, goal and the executed path.
    pub fn figure(&self) -> MazeFigure<'_> {
        MazeFigure::new(&self.layout)
            .obstacles(self.obstacles.cells().iter().copied())
            .start(self.trajectory[0])
            .goal(self.goal)
            .path(&self.trajectory)
    }

    fn clip(&self, a: [f64; 2]) -> [f64; 2] {
        clip_displacement(a, self.params.max_step)
    }
}

/// The displacement a step actually applies: scaled down to `max_step` cells when longer; a
/// non-finite action means no move. Planning models use it to predict exactly as the env moves.
pub fn clip_displacement(a: [f64; 2], max_step: f64) -> [f64; 2] {
    let a = if a[0].is_finite() && a[1].is_finite() {
        a
    } else {
        [0.0, 0.0]
    };
    let n = a[0].hypot(a[1]);
    if n > max_step {
        let s = max_step / n;
        [a[0] * s, a[1] * s]
    } else {
        a
    }
}

impl Env for MazeEnv {
    type Obs = MazeObs;
    /// Displacement (d_row, d_col) in cells; clipped to `max_step`; non-finite = no move.
    type Action = [f64; 2];

    /// Draw distinct free start and goal cells from `ChaCha8Rng::seed_from_u64(seed)` and put
    /// the agent at the start cell's centre, the goal at the goal cell's centre. Obstacles are
    /// cleared.
    fn reset(&mut self, seed: u64) -> MazeObs {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let free = self.layout.free_cells();
        let s = rng.random_range(0..free.len());
        let mut g = rng.random_range(0..free.len() - 1);
        if g >= s {
            g += 1;
        }
        self.reset_to_cells(free[s], free[g])
            .expect("cell centres of free cells are valid points")
    }

    /// Move by the clipped displacement. The step's segment is checked against walls and
    /// obstacles; on contact the agent stops at the first touch point and the step reports
    /// the violation (the earlier of the two; a tie counts as the obstacle). Otherwise success
    /// is an end point within `goal_tolerance` of the goal. Once the episode is done, further
    /// steps change nothing and repeat the final report.
    fn step(&mut self, action: &[f64; 2]) -> Step<MazeObs> {
        if self.is_done() {
            return self.last.clone().unwrap_or(Step {
                obs: self.obs(),
                success: false,
                violation: None,
            });
        }
        let a = self.clip(*action);
        let (from, to) = (self.pos, [self.pos[0] + a[0], self.pos[1] + a[1]]);
        let r = self.params.agent_radius;
        let wall = first_wall_contact(&self.layout, from, to, r).map(|c| (c.t, Violation::Wall));
        let obst = self
            .obstacles
            .first_contact(from, to, r)
            .map(|c| (c.t, Violation::Obstacle));
        let hit = match (wall, obst) {
            (Some(w), Some(o)) => Some(if o.0 <= w.0 { o } else { w }),
            (w, o) => w.or(o),
        };
        self.pos = match hit {
            Some((t, _)) => [from[0] + t * a[0], from[1] + t * a[1]],
            None => to,
        };
        self.steps += 1;
        self.trajectory.push(self.pos);
        let d = (self.pos[0] - self.goal[0]).hypot(self.pos[1] - self.goal[1]);
        let step = Step {
            obs: self.obs(),
            success: hit.is_none() && d <= self.params.goal_tolerance,
            violation: hit.map(|h| h.1),
        };
        self.last = Some(step.clone());
        step
    }
}

/// Positions visited by applying displacements from `start` (no walls): the states the
/// analytic model s' = s + a predicts, `actions.len() + 1` points including `start`.
pub fn positions_from_displacements(start: Point, actions: &[[f64; 2]]) -> Vec<Point> {
    let mut out = Vec::with_capacity(actions.len() + 1);
    let mut p = start;
    out.push(p);
    for a in actions {
        p = [p[0] + a[0], p[1] + a[1]];
        out.push(p);
    }
    out
}
