//! IPSO's search: radial proposals (and the policy's draws, and the extensions' proposals)
//! scored by the composed objective; the best `elites` of them start CEM, as its first elites
//! and as the mean and spread of its first Gaussian.

use super::{IpsoController, Objective};
use crate::alignment::alignment_cost;
use crate::cem::{cem_optimize, fit_gaussian};
use crate::controller::Context;
use crate::cost::{ProposalSpec, TaskCost};
use crate::extensions::Replan;
use crate::phases::{Phase, timed};
use ipso_policy::error::PolicyError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

impl<C: TaskCost> IpsoController<C> {
    /// CEM's plan (raw, H × A) for the replan `ctx`, given the policy's condition `cond`
    /// ([`ipso_policy::DiffusionPolicy::condition`] of the replan's observation) and its draws
    /// `draws` (raw, N × H × A); both empty for the planner baseline, which reads neither.
    pub(super) fn plan(
        &mut self,
        ctx: Context<'_>,
        cond: &[f32],
        draws: &[f32],
    ) -> Result<Vec<f32>, PolicyError> {
        let p = self.policy.clone();
        let (h, a) = (p.horizon(), p.action_dim());
        let from = p.meta.obs_steps - 1;
        let spec = ProposalSpec {
            count: self.cfg.proposals,
            speeds: &self.cfg.speeds,
            noise_rounds: self.cfg.noise_rounds,
            noise_std: self.cfg.noise_std,
            from,
        };
        let mut seeds = self
            .cost
            .radial_proposals(ctx.plan_state, &spec, h, ctx.rng);
        let at = Replan {
            policy: &p,
            obs_history: ctx.obs_history,
            frames: ctx.frames,
            plan_state: ctx.plan_state,
            draws,
        };
        // Where each extension's proposals sit in `seeds`.
        let mut ranges = Vec::new();
        if self.objective == Objective::Ipso {
            seeds.extend(draws.chunks_exact(h * a).map(<[f32]>::to_vec));
            for s in self.sources.iter_mut() {
                let start = seeds.len();
                seeds.extend(s.propose(&at, ctx.rng)?);
                ranges.push(start..seeds.len());
            }
        }
        for s in seeds.iter_mut() {
            p.normalize_actions(s);
        }
        let cfg = &self.cfg;
        let objective = self.objective;
        let cost = &self.cost;
        let w_goal = match objective {
            Objective::Ipso => cfg.extensions.w_goal,
            Objective::PlannerOnly => 0.0,
        };
        let mut rng = ChaCha8Rng::from_rng(&mut *ctx.rng);
        let mut score = |pop: &[f32]| -> Vec<f64> {
            let mut raw = pop.to_vec();
            p.unnormalize_actions(&mut raw);
            let env = timed(Phase::EnvCost, || {
                cost.evaluate(ctx.plan_state, &raw, h, from)
            });
            let align = match objective {
                Objective::Ipso => timed(Phase::Alignment, || {
                    alignment_cost(&p, cond, pop, &cfg.alignment, &mut rng)
                }),
                Objective::PlannerOnly => vec![0.0; env.len()],
            };
            env.iter()
                .zip(align)
                .map(|(e, c)| {
                    cfg.w_align * c
                        + cfg.w_env * e.violations
                        + cfg.w_margin * e.margin
                        + w_goal * e.goal
                })
                .collect()
        };
        // The best proposals start CEM: their mean and spread, and themselves in the first
        // population (keeps CEM from settling between modes).
        let flat: Vec<f32> = seeds.iter().flatten().copied().collect();
        let costs = score(&flat);
        let mut order: Vec<usize> = (0..seeds.len()).collect();
        order.sort_by(|&x, &y| costs[x].total_cmp(&costs[y]));
        let elites: Vec<Vec<f32>> = order
            .iter()
            .take(cfg.cem.elites.max(1))
            .map(|&i| seeds[i].clone())
            .collect();
        let (mean, std) = fit_gaussian(&elites, cfg.cem.min_std);
        let result = cem_optimize(&cfg.cem, mean, std, &elites, &mut score, ctx.rng);
        let mut best = result.best;
        // Tell each extension whether CEM returned one of its proposals unchanged.
        for (s, range) in self.sources.iter_mut().zip(ranges) {
            let which = result
                .best_is_seed
                .then(|| seeds[range].iter().position(|x| *x == best))
                .flatten();
            s.chosen(&at, which);
        }
        p.unnormalize_actions(&mut best);
        self.last_elites = result.elites;
        for e in self.last_elites.iter_mut() {
            p.unnormalize_actions(e);
        }
        Ok(best)
    }
}
