//! What a task gives the planners: the environment cost G of raw action sequences (predicted
//! with the task's dynamics model) and the radial proposals that start CEM. The maze and
//! PushT implement [`TaskCost`]; IPSO, Planner and PHR are written once against it.

pub use crate::maze::EnvCost;
use rand_chacha::ChaCha8Rng;

/// How radial proposals are made (units of the task's raw actions).
#[derive(Debug, Clone, PartialEq)]
pub struct ProposalSpec<'a> {
    /// Number of proposals (directions spread over the circle).
    pub count: usize,
    /// Speeds, cycled over the directions (raw units per step).
    pub speeds: &'a [f64],
    /// Rounds of Gaussian perturbation, each followed by smoothing in time.
    pub noise_rounds: usize,
    /// Per-step noise of a round (raw units).
    pub noise_std: f64,
}

/// A task's environment cost and proposals.
pub trait TaskCost: Send + Sync {
    /// G and margin of raw action sequences (N, H, A) row-major, predicted from
    /// `plan_state` starting at step `from` of each sequence (the first executed step).
    fn evaluate(
        &self,
        plan_state: &[f64],
        raw: &[f32],
        horizon: usize,
        from: usize,
    ) -> Vec<EnvCost>;

    /// Radial proposals of `horizon` steps in raw units, leaving the agent's position in
    /// `plan_state`.
    fn radial_proposals(
        &self,
        plan_state: &[f64],
        spec: &ProposalSpec<'_>,
        horizon: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f32>>;
}
