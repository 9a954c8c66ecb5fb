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

    /// Raw observation histories like `obs_history` (To · obs_dim) that ask the policy for other
    /// targets, `count` of them, so that its samples explore other routes (maze: the goal moved
    /// to points at the given distances around the agent, in directions spread over the circle).
    /// Empty (the default): the task has no target in its observation. A task that implements
    /// it also answers true to [`TaskCost::redirects`].
    fn redirected_observations(
        &self,
        obs_history: &[f32],
        plan_state: &[f64],
        count: usize,
        distances: &[f64],
        rng: &mut ChaCha8Rng,
    ) -> Vec<f32> {
        let _ = (obs_history, plan_state, count, distances, rng);
        Vec::new()
    }

    /// `obs_history` asking for the same target as `redirected` (one history of
    /// [`TaskCost::redirected_observations`], made from the history `made_from`), or None once
    /// the agent in `plan_state` has reached that target (and always None, the default, for
    /// tasks that do not redirect).
    fn keep_target(
        &self,
        obs_history: &[f32],
        plan_state: &[f64],
        redirected: &[f32],
        made_from: &[f32],
    ) -> Option<Vec<f32>> {
        let _ = (obs_history, plan_state, redirected, made_from);
        None
    }

    /// Map `seq` (H, A raw), a policy sample drawn for the redirected history `redirected`,
    /// back into the frame of the real history `obs_history` (PushT: the targets shifted back
    /// by the shift of the observation). The default leaves it as it is: a task whose
    /// redirection only changes the target (the maze goal) samples real actions already.
    fn unredirect(&self, obs_history: &[f32], redirected: &[f32], seq: &mut [f32]) {
        let _ = (obs_history, redirected, seq);
    }

    /// Whether [`TaskCost::evaluate`] reports the goal distance ([`EnvCost::goal`]); false
    /// (the default): it stays 0, and IPSO refuses `w_goal > 0`.
    fn has_goal(&self) -> bool {
        false
    }

    /// Whether [`TaskCost::redirected_observations`] gives anything (false, the default: the
    /// task has no target to move, and IPSO refuses `redirected_samples > 0`).
    fn redirects(&self) -> bool {
        false
    }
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
