//! IPSO and the planner-only baseline, for any task ([`crate::cost::TaskCost`]): sample the
//! policy, predict it with the dynamics model, and when the prediction violates the obstacle
//! (Σ G > g) run CEM on w_π · C_π + w_G · G (+ a smooth margin term) from radial proposals
//! and the policy's samples (optionally also samples asked for other goals, and proposals
//! pulled towards the policy).
//! The planner baseline always runs CEM, on G alone.

use crate::alignment::{AlignmentConfig, alignment_cost};
use crate::cem::{CemConfig, cem_optimize, fit_gaussian};
use crate::controller::{Context, Controller, Decision, executed_slice};
use crate::cost::{ProposalSpec, TaskCost};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Settings of IPSO (and of the planner baseline, which ignores the alignment part).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IpsoConfig {
    /// Switch threshold g on Σ G of the policy's sample (0: any predicted violation).
    pub threshold: f64,
    /// Weight of C_π.
    pub w_align: f64,
    /// Weight of G (predicted obstacle steps).
    pub w_env: f64,
    /// Weight of the smooth obstacle-margin penalty.
    pub w_margin: f64,
    /// The alignment cost.
    pub alignment: AlignmentConfig,
    /// CEM.
    pub cem: CemConfig,
    /// Radial proposals.
    pub proposals: usize,
    /// Speeds of the radial proposals (raw units per step).
    pub speeds: Vec<f64>,
    /// Noise rounds applied to the proposals.
    pub noise_rounds: usize,
    /// Per-step noise of a round (raw units).
    pub noise_std: f64,
    /// Policy samples added to the proposals.
    pub policy_samples: usize,
    /// Policy samples asked for other targets (the task's redirected observations, e.g. the
    /// maze goal moved around the agent) added to the proposals: plausible sequences that take
    /// other routes. 0 (default): off, the proposals of the reference method. Not written
    /// when off, so records of runs made before the option existed still match.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub redirected_samples: usize,
    /// Distances of the redirected targets from the agent (task units, cycled). Not written
    /// when left at the default.
    #[serde(skip_serializing_if = "is_default_redirect")]
    pub redirect_distances: Vec<f64>,
    /// When the previous call planned too, add its plan shifted by the executed steps (the
    /// last action repeated at the end) to the proposals, so a detour can be continued.
    /// false (default): off, every replan starts afresh. Not written when off.
    #[serde(skip_serializing_if = "crate::is_false")]
    pub warm_start: bool,
    /// Pull the radial proposals towards the policy before scoring them: noise each to this
    /// level (a fraction of the training steps) and denoise it with the policy
    /// (SDEdit-style). 0 (default): off, the proposals of the reference method.
    pub project_level: f64,
    /// Pull CEM's best sequence towards the policy the same way before it is executed, and
    /// keep the pulled one unless it is predicted to hit the obstacle more often. 0 (default):
    /// off.
    pub project_plan_level: f64,
}

/// The default distances of the redirected targets (maze cells).
fn default_redirect() -> Vec<f64> {
    vec![2.0, 4.0]
}

/// True for distances equal to the default (left out of records).
fn is_default_redirect(d: &[f64]) -> bool {
    d == default_redirect().as_slice()
}

impl Default for IpsoConfig {
    fn default() -> Self {
        Self {
            threshold: 0.0,
            w_align: 1.0,
            w_env: 10.0,
            w_margin: 1.0,
            alignment: AlignmentConfig::default(),
            cem: CemConfig::default(),
            proposals: 64,
            speeds: vec![0.1, 0.15],
            noise_rounds: 3,
            noise_std: 0.03,
            policy_samples: 8,
            redirected_samples: 0,
            redirect_distances: default_redirect(),
            warm_start: false,
            project_level: 0.0,
            project_plan_level: 0.0,
        }
    }
}

