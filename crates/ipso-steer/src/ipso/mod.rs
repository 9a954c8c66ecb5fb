//! IPSO and the planner-only baseline, for any task ([`crate::cost::TaskCost`]): sample the
//! policy, predict it with the dynamics model, and when the prediction violates the obstacle
//! (Σ G > g) run CEM on w_π · C_π + w_G · G (+ a smooth margin term, and optionally the
//! distance from the task's goal, `w_goal`) from radial proposals
//! and the policy's samples (optionally also samples asked for other goals, and proposals
//! pulled towards the policy, and perturbed copies of the policy samples: `samples.rs`).
//! The planner baseline always runs CEM, on G alone.

mod config;
mod samples;

pub use config::{IpsoConfig, SamplePick};
pub use samples::{medoid_costs, random_walk_variant};

use crate::alignment::alignment_cost;
use crate::cem::{cem_optimize, fit_gaussian};
use crate::controller::{Context, Controller, Decision, executed_slice};
use crate::cost::{ProposalSpec, TaskCost};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// Which objective CEM minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// C_π + G: IPSO.
    Ipso,
    /// G only: the planner baseline.
    PlannerOnly,
}

/// IPSO (or the planner baseline), for any task cost.
pub struct IpsoController<C: TaskCost> {
    policy: Arc<DiffusionPolicy>,
    cost: C,
    cfg: IpsoConfig,
    objective: Objective,
    /// The previous call's plan (raw), when that call planned and `warm_start` is on.
    last_plan: Option<Vec<f32>>,
    /// The redirected observation history whose sample the planner chose, the real history
    /// it was made from, and how many more replans may follow its target (`commit_replans`).
    committed: Option<(Vec<f32>, Vec<f32>, usize)>,
}

/// `plan` (H, A) advanced by `steps` time steps: its tail first, the last action repeated.
pub fn shift_plan(plan: &[f32], action_dim: usize, steps: usize) -> Vec<f32> {
    let h = plan.len() / action_dim.max(1);
    let k = steps.min(h);
    let mut out = plan[k * action_dim..].to_vec();
    let last = plan[plan.len() - action_dim..].to_vec();
    for _ in 0..k {
        out.extend_from_slice(&last);
    }
    out
}

impl<C: TaskCost> IpsoController<C> {
    /// Build a controller for `objective`; refuses settings that fail
    /// [`IpsoConfig::validate`] or that the task cannot serve (`redirected_samples` for a task
    /// without [`TaskCost::redirects`]), with a message naming the setting.
    pub fn new(
        policy: Arc<DiffusionPolicy>,
        cost: C,
        cfg: IpsoConfig,
        objective: Objective,
    ) -> Result<Self, String> {
        cfg.validate()?;
        // The controller's own copy of the policy executes `action_steps` per call; the
        // policy's check names the room its horizon leaves.
        let policy = match cfg.action_steps {
            0 => policy,
            k => Arc::new(
                (*policy)
                    .clone()
                    .with_action_steps(k)
                    .map_err(|e| format!("ipso.action_steps: {e}; 0 keeps the policy's own"))?,
            ),
        };
        crate::check(
            cfg.plan_steps <= policy.meta.action_steps,
            "ipso.plan_steps",
            &format!(
                "must be at most the executed action_steps ({}), or 0 for all of them",
                policy.meta.action_steps
            ),
        )?;
        crate::check(
            cfg.redirected_samples == 0 || cost.redirects(),
            "ipso.redirected_samples",
            "this task has no target in its observation to redirect (use 0)",
        )?;
        crate::check(
            !cfg.sample_pick.uses_goal() || cost.has_goal(),
            "ipso.sample_pick",
            "\"goal\", \"goal_margin\" and \"finish\" need a task cost that reports the goal \
             distance (use \"first\")",
        )?;
        crate::check(
            cfg.w_goal == 0.0 || cost.has_goal(),
            "ipso.w_goal",
            "this task cost reports no goal distance (use 0)",
        )?;
        Ok(Self {
            policy,
            cost,
            cfg,
            objective,
            last_plan: None,
            committed: None,
        })
    }

    /// The previous plan advanced by the executed steps, which the next call adds to its
    /// proposals (`warm_start`); None when off or when the last call did not plan.
    pub fn warm_plan(&self) -> Option<Vec<f32>> {
        let p = &self.policy;
        self.last_plan
            .as_ref()
            .map(|l| shift_plan(l, p.action_dim(), self.plan_steps()))
    }

    /// Steps of a planned sequence that a call executes (`plan_steps`, or all of the
    /// policy's `action_steps`).
    fn plan_steps(&self) -> usize {
        match self.cfg.plan_steps {
            0 => self.policy.meta.action_steps,
            k => k,
        }
    }

