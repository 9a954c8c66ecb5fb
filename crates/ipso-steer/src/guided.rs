//! Classifier guidance (after Motion Planning Diffusion): during the last denoising steps, and
//! a few extra noise-free steps at the end, push the sample down the gradient of the obstacle
//! cost Σ_t relu(margin − sdf(x_t)) on the predicted positions. The gradient is analytic,
//! clipped per waypoint to norm ≤ 1 in world units, and mapped into the policy's normalised
//! space. Each task says how positions follow from its actions ([`GuidanceCost`]): the maze
//! chains the sdf gradient through the cumulative sum of displacements; PushT's actions are the
//! agent's target positions, which the PD-controlled agent tracks closely, so the gradient is
//! taken at the targets.

use crate::controller::{Context, Controller, Decision, executed_slice};
use ipso_envs::maze::ObstacleSet;
use ipso_envs::pusht::Obstacle;
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_policy::schedule::randn;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Guidance settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidedConfig {
    /// Fraction of the denoising steps, at the end, that are guided.
    pub guided_fraction: f64,
    /// Gradient steps per guided denoising step.
    pub grad_steps: usize,
    /// Extra noise-free guidance rounds at t = 0.
    pub final_rounds: usize,
    /// Step size in world units (maze cells, PushT pixels) per unit of the clipped gradient;
    /// mapped into the policy's normalised space through the action normaliser.
    pub step_size: f64,
    /// Margin of the collision cost (cells).
    pub margin: f64,
}

impl Default for GuidedConfig {
    fn default() -> Self {
        Self {
            guided_fraction: 0.25,
            grad_steps: 5,
            final_rounds: 2,
            step_size: 0.002,
            margin: 0.3,
        }
    }
}

impl GuidedConfig {
    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        use crate::check;
        check(
            (0.0..=1.0).contains(&self.guided_fraction),
            "guided.guided_fraction",
            "must be in [0, 1]",
        )?;
        check(
            self.step_size.is_finite() && self.step_size >= 0.0,
            "guided.step_size",
            "must be finite and >= 0",
        )?;
        check(
            self.margin.is_finite() && self.margin >= 0.0,
            "guided.margin",
            "must be finite and >= 0",
        )
    }
}

/// Gradient of Σ_t relu(margin − sdf(p_t)) with respect to the raw displacements of `seq`
/// (H, 2) from step `from`, positions p_t = pos + Σ_{k ≤ t} a_k; per-waypoint clipped to norm 1.
pub fn collision_grad(
    obstacles: &ObstacleSet,
    pos: [f64; 2],
    seq: &[f32],
    from: usize,
    margin: f64,
) -> Vec<f64> {
    let h = seq.len() / 2;
    let mut p = pos;
    let mut dp = vec![[0.0f64; 2]; h];
    for t in from..h {
        p = [p[0] + seq[2 * t] as f64, p[1] + seq[2 * t + 1] as f64];
        let (d, g) = obstacles.signed_distance_grad(p);
        if d.is_finite() && d < margin {
            dp[t] = [-g[0], -g[1]];
        }
    }
    // d cost / d a_k = Σ_{t ≥ k} d cost / d p_t (reverse cumulative sum).
    let mut out = vec![0.0f64; 2 * h];
    let mut acc = [0.0f64; 2];
    for k in (from..h).rev() {
        acc = [acc[0] + dp[k][0], acc[1] + dp[k][1]];
        let n = acc[0].hypot(acc[1]);
        let s = if n > 1.0 { 1.0 / n } else { 1.0 };
        out[2 * k] = acc[0] * s;
        out[2 * k + 1] = acc[1] * s;
    }
    out
}

/// The gradient guidance follows, per task.
pub trait GuidanceCost: Send + Sync {
    /// Gradient of Σ_t relu(margin − sdf(p_t)) with respect to the raw actions `seq` (H, A)
    /// from step `from`, per-waypoint clipped to norm ≤ 1.
    fn collision_grad(&self, plan_state: &[f64], seq: &[f32], from: usize, margin: f64)
    -> Vec<f64>;
}

impl GuidanceCost for ObstacleSet {
    fn collision_grad(
        &self,
        plan_state: &[f64],
        seq: &[f32],
        from: usize,
        margin: f64,
    ) -> Vec<f64> {
        collision_grad(self, [plan_state[0], plan_state[1]], seq, from, margin)
    }
}

/// PushT obstacles: the agent tracks its target positions, so the cost is taken at them.
#[derive(Debug, Clone, PartialEq)]
pub struct TargetGuidance {
    /// The obstacle discs.
    pub obstacles: Vec<Obstacle>,
    /// Agent radius (px); the margin is measured from the agent's edge.
    pub agent_radius: f64,
}

