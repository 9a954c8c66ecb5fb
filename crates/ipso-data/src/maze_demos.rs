//! Maze demonstrations: smooth, varied, wall-free expert paths between random free cells.
//!
//! Each demonstration picks distinct random free start and goal cells, one of the
//! near-shortest grid routes between them (shorter routes more likely), jittered waypoints
//! along it, Chaikin smoothing, and a per-demonstration speed profile from rest to rest; then
//! a few near-zero steps at the goal so that a policy trained on windows learns to stop. Every
//! step's segment is checked against the walls grown by a safety margin with the
//! environment's own collision test; a draw that fails is redrawn. Episode `i` depends only on
//! `(seed, i)` (ChaCha8 stream `i`), so a larger dataset extends a smaller one.

mod motion;
mod params;
mod store;
#[cfg(test)]
mod tests;

use ipso_envs::maze::collision::segment_hits_wall;
use ipso_envs::maze::path::near_shortest_routes;
use ipso_envs::maze::{Cell, LineStyle, MazeFigure, MazeLayout, PALETTE, Point};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use thiserror::Error;

use crate::episodes::{EpisodeError, Episodes};
pub use params::MazeDemoParams;
pub use store::{MazeDemoInfo, load_maze_demos, read_demo_info, save_maze_demos, write_demo_info};

/// Observation width of a maze step: [row, col, goal_row, goal_col].
pub const OBS_DIM: usize = 4;
/// Action width of a maze step: [d_row, d_col].
pub const ACTION_DIM: usize = 2;

