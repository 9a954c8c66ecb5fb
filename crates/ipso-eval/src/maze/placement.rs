//! The obstacle protocol: one free cell on the policy's own predicted path within its horizon,
//! never the start or goal cell. The prediction uses a generator of its own per trial, so every
//! method faces the same obstacle.

use super::trials::{MazeTrial, trial_rng};
use ipso_envs::maze::{Cell, MazeLayout};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;

/// Steps into the prediction before which a cell is not chosen (gives the agent room to react).
const MIN_LEAD_STEPS: usize = 4;

/// The obstacle cell of `trial`, or `None` when the policy's predicted path never leaves the
/// start and goal cells.
pub fn obstacle_on_policy_path(
    layout: &MazeLayout,
    trial: &MazeTrial,
    policy: &DiffusionPolicy,
    seed: u64,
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
        {
            candidates.push((k, c));
        }
    }
    Ok(candidates
        .iter()
        .find(|(k, _)| *k >= MIN_LEAD_STEPS)
        .or(candidates.first())
        .map(|&(_, c)| c))
}
