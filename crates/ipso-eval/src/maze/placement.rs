//! The obstacle protocols. `horizon` (the paper's reading, "placed in an empty grid space
//! within the planning horizon of the policy"): a free cell drawn uniformly from those the
//! agent reaches along free cells within one planning horizon of the start — H predicted steps
//! at the demonstrations' mean cruise speed, [`HORIZON_SPEED`], rounded to grid moves (4 on the
//! shipped policy: 31 × 0.14 = 4.3). `policy-path`: a cell of the policy's own predicted path
//! within its horizon, drawn uniformly; `policy-path-nearest`: its first such cell a few steps
//! ahead (harder: the obstacle sits right in front of the agent). Never the start or goal cell,
//! never one that cuts the goal off from the start (a trial no method could solve measures
//! nothing). Every trial records whether its cell lies on the policy's unobstructed predicted
//! path (`blocks_policy`). The prediction uses a generator of its own per trial, so every
//! method faces the same obstacle.

use super::trials::{MazeTrial, draw_trial, make_trials, trial_rng};
use ipso_envs::maze::path::{bfs_distances, reachable_avoiding};
use ipso_envs::maze::{Cell, MazeLayout};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use rand::Rng;

/// Steps into the prediction before which a cell is not chosen (gives the agent room to react).
const MIN_LEAD_STEPS: usize = 4;
/// Start and goal draws tried for one trial before the protocol gives up.
const MAX_DRAWS: usize = 64;

/// The demonstrations' mean cruise speed, cells per step (the generator draws each
/// demonstration's cruise speed uniformly from 0.10–0.18): with the policy's predicted steps
/// it turns one planning horizon into grid moves for the `horizon` protocol.
pub const HORIZON_SPEED: f64 = 0.14;

/// Which cell gets the obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// A free cell drawn uniformly from those within `moves` 4-connected grid moves of the
    /// start along free cells (the paper's reading; see [`horizon_moves`]).
    Horizon {
        /// Grid moves of one planning horizon.
        moves: usize,
    },
    /// A cell drawn uniformly from the policy's predicted path cells within the horizon.
    Uniform,
    /// The first path cell at least a few steps ahead.
    Nearest,
}

impl Placement {
    /// The placement named `name` (`horizon`, `policy-path`, `policy-path-nearest`) for
    /// `policy`, or `None` for another name.
    pub fn named(name: &str, policy: &DiffusionPolicy) -> Option<Self> {
        match name {
            "horizon" => Some(Self::Horizon {
                moves: horizon_moves(policy),
            }),
            "policy-path" => Some(Self::Uniform),
            "policy-path-nearest" => Some(Self::Nearest),
            _ => None,
        }
    }
}

/// One planning horizon of `policy` in grid moves: its predicted steps (from the current one
/// to the end of the sequence) at [`HORIZON_SPEED`], rounded.
pub fn horizon_moves(policy: &DiffusionPolicy) -> usize {
    let steps = policy.horizon() + 1 - policy.meta.obs_steps.min(policy.horizon());
    (steps as f64 * HORIZON_SPEED).round() as usize
}

/// A trial of an obstacle protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlacedTrial {
    /// Start and goal.
    pub trial: MazeTrial,
    /// The obstacle cell.
    pub cell: Cell,
    /// Whether the cell lies on the policy's unobstructed predicted path from the start (always
    /// true for the path placements).
    pub blocks_policy: bool,
}