/// Why demonstrations could not be generated or stored.
#[derive(Debug, Error)]
pub enum DemoError {
    /// A generator setting is out of range.
    #[error("invalid maze demonstration setting {name}: {reason}")]
    Param {
        /// Setting name.
        name: &'static str,
        /// What is allowed.
        reason: &'static str,
    },
    /// Start or goal is not a free cell, or no route joins them.
    #[error("no route from cell {0:?} to cell {1:?}")]
    NoRoute(Cell, Cell),
    /// No draw kept the wall margin (the layout is too tight for the settings).
    #[error("no wall-free motion from {0:?} to {1:?} after {2} attempts; lower wall_margin")]
    NoSafeMotion(Cell, Cell, usize),
    /// Zero episodes were asked for.
    #[error("asked for 0 episodes")]
    NoEpisodes,
    /// The episode buffer is inconsistent.
    #[error(transparent)]
    Episodes(#[from] EpisodeError),
    /// The Zarr store could not be read or written.
    #[error(transparent)]
    Zarr(#[from] crate::zarr::ZarrError),
    /// A store's arrays do not form a maze dataset.
    #[error("{store} is not a maze demonstration store: {reason}")]
    BadStore {
        /// Store path.
        store: String,
        /// What is wrong.
        reason: String,
    },
    /// The generator settings file could not be read or written.
    #[error("maze demonstration info {path}: {reason}")]
    Info {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// One expert demonstration.
#[derive(Debug, Clone, PartialEq)]
pub struct MazeDemo {
    /// The grid route followed.
    pub route: Vec<Cell>,
    /// Goal point (the goal cell's centre, moved by `goal_jitter`).
    pub goal: Point,
    /// Positions, `actions.len() + 1` of them (the first is the start).
    pub positions: Vec<Point>,
    /// Displacements, `positions[k + 1] - positions[k]`.
    pub actions: Vec<[f64; 2]>,
    /// Index of the first position within half a cell of the goal.
    pub reached_at: usize,
}

impl MazeDemo {
    /// Steps recorded (one per action).
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True when the demonstration has no step.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
}

/// One demonstration from `start` to `goal` (distinct free cells), drawn from `rng`.
pub fn generate_demo(
    layout: &MazeLayout,
    start: Cell,
    goal: Cell,
    params: &MazeDemoParams,
    rng: &mut impl Rng,
) -> Result<MazeDemo, DemoError> {
    params.validate()?;
    let routes = near_shortest_routes(layout, start, goal, params.route_slack, params.max_routes);
    if routes.is_empty() || start == goal {
        return Err(DemoError::NoRoute(start, goal));
    }
    // Shorter routes are more likely: weight 2^(-extra moves / 2).
    let shortest = routes[0].len();
    let weights: Vec<f64> = routes
        .iter()
        .map(|r| 0.5f64.powf((r.len() - shortest) as f64 / 2.0))
        .collect();
    let goal_centre = MazeLayout::centre(goal);
    for attempt in 0..params.max_attempts {
        // The second half of the attempts falls back to no jitter (the smoothed centre line).
        let jitter = if attempt < params.max_attempts.div_ceil(2) {
            1.0
        } else {
            0.0
        };
        let mut pick = rng.random::<f64>() * weights.iter().sum::<f64>();
        let route = routes
            .iter()
            .zip(&weights)
            .find(|(_, w)| {
                pick -= **w;
                pick <= 0.0
            })
            .map_or(&routes[routes.len() - 1], |(r, _)| r);
        let start_pt = jittered(MazeLayout::centre(start), params.start_jitter * jitter, rng);
        let goal_pt = jittered(goal_centre, params.goal_jitter * jitter, rng);
        let wps = motion::waypoints(route, start_pt, goal_pt, params.lateral * jitter, rng);
        let path = motion::ArcPath::new(motion::chaikin(&wps, params.smoothing));
        let profile = motion::SpeedProfile {
            cruise: rng.random_range(params.speed.0..=params.speed.1),
            max: params.max_speed,
            accel: rng.random_range(params.accel.0..=params.accel.1),
            wobble: params.wobble,
            period: rng.random_range(20.0..=60.0),
            phase: rng.random_range(0.0..std::f64::consts::TAU),
        };
        let mut positions = motion::traverse(&path, &profile);
        let n_hold = rng.random_range(params.hold_steps.0..=params.hold_steps.1);
        let last = positions[positions.len() - 1];
        positions.extend(motion::hold(last, goal_pt, n_hold, params.hold_noise, rng));
        let near_start = |p: &Point| (p[0] - start_pt[0]).hypot(p[1] - start_pt[1]) <= 1.0;
        let safe = positions.windows(2).all(|w| {
            let margin = if near_start(&w[0]) && near_start(&w[1]) {
                params.near_start_margin()
            } else {
                params.wall_margin
            };
            !segment_hits_wall(layout, w[0], w[1], margin)
        });
        if !safe {
            continue;
        }
        let actions: Vec<[f64; 2]> = positions
            .windows(2)
            .map(|w| [w[1][0] - w[0][0], w[1][1] - w[0][1]])
            .collect();
        let dist = |p: &Point| (p[0] - goal_pt[0]).hypot(p[1] - goal_pt[1]);
        let reached_at = positions
            .iter()
            .position(|p| dist(p) <= 0.5)
            .unwrap_or(positions.len() - 1);
        return Ok(MazeDemo {
            route: route.clone(),
            goal: goal_pt,
            positions,
            actions,
            reached_at,
        });
    }
    Err(DemoError::NoSafeMotion(start, goal, params.max_attempts))
}

/// `c` moved by a uniform offset of at most `j` per axis (no draw when `j` is 0).
fn jittered(c: Point, j: f64, rng: &mut impl Rng) -> Point {
    if j > 0.0 {
        [
            c[0] + rng.random_range(-j..=j),
            c[1] + rng.random_range(-j..=j),
        ]
    } else {
        c
    }
}

/// The random generator of episode `index` for `seed` (ChaCha8, stream = index).
pub fn episode_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}

/// Demonstration `index` of the dataset for `seed`: distinct random free start and goal
/// cells, then [`generate_demo`].
pub fn demo_at(
    layout: &MazeLayout,
    params: &MazeDemoParams,
    seed: u64,
    index: usize,
) -> Result<MazeDemo, DemoError> {
    let mut rng = episode_rng(seed, index);
    let free = layout.free_cells();
    let s = rng.random_range(0..free.len());
    let mut g = rng.random_range(0..free.len() - 1);
    if g >= s {
        g += 1;
    }
    generate_demo(layout, free[s], free[g], params, &mut rng)
}

/// `n` demonstrations for `seed`; `progress(done)` is called after each.
pub fn generate_maze_demos(
    layout: &MazeLayout,
    params: &MazeDemoParams,
    n: usize,
    seed: u64,
    mut progress: impl FnMut(usize),
) -> Result<Vec<MazeDemo>, DemoError> {
    params.validate()?;
    if n == 0 {
        return Err(DemoError::NoEpisodes);
    }
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        out.push(demo_at(layout, params, seed, i)?);
        progress(i + 1);
    }
    Ok(out)
}

/// Pack demonstrations into an episode buffer: obs = [row, col, goal_row, goal_col] (the
/// position before the step), action = [d_row, d_col].
pub fn demos_to_episodes(demos: &[MazeDemo]) -> Result<Episodes, DemoError> {
    let n: usize = demos.iter().map(MazeDemo::len).sum();
    let (mut obs, mut actions) = (
        Vec::with_capacity(n * OBS_DIM),
        Vec::with_capacity(n * ACTION_DIM),
    );
    let mut ends = Vec::with_capacity(demos.len());
    for d in demos {
        for (p, a) in d.positions.iter().zip(&d.actions) {
            obs.extend([p[0] as f32, p[1] as f32, d.goal[0] as f32, d.goal[1] as f32]);
            actions.extend([a[0] as f32, a[1] as f32]);
        }
        ends.push(obs.len() / OBS_DIM);
    }
    Ok(Episodes::new(OBS_DIM, ACTION_DIM, obs, actions, ends)?)
}

/// `n` demonstrations for `seed`, packed as an episode buffer.
pub fn generate_maze_episodes(
    layout: &MazeLayout,
    params: &MazeDemoParams,
    n: usize,
    seed: u64,
) -> Result<Episodes, DemoError> {
    demos_to_episodes(&generate_maze_demos(layout, params, n, seed, |_| {})?)
}

/// A picture of demonstrations, each in its own palette colour with its start and goal.
pub fn demo_figure<'a>(layout: &'a MazeLayout, demos: &[MazeDemo]) -> MazeFigure<'a> {
    let mut fig = MazeFigure::new(layout);
    for (i, d) in demos.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let style = LineStyle {
            color,
            width: 0.06,
            alpha: 0.9,
        };
        fig = fig
            .path_styled(&d.positions, style)
            .start_colored(d.positions[0], color)
            .goal_colored(d.goal, color);
    }
    fig
}