impl IpsoConfig {
    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        use crate::check;
        let weight = |v: f64| v.is_finite() && v >= 0.0;
        check(
            self.threshold.is_finite(),
            "ipso.threshold",
            "must be finite",
        )?;
        check(
            weight(self.w_align),
            "ipso.w_align",
            "must be finite and >= 0",
        )?;
        check(weight(self.w_env), "ipso.w_env", "must be finite and >= 0")?;
        check(
            weight(self.w_margin),
            "ipso.w_margin",
            "must be finite and >= 0",
        )?;
        check(
            !self.speeds.is_empty() && self.speeds.iter().all(|&s| s.is_finite() && s > 0.0),
            "ipso.speeds",
            "need at least one finite speed > 0",
        )?;
        check(
            self.noise_std.is_finite() && self.noise_std >= 0.0,
            "ipso.noise_std",
            "must be finite and >= 0",
        )?;
        check(
            self.proposals >= 1,
            "ipso.proposals",
            "must be >= 1 (the planner baseline starts from the radial proposals alone)",
        )?;
        check(
            self.redirect_distances
                .iter()
                .all(|&d| d.is_finite() && d > 0.0)
                && (self.redirected_samples == 0 || !self.redirect_distances.is_empty()),
            "ipso.redirect_distances",
            "need finite distances > 0 (at least one when redirected_samples > 0)",
        )?;
        let level = |v: f64| (0.0..=1.0).contains(&v);
        check(
            level(self.project_level),
            "ipso.project_level",
            "must be in [0, 1] (0: off)",
        )?;
        check(
            level(self.project_plan_level),
            "ipso.project_plan_level",
            "must be in [0, 1] (0: off)",
        )?;
        self.alignment.validate()?;
        self.cem.validate()
    }
}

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
        crate::check(
            cfg.redirected_samples == 0 || cost.redirects(),
            "ipso.redirected_samples",
            "this task has no target in its observation to redirect (use 0)",
        )?;
        Ok(Self {
            policy,
            cost,
            cfg,
            objective,
            last_plan: None,
        })
    }

    /// The previous plan advanced by the executed steps, which the next call adds to its
    /// proposals (`warm_start`); None when off or when the last call did not plan.
    pub fn warm_plan(&self) -> Option<Vec<f32>> {
        let p = &self.policy;
        self.last_plan
            .as_ref()
            .map(|l| shift_plan(l, p.action_dim(), p.meta.action_steps))
    }

    fn plan(&self, ctx: &mut Context<'_>, policy_seqs: &[f32]) -> Result<Vec<f32>, PolicyError> {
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
        if self.objective == Objective::Ipso {
            seeds.extend(policy_seqs.chunks_exact(h * a).map(<[f32]>::to_vec));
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
                    let seqs = p.sample(&obs, 1, ctx.rng)?;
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
            env.iter()
                .zip(align)
                .map(|(e, c)| cfg.w_align * c + cfg.w_env * e.violations + cfg.w_margin * e.margin)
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
        Ok(best)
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
        let from = p.meta.obs_steps - 1;
        if self.objective == Objective::PlannerOnly {
            let best = self.plan(&mut ctx, &[])?;
            return Ok(Decision {
                actions: executed_slice(&p, &best).to_vec(),
                samples: vec![best],
                planned: true,
            });
        }
        let n = self.cfg.policy_samples.max(1);
        let seqs = p.sample(ctx.obs_history, n, ctx.rng)?;
        let first = &seqs[..p.horizon() * p.action_dim()];
        let g = self.cost.evaluate(ctx.plan_state, first, p.horizon(), from)[0].violations;
        if g <= self.cfg.threshold {
            self.last_plan = None;
            return Ok(Decision {
                actions: executed_slice(&p, first).to_vec(),
                samples: vec![first.to_vec()],
                planned: false,
            });
        }
        let best = self.plan(&mut ctx, &seqs)?;
        if self.cfg.warm_start {
            self.last_plan = Some(best.clone());
        }
        Ok(Decision {
            actions: executed_slice(&p, &best).to_vec(),
            samples: vec![first.to_vec(), best],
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