impl GuidanceCost for TargetGuidance {
    fn collision_grad(
        &self,
        _plan_state: &[f64],
        seq: &[f32],
        from: usize,
        margin: f64,
    ) -> Vec<f64> {
        let mut out = vec![0.0f64; seq.len()];
        for t in from..seq.len() / 2 {
            let p = [seq[2 * t] as f64, seq[2 * t + 1] as f64];
            for o in &self.obstacles {
                let (dx, dy) = (p[0] - o.center[0], p[1] - o.center[1]);
                let r = dx.hypot(dy);
                let d = r - o.radius - self.agent_radius;
                if d < margin && r > 1e-9 {
                    // d relu(margin − d) / dp = −(p − c) / |p − c|: a unit vector (norm 1).
                    out[2 * t] -= dx / r;
                    out[2 * t + 1] -= dy / r;
                }
            }
            let n = out[2 * t].hypot(out[2 * t + 1]);
            if n > 1.0 {
                out[2 * t] /= n;
                out[2 * t + 1] /= n;
            }
        }
        out
    }
}

/// The guided-sampling baseline, for any task's guidance cost.
pub struct GuidedController<G: GuidanceCost> {
    policy: Arc<DiffusionPolicy>,
    obstacles: G,
    cfg: GuidedConfig,
}

impl<G: GuidanceCost> GuidedController<G> {
    /// Guide `policy` away from the obstacles of `obstacles`.
    pub fn new(policy: Arc<DiffusionPolicy>, obstacles: G, cfg: GuidedConfig) -> Self {
        Self {
            policy,
            obstacles,
            cfg,
        }
    }

    fn guide(&self, x: &mut [f32], plan_state: &[f64], rounds: usize) {
        let p = &self.policy;
        let from = p.meta.obs_steps - 1;
        for _ in 0..rounds {
            let mut raw = x.to_vec();
            p.unnormalize_actions(&mut raw);
            let g = self
                .obstacles
                .collision_grad(plan_state, &raw, from, self.cfg.margin);
            for (j, v) in x.iter_mut().enumerate() {
                // A world-space step of step_size · g is s · step_size · g in x = s · raw + o.
                let s = p.meta.action_normalizer.scale(j) as f64;
                *v -= (self.cfg.step_size * g[j] * s) as f32;
            }
        }
    }
}

impl<G: GuidanceCost> Controller for GuidedController<G> {
    fn name(&self) -> &str {
        "guided"
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let p = &self.policy;
        let cond = p.condition(&ctx.observation())?;
        let mut x = randn(ctx.rng, p.horizon() * p.action_dim());
        let ts = p.schedule.ddim_timesteps(p.meta.schedule.ddim_steps);
        let first_guided = ((1.0 - self.cfg.guided_fraction) * ts.len() as f64).floor() as usize;
        for (i, &t) in ts.iter().enumerate() {
            let eps = p.predict_noise(&x, &[t as f32], &cond);
            x = p.schedule.ddim_step(&x, &eps, t, ts.get(i + 1).copied()).0;
            if i >= first_guided {
                self.guide(&mut x, ctx.plan_state, self.cfg.grad_steps);
            }
        }
        self.guide(
            &mut x,
            ctx.plan_state,
            self.cfg.final_rounds * self.cfg.grad_steps,
        );
        p.unnormalize_actions(&mut x);
        Ok(Decision {
            actions: executed_slice(p, &x).to_vec(),
            samples: vec![x],
            planned: false,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_points_the_path_away_from_the_obstacle() {
        // Obstacle cell (1, 3) spans columns 2.5..3.5; a path from (1, 1) moving +0.2 columns
        // ends at column 2.6, inside the margin: descending the gradient means moving less
        // toward +columns (positive d/d a_col).
        let obstacles = ObstacleSet::from_cells([(1, 3)]);
        let seq: Vec<f32> = (0..8).flat_map(|_| [0.0, 0.2]).collect();
        let g = collision_grad(&obstacles, [1.0, 1.0], &seq, 0, 0.3);
        assert!(g[2 * 7 + 1] > 0.0, "{g:?}");
        // Waypoints are clipped to norm 1.
        assert!(g.chunks_exact(2).all(|w| w[0].hypot(w[1]) <= 1.0 + 1e-12));
        // Steps before `from` get no gradient; a path far away gets none at all.
        let g = collision_grad(&obstacles, [1.0, 1.0], &seq, 3, 0.3);
        assert!(g[..6].iter().all(|&v| v == 0.0));
        let far = collision_grad(&obstacles, [7.0, 1.0], &seq, 0, 0.3);
        assert!(far.iter().all(|&v| v == 0.0));
    }

    #[test]
    fn target_gradient_pushes_targets_out_of_the_disc_margin() {
        let g = TargetGuidance {
            obstacles: vec![Obstacle {
                center: [100.0, 100.0],
                radius: 20.0,
            }],
            agent_radius: 15.0,
        };
        // Targets: right of the disc (inside agent radius + margin), then far away.
        let seq = [140.0f32, 100.0, 300.0, 300.0];
        let grad = g.collision_grad(&[], &seq, 0, 10.0);
        // Descending moves the first target further right: d/dx < 0, d/dy = 0; unit norm.
        assert!(
            (grad[0] + 1.0).abs() < 1e-12 && grad[1].abs() < 1e-12,
            "{grad:?}"
        );
        assert_eq!(&grad[2..], &[0.0, 0.0]);
        // Before `from`: nothing.
        assert!(
            g.collision_grad(&[], &seq, 1, 10.0)
                .iter()
                .all(|&v| v == 0.0)
        );
    }
}