/// The obstacle cell of `trial` and whether it blocks the policy's predicted path, or `None`
/// when no cell can take it (the path never leaves the start and goal cells, no cell lies
/// within the horizon, or every candidate would cut the goal off).
pub fn obstacle_cell(
    layout: &MazeLayout,
    trial: &MazeTrial,
    policy: &DiffusionPolicy,
    seed: u64,
    placement: Placement,
) -> Result<Option<(Cell, bool)>, PolicyError> {
    let start = MazeLayout::centre(trial.start);
    let goal = MazeLayout::centre(trial.goal);
    let obs: Vec<f32> = (0..policy.meta.obs_steps)
        .flat_map(|_| [start[0], start[1], goal[0], goal[1]].map(|v| v as f32))
        .collect();
    let mut rng = trial_rng(seed ^ 0x0b57_ac1e, trial.index);
    let seq = policy.sample(&obs, 1, &mut rng)?;
    let may_take = |c: Cell| {
        layout.is_free(c)
            && c != trial.start
            && c != trial.goal
            && reachable_avoiding(layout, trial.start, trial.goal, &[c])
    };
    // The predicted path's cells in order, with the step each is first entered at.
    let mut p = start;
    let mut path: Vec<(usize, Cell)> = Vec::new();
    for (k, a) in seq
        .chunks_exact(2)
        .skip(policy.meta.obs_steps - 1)
        .enumerate()
    {
        p = [p[0] + a[0] as f64, p[1] + a[1] as f64];
        if let Some(c) = layout.cell_of(p)
            && !path.iter().any(|&(_, x)| x == c)
        {
            path.push((k, c));
        }
    }
    if let Placement::Horizon { moves } = placement {
        let dist = bfs_distances(layout, trial.start);
        let pool: Vec<Cell> = layout
            .free_cells()
            .into_iter()
            .filter(|c| dist[c.0 * layout.cols() + c.1].is_some_and(|d| d <= moves))
            .filter(|&c| may_take(c))
            .collect();
        if pool.is_empty() {
            return Ok(None);
        }
        let cell = pool[rng.random_range(0..pool.len())];
        return Ok(Some((cell, path.iter().any(|&(_, c)| c == cell))));
    }
    let candidates: Vec<(usize, Cell)> = path.into_iter().filter(|&(_, c)| may_take(c)).collect();
    let ahead: Vec<Cell> = candidates
        .iter()
        .filter(|(k, _)| *k >= MIN_LEAD_STEPS)
        .map(|&(_, c)| c)
        .collect();
    let pool = if ahead.is_empty() {
        candidates.iter().map(|&(_, c)| c).collect()
    } else {
        ahead
    };
    Ok(match (placement, pool.is_empty()) {
        (_, true) => None,
        (Placement::Nearest, false) => Some((pool[0], true)),
        (_, false) => Some((pool[rng.random_range(0..pool.len())], true)),
    })
}

/// The `n` trials of an obstacle protocol with their obstacle cells. Trial i keeps the start
/// and goal of [`make_trials`] when a cell can take the obstacle; otherwise start and goal are
/// redrawn (from a generator of the trial's own) until one can.
pub fn placed_trials(
    layout: &MazeLayout,
    policy: &DiffusionPolicy,
    n: usize,
    seed: u64,
    placement: Placement,
) -> Result<Vec<PlacedTrial>, PolicyError> {
    make_trials(layout, n, seed)
        .into_iter()
        .map(|first| {
            let mut redraw = trial_rng(seed ^ 0x4ed4_a5ed, first.index);
            let mut trial = first;
            for _ in 0..MAX_DRAWS {
                if let Some((cell, blocks_policy)) =
                    obstacle_cell(layout, &trial, policy, seed, placement)?
                {
                    return Ok(PlacedTrial {
                        trial,
                        cell,
                        blocks_policy,
                    });
                }
                trial = draw_trial(layout, first.index, &mut redraw);
            }
            Err(PolicyError::Config(format!(
                "trial {}: no start and goal in {MAX_DRAWS} draws gave a cell that can take \
                 the obstacle without cutting the goal off",
                first.index
            )))
        })
        .collect()
}

/// [`placed_trials`] as (trial, obstacle cell) pairs.
pub fn obstacle_trials(
    layout: &MazeLayout,
    policy: &DiffusionPolicy,
    n: usize,
    seed: u64,
    placement: Placement,
) -> Result<Vec<(MazeTrial, Cell)>, PolicyError> {
    Ok(placed_trials(layout, policy, n, seed, placement)?
        .into_iter()
        .map(|t| (t.trial, t.cell))
        .collect())
}
