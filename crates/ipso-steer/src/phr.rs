//! Post-hoc ranking: sample K sequences from the policy, predict each with the dynamics model
//! and execute the one of lowest Σ G (ties: the first sample).

use crate::controller::{Context, Controller, Decision, executed_slice};
use crate::cost::TaskCost;
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use std::sync::Arc;

/// The post-hoc ranking baseline, for any task cost.
pub struct PhrController<C: TaskCost> {
    policy: Arc<DiffusionPolicy>,
    cost: C,
    samples: usize,
}

impl<C: TaskCost> PhrController<C> {
    /// Rank `samples` (10 in the reference) policy samples per replan.
    pub fn new(policy: Arc<DiffusionPolicy>, cost: C, samples: usize) -> Self {
        Self {
            policy,
            cost,
            samples: samples.max(1),
        }
    }
}

/// Index of the lowest cost; the first one on ties.
pub fn argmin_first(costs: &[f64]) -> usize {
    let mut best = 0;
    for (i, &c) in costs.iter().enumerate() {
        if c < costs[best] {
            best = i;
        }
    }
    best
}

impl<C: TaskCost> Controller for PhrController<C> {
    fn name(&self) -> &str {
        "phr"
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let p = &self.policy;
        let per = p.horizon() * p.action_dim();
        let seqs = p.sample_obs(&ctx.observation(), self.samples, ctx.rng)?;
        let g: Vec<f64> = self
            .cost
            .evaluate(ctx.plan_state, &seqs, p.horizon(), p.meta.obs_steps - 1)
            .iter()
            .map(|c| c.violations)
            .collect();
        let k = argmin_first(&g);
        let chosen = &seqs[k * per..(k + 1) * per];
        Ok(Decision {
            actions: executed_slice(p, chosen).to_vec(),
            samples: seqs.chunks_exact(per).map(<[f32]>::to_vec).collect(),
            planned: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::argmin_first;

    #[test]
    fn picks_the_lowest_and_the_first_on_ties() {
        assert_eq!(argmin_first(&[3.0, 1.0, 2.0, 1.0]), 1);
        assert_eq!(argmin_first(&[0.0, 0.0]), 0);
    }
}
