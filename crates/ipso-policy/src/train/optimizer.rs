//! AdamW (decoupled weight decay, bias-corrected moments) over flat parameter vectors, with the
//! warm-up + cosine learning-rate schedule and the EMA of weights used for evaluation.

use serde::{Deserialize, Serialize};

/// Optimiser and schedule settings (reference: lr 1e-4, betas (0.95, 0.999), eps 1e-8,
/// weight decay 1e-6, 500 warm-up steps, EMA power 0.75 capped at 0.9999).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OptimConfig {
    /// Peak learning rate.
    pub lr: f64,
    /// Adam β1.
    pub beta1: f64,
    /// Adam β2.
    pub beta2: f64,
    /// Adam ε.
    pub eps: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
    /// Linear warm-up steps before the cosine decay.
    pub warmup_steps: usize,
    /// EMA power: decay = min(1 - (1 + step)^-power, ema_max).
    pub ema_power: f64,
    /// Upper bound of the EMA decay.
    pub ema_max: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta1: 0.95,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 1e-6,
            warmup_steps: 500,
            ema_power: 0.75,
            ema_max: 0.9999,
        }
    }
}

impl OptimConfig {
    /// Learning rate after `step` completed steps of `total`: linear warm-up from 0, then a
    /// half cosine down to 0 (as diffusers' cosine schedule with warm-up).
    pub fn lr_at(&self, step: usize, total: usize) -> f64 {
        if step < self.warmup_steps {
            return self.lr * step as f64 / self.warmup_steps.max(1) as f64;
        }
        let span = total.saturating_sub(self.warmup_steps).max(1) as f64;
        let progress = ((step - self.warmup_steps) as f64 / span).min(1.0);
        self.lr * 0.5 * (1.0 + (std::f64::consts::PI * progress).cos())
    }

    /// EMA decay used after optimisation step `step` (0-based).
    pub fn ema_decay(&self, step: usize) -> f64 {
        let d = 1.0 - (1.0 + step as f64).powf(-self.ema_power);
        d.clamp(0.0, self.ema_max)
    }
}

/// AdamW moments and the EMA copy, one flat vector per parameter tensor (module visit order).
#[derive(Debug, Clone, PartialEq)]
pub struct OptimState {
    /// First moments.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
    /// EMA of the weights.
    pub ema: Vec<Vec<f32>>,
    /// Completed optimisation steps.
    pub step: usize,
}

impl OptimState {
    /// Fresh state for parameters `params` (EMA starts at the parameters).
    pub fn new(params: &[Vec<f32>]) -> Self {
        Self {
            m: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            v: params.iter().map(|p| vec![0.0; p.len()]).collect(),
            ema: params.to_vec(),
            step: 0,
        }
    }

    /// One AdamW update of parameter `i` in place at learning rate `lr`, for step number
    /// `self.step + 1` (bias correction).
    pub fn adamw(&mut self, cfg: &OptimConfig, i: usize, lr: f64, param: &mut [f32], grad: &[f32]) {
        let t = (self.step + 1) as i32;
        let bc1 = 1.0 - cfg.beta1.powi(t);
        let bc2 = 1.0 - cfg.beta2.powi(t);
        let (b1, b2) = (cfg.beta1 as f32, cfg.beta2 as f32);
        let decay = (1.0 - lr * cfg.weight_decay) as f32;
        let step_size = (lr / bc1) as f32;
        let bc2_sqrt = bc2.sqrt() as f32;
        let eps = cfg.eps as f32;
        let (m, v) = (&mut self.m[i], &mut self.v[i]);
        for k in 0..param.len() {
            let g = grad[k];
            m[k] = b1 * m[k] + (1.0 - b1) * g;
            v[k] = b2 * v[k] + (1.0 - b2) * g * g;
            let denom = v[k].sqrt() / bc2_sqrt + eps;
            param[k] = param[k] * decay - step_size * m[k] / denom;
        }
    }

    /// Blend parameter `i` into the EMA with `decay`.
    pub fn ema_update(&mut self, i: usize, decay: f64, param: &[f32]) {
        let d = decay as f32;
        for (e, &p) in self.ema[i].iter_mut().zip(param) {
            *e = d * *e + (1.0 - d) * p;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lr_warms_up_then_decays_to_zero() {
        let c = OptimConfig {
            warmup_steps: 10,
            ..OptimConfig::default()
        };
        assert_eq!(c.lr_at(0, 110), 0.0);
        assert!((c.lr_at(5, 110) - 0.5e-4).abs() < 1e-12);
        assert!((c.lr_at(10, 110) - 1e-4).abs() < 1e-12);
        assert!((c.lr_at(60, 110) - 0.5e-4).abs() < 1e-12);
        assert!(c.lr_at(110, 110).abs() < 1e-12);
    }

    #[test]
    fn ema_decay_follows_power_law_with_cap() {
        let c = OptimConfig::default();
        assert_eq!(c.ema_decay(0), 0.0);
        assert!((c.ema_decay(15) - (1.0 - 16f64.powf(-0.75))).abs() < 1e-12);
        assert_eq!(c.ema_decay(10_000_000_000), 0.9999);
    }

    #[test]
    fn adamw_first_step_matches_hand_computation() {
        // After one step Adam moves each weight by lr·sign(g) (bias-corrected m/√v = ±1),
        // plus the decoupled decay p·(1 - lr·wd).
        let c = OptimConfig {
            weight_decay: 0.1,
            ..OptimConfig::default()
        };
        let mut p = vec![1.0f32, -2.0];
        let mut s = OptimState::new(&[p.clone()]);
        s.adamw(&c, 0, 0.01, &mut p, &[0.5, -3.0]);
        let want = [1.0 * (1.0 - 0.001) - 0.01, -2.0 * (1.0 - 0.001) + 0.01];
        for (a, b) in p.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
