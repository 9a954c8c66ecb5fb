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
    /// Index of the first executed step (To − 1): target proposals hold the agent's position
    /// before it and march from there.
    pub from: usize,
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

    /// The task's goal mover for the `redirected_samples` extension
    /// ([`crate::extensions::redirect::Retarget`]); None (the default): the task has no goal in
    /// its observation, and IPSO refuses the extension.
    fn retarget(&self) -> Option<std::sync::Arc<dyn crate::extensions::redirect::Retarget>> {
        None
    }

    /// Whether [`TaskCost::evaluate`] reports the goal distance ([`EnvCost::goal`]); false
    /// (the default): it stays 0, and IPSO refuses the extensions that use the goal.
    fn has_goal(&self) -> bool {
        false
    }
}

/// The part of each sequence of `raw` (N, H, A) from step `from` on, (N, H − from, A): what a
/// dynamics model predicts from (one allocation of the exact size).
pub fn executed_tails(raw: &[f32], horizon: usize, action_dim: usize, from: usize) -> Vec<f32> {
    let per = horizon * action_dim;
    let n = raw.len() / per.max(1);
    let mut tail = Vec::with_capacity(n * (horizon - from) * action_dim);
    for s in raw.chunks_exact(per) {
        tail.extend_from_slice(&s[from * action_dim..]);
    }
    tail
}

/// Radial proposals for tasks whose actions are target positions (PushT): the radial
/// displacement proposals of [`crate::maze::radial_proposals`], accumulated from the agent's
/// position `from` starting at the first executed step `spec.from`, so the executed targets
/// march outward from the agent at the given speeds.
pub fn radial_targets(
    from: [f64; 2],
    spec: &ProposalSpec<'_>,
    horizon: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<f32>> {
    crate::maze::radial_proposals(
        spec.count,
        horizon,
        spec.speeds,
        spec.noise_rounds,
        spec.noise_std,
        rng,
    )
    .into_iter()
    .map(|d| {
        let mut p = from;
        d.chunks_exact(2)
            .enumerate()
            .flat_map(|(k, s)| {
                if k >= spec.from {
                    p = [p[0] + s[0] as f64, p[1] + s[1] as f64];
                }
                [p[0] as f32, p[1] as f32]
            })
            .collect()
    })
    .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn radial_targets_march_outward_from_the_agent() {
        let spec = ProposalSpec {
            count: 8,
            speeds: &[10.0],
            noise_rounds: 0,
            noise_std: 0.0,
            from: 1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let t = radial_targets([200.0, 300.0], &spec, 5, &mut rng);
        assert_eq!(t.len(), 8);
        for seq in &t {
            for (k, p) in seq.chunks_exact(2).enumerate() {
                // Step 0 is in the past (held at the agent); the first executed step is one
                // speed away, then one more per step.
                let r = (p[0] as f64 - 200.0).hypot(p[1] as f64 - 300.0);
                assert!((r - 10.0 * k as f64).abs() < 1e-3, "step {k}: {r}");
            }
        }
    }
}