    /// The executed part of a planned sequence (raw): its first [`Self::plan_steps`] steps
    /// from the first executed one.
    fn planned_actions(&self, plan: &[f32]) -> Vec<f32> {
        let n = self.plan_steps() * self.policy.action_dim();
        executed_slice(&self.policy, plan)[..n].to_vec()
    }

    /// The committed redirected observation history and the replans it may still be followed
    /// for (`commit_replans`), if the last planned call chose a redirected sample.
    pub fn committed(&self) -> Option<(&[f32], usize)> {
        self.committed.as_ref().map(|(o, _, n)| (o.as_slice(), *n))
    }

    /// With a committed target (`commit_replans`): a policy sample asked for it, executed when
    /// it is predicted free of the obstacle. None (and the commitment dropped) once the target
    /// is reached, the replans are used up, or the sample would hit the obstacle.
    fn follow_committed(&mut self, ctx: &mut Context<'_>) -> Result<Option<Decision>, PolicyError> {
        let Some((target, made_from, left)) = self.committed.take() else {
            return Ok(None);
        };
        let Some(obs) = self
            .cost
            .keep_target(ctx.obs_history, ctx.plan_state, &target, &made_from)
            .filter(|_| left > 0)
        else {
            return Ok(None);
        };
        let p = self.policy.clone();
        // Its draws are in the redirected frame, where the goal distance means nothing: a
        // goal pick takes the first.
        let pick = self.cfg.sample_pick;
        let n = if pick == SamplePick::First || pick.uses_goal() {
            1
        } else {
            self.cfg.policy_samples
        };
        let seqs = p.sample(&obs, n, ctx.rng)?;
        let mut seq = self
            .pick_sample(&obs, ctx.plan_state, &seqs, ctx.rng)?
            .to_vec();
        self.cost.unredirect(ctx.obs_history, &obs, &mut seq);
        if self.violations(ctx.plan_state, &seq, 0)[0] > self.cfg.threshold {
            return Ok(None);
        }
        self.committed = Some((target, made_from, left - 1));
        self.last_plan = None;
        Ok(Some(Decision {
            actions: executed_slice(&p, &seq).to_vec(),
            samples: vec![seq],
            planned: false,
        }))
    }

