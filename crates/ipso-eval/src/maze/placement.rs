//! The obstacle protocol: one free cell on the policy's own predicted path within its horizon,
//! never the start or goal cell, and never one that cuts the goal off from the start (a trial
//! no method could solve measures nothing). The prediction uses a generator of its own per
//! trial, so every method faces the same obstacle. Which path cell: drawn uniformly (the
//! protocol's reading of "a free cell on the path within the horizon"), or the nearest one (a
//! harder variant: the obstacle sits right in front of the agent).

use super::trials::{MazeTrial, draw_trial, make_trials, trial_rng};
use ipso_envs::maze::path::reachable_avoiding;
use ipso_envs::maze::{Cell, MazeLayout};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use rand::Rng;

/// Steps into the prediction before which a cell is not chosen (gives the agent room to react).
const MIN_LEAD_STEPS: usize = 4;
/// Start and goal draws tried for one trial before the protocol gives up.
const MAX_DRAWS: usize = 64;

/// Which of the predicted path's cells gets the obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Placement {
    /// A cell drawn uniformly from the path's cells within the horizon.
    Uniform,
    /// The first path cell at least a few steps ahead.
    Nearest,
}

/// The obstacle cell of `trial`, or `None` when no cell of the policy's predicted path can
/// take it (the path never leaves the start and goal cells, or every cell on it would cut
/// the goal off).
pub fn obstacle_on_policy_path(
    layout: &MazeLayout,
    trial: &MazeTrial,
    policy: &DiffusionPolicy,
    seed: u64,
    placement: Placement,
) -> Result<Option<Cell>, PolicyError> {
    let start = MazeLayout::centre(trial.start);
    let goal = MazeLayout::centre(trial.goal);
    let obs: Vec<f32> = (0..policy.meta.obs_steps)
        .flat_map(|_| [start[0], start[1], goal[0], goal[1]].map(|v| v as f32))
        .collect();
    let mut rng = trial_rng(seed ^ 0x0b57_ac1e, trial.index);
    let seq = policy.sample(&obs, 1, &mut rng)?;
    let mut p = start;
    let mut candidates = Vec::new();
    for (k, a) in seq
        .chunks_exact(2)
        .skip(policy.meta.obs_steps - 1)
        .enumerate()
    {
        p = [p[0] + a[0] as f64, p[1] + a[1] as f64];
        if let Some(c) = layout.cell_of(p)
            && layout.is_free(c)
            && c != trial.start
            && c != trial.goal
            && !candidates.iter().any(|&(_, x)| x == c)
            && reachable_avoiding(layout, trial.start, trial.goal, &[c])
        {
            candidates.push((k, c));
        }
    }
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
        (Placement::Nearest, false) => Some(pool[0]),
        (Placement::Uniform, false) => Some(pool[rng.random_range(0..pool.len())]),
    })
}

/// The `n` trials of the obstacle protocol with their obstacle cells. Trial i keeps the start
/// and goal of [`make_trials`] when its predicted path can take an obstacle; otherwise start
/// and goal are redrawn (from a generator of the trial's own) until one can.
pub fn obstacle_trials(
    layout: &MazeLayout,
    policy: &DiffusionPolicy,
    n: usize,
    seed: u64,
    placement: Placement,
) -> Result<Vec<(MazeTrial, Cell)>, PolicyError> {
    make_trials(layout, n, seed)
        .into_iter()
        .map(|first| {
            let mut redraw = trial_rng(seed ^ 0x4ed4_a5ed, first.index);
            let mut trial = first;
            for _ in 0..MAX_DRAWS {
                if let Some(c) = obstacle_on_policy_path(layout, &trial, policy, seed, placement)? {
                    return Ok((trial, c));
                }
                trial = draw_trial(layout, first.index, &mut redraw);
            }
            Err(PolicyError::Config(format!(
                "trial {}: no start and goal in {MAX_DRAWS} draws gave a path cell that can \
                 take the obstacle without cutting the goal off",
                first.index
            )))
        })
        .collect()
}