    /// CEM's plan (raw), and the redirected observation history whose sample it is, if any.
    fn plan(
        &self,
        ctx: &mut Context<'_>,
        policy_seqs: &[f32],
    ) -> Result<(Vec<f32>, Option<Vec<f32>>), PolicyError> {
        let p = &self.policy;
        let (h, a) = (p.horizon(), p.action_dim());
        let from = p.meta.obs_steps - 1;
        let cond = p.normalize_obs(ctx.obs_history)?;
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
        // Indices of the redirected samples in `seeds`, and their observation histories.
        let mut redirected = (0, Vec::new());
        if self.objective == Objective::Ipso {
            seeds.extend(policy_seqs.chunks_exact(h * a).map(<[f32]>::to_vec));
            for seq in policy_seqs.chunks_exact(h * a) {
                for _ in 0..self.cfg.policy_variants {
                    seeds.push(random_walk_variant(
                        seq,
                        a,
                        from,
                        self.cfg.variant_std,
                        ctx.rng,
                    ));
                }
            }
            seeds.extend(self.warm_plan());
            if self.cfg.redirected_samples > 0 {
                let obs = self.cost.redirected_observations(
                    ctx.obs_history,
                    ctx.plan_state,
                    self.cfg.redirected_samples,
                    &self.cfg.redirect_distances,
                    ctx.rng,
                );
                if !obs.is_empty() {
                    let mut seqs = p.sample(&obs, 1, ctx.rng)?;
                    let histories = obs.chunks_exact(ctx.obs_history.len());
                    for (seq, o) in seqs.chunks_exact_mut(h * a).zip(histories) {
                        self.cost.unredirect(ctx.obs_history, o, seq);
                    }
                    redirected = (seeds.len(), obs);
                    seeds.extend(seqs.chunks_exact(h * a).map(<[f32]>::to_vec));
                }
            }
        }
        for s in seeds.iter_mut() {
            p.normalize_actions(s);
        }
        if self.cfg.project_level > 0.0 && self.objective == Objective::Ipso {
            let radial = spec.count.min(seeds.len());
            let flat: Vec<f32> = seeds[..radial].iter().flatten().copied().collect();
            let projected = p.denoise_from_level(&flat, &cond, self.cfg.project_level, ctx.rng);
            for (s, q) in seeds.iter_mut().zip(projected.chunks_exact(h * a)) {
                s.copy_from_slice(q);
            }
        }
        let cfg = &self.cfg;
        let objective = self.objective;
        let mut rng = ChaCha8Rng::from_rng(&mut *ctx.rng);
        let mut score = |pop: &[f32]| -> Vec<f64> {
            let mut raw = pop.to_vec();
            p.unnormalize_actions(&mut raw);
            let env = self.cost.evaluate(ctx.plan_state, &raw, h, from);
            let align = match objective {
                Objective::Ipso => alignment_cost(p, &cond, pop, &cfg.alignment, &mut rng),
                Objective::PlannerOnly => vec![0.0; env.len()],
            };
            let w_goal = match objective {
                Objective::Ipso => cfg.w_goal,
                Objective::PlannerOnly => 0.0,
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
        let result = cem_optimize(&cfg.cem, a, mean, std, &elites, &mut score, ctx.rng);
        let mut best = result.best;
        let (start, obs) = &redirected;
        let chosen = obs
            .chunks_exact(ctx.obs_history.len())
            .zip(&seeds[*start..])
            .find(|(_, seed)| result.best_is_seed && **seed == best)
            .map(|(o, _)| o.to_vec());
        if cfg.project_plan_level > 0.0 && objective == Objective::Ipso {
            let pulled = p.denoise_from_level(&best, &cond, cfg.project_plan_level, ctx.rng);
            let mut both = best.clone();
            both.extend_from_slice(&pulled);
            p.unnormalize_actions(&mut both);
            let g = self.cost.evaluate(ctx.plan_state, &both, h, from);
            if g[1].violations <= g[0].violations {
                best = pulled;
            }
        }
        p.unnormalize_actions(&mut best);
        Ok((best, chosen))
    }
}

impl<C: TaskCost> Controller for IpsoController<C> {
    fn name(&self) -> &str {
        match self.objective {
            Objective::Ipso => "ipso",
            Objective::PlannerOnly => "planner",
        }
    }

    fn decide(&mut self, mut ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let p = self.policy.clone();
        if self.objective == Objective::PlannerOnly {
            let (best, _) = self.plan(&mut ctx, &[])?;
            return Ok(Decision {
                actions: self.planned_actions(&best),
                samples: vec![best],
                planned: true,
            });
        }
        if let Some(d) = self.follow_committed(&mut ctx)? {
            return Ok(d);
        }
        let n = self.cfg.policy_samples;
        let lazy = self.cfg.lazy_draws && n > 1;
        let mut seqs = p.sample(ctx.obs_history, if lazy { 1 } else { n }, ctx.rng)?;
        let first = self
            .pick_sample(ctx.obs_history, ctx.plan_state, &seqs, ctx.rng)?
            .to_vec();
        let steps = self.cfg.switch_steps;
        let violates = self.violations(ctx.plan_state, &first, steps)[0] > self.cfg.threshold;
        if violates && lazy {
            seqs.extend(p.sample(ctx.obs_history, n - 1, ctx.rng)?);
        }
        let free = if !violates {
            Some(first.as_slice())
        } else if self.cfg.free_draws {
            let per = p.horizon() * p.action_dim();
            let g = self.violations(ctx.plan_state, &seqs, steps);
            g.iter()
                .position(|&v| v <= self.cfg.threshold)
                .map(|k| &seqs[k * per..(k + 1) * per])
        } else {
            None
        };
        if let Some(seq) = free {
            self.last_plan = None;
            return Ok(Decision {
                actions: executed_slice(&p, seq).to_vec(),
                samples: vec![seq.to_vec()],
                planned: false,
            });
        }
        let (best, chosen) = self.plan(&mut ctx, &seqs)?;
        self.committed = chosen
            .filter(|_| self.cfg.commit_replans > 0)
            .map(|obs| (obs, ctx.obs_history.to_vec(), self.cfg.commit_replans));
        if self.cfg.warm_start {
            self.last_plan = Some(best.clone());
        }
        Ok(Decision {
            actions: self.planned_actions(&best),
            samples: vec![first, best],
            planned: true,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shifted_plan_starts_with_its_tail_and_repeats_the_last_action() {
        // Four steps of two values: (0,1) (2,3) (4,5) (6,7), advanced by 3 steps.
        let plan = [0.0f32, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        assert_eq!(
            shift_plan(&plan, 2, 3),
            [6.0, 7.0, 6.0, 7.0, 6.0, 7.0, 6.0, 7.0]
        );
        assert_eq!(shift_plan(&plan, 2, 0), plan);
        assert_eq!(
            shift_plan(&plan, 2, 9),
            [6.0, 7.0, 6.0, 7.0, 6.0, 7.0, 6.0, 7.0]
        );
    }
}
