//! AdamW (decoupled weight decay, bias-corrected moments) over flat parameter vectors, with the
//! warm-up + cosine learning-rate schedule and the EMA of weights used for evaluation.

use serde::{Deserialize, Serialize};

/// Optimiser and schedule settings (reference: lr 1e-4, betas (0.95, 0.999), eps 1e-8,
/// weight decay 1e-6, 500 warm-up steps, EMA power 0.75 capped at 0.9999).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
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
    /// Check every setting; the message names the bad one (`optim.…`).
    pub fn validate(&self) -> Result<(), String> {
        let finite = |v: f64| v.is_finite();
        let checks = [
            (
                finite(self.lr) && self.lr > 0.0 && self.lr <= 1.0,
                "optim.lr",
                "must be in (0, 1]",
            ),
            (
                finite(self.beta1) && (0.0..1.0).contains(&self.beta1),
                "optim.beta1",
                "must be in [0, 1)",
            ),
            (
                finite(self.beta2) && (0.0..1.0).contains(&self.beta2),
                "optim.beta2",
                "must be in [0, 1)",
            ),
            (
                finite(self.eps) && self.eps > 0.0,
                "optim.eps",
                "must be positive",
            ),
            (
                finite(self.weight_decay)
                    && self.weight_decay >= 0.0
                    && self.lr * self.weight_decay < 1.0,
                "optim.weight_decay",
                "must be >= 0 with lr · weight_decay < 1 (the per-step shrink factor stays positive)",
            ),
            (
                finite(self.ema_power) && self.ema_power > 0.0,
                "optim.ema_power",
                "must be positive",
            ),
            (
                finite(self.ema_max) && (0.0..=1.0).contains(&self.ema_max),
                "optim.ema_max",
                "must be in [0, 1]",
            ),
        ];
        match checks.iter().find(|c| !c.0) {
            Some((_, name, rule)) => Err(format!("{name} {rule}{}", self.value_of(name))),
            None => Ok(()),
        }
    }

    /// `, got V` for the setting `name` (as the user wrote it in the config).
    fn value_of(&self, name: &str) -> String {
        let v = match name {
            "optim.lr" => self.lr,
            "optim.beta1" => self.beta1,
            "optim.beta2" => self.beta2,
            "optim.eps" => self.eps,
            "optim.weight_decay" => self.weight_decay,
            "optim.ema_power" => self.ema_power,
            "optim.ema_max" => self.ema_max,
            _ => return String::new(),
        };
        format!(", got {v}")
    }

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
        let c = AdamCoeffs::new(cfg, self.step, lr);
        c.apply(param, grad, &mut self.m[i], &mut self.v[i]);
    }

    /// Blend parameter `i` into the EMA with `decay`.
    pub fn ema_update(&mut self, i: usize, decay: f64, param: &[f32]) {
        blend(&mut self.ema[i], param, decay as f32);
    }

    /// One whole optimisation step: AdamW on every parameter tensor with its gradient, then
    /// the EMA blend with `decay`, and the step count advanced. The same arithmetic as
    /// [`Self::adamw`] and [`Self::ema_update`] tensor by tensor, element for element, but
    /// spread over the rayon threads in fixed chunks, so the result has the same bits for
    /// any thread count.
    pub fn step_all(
        &mut self,
        cfg: &OptimConfig,
        lr: f64,
        decay: f64,
        params: &mut [Vec<f32>],
        grads: &[Vec<f32>],
    ) {
        use rayon::prelude::*;
        /// Elements per work item.
        const CHUNK: usize = 1 << 15;
        let c = AdamCoeffs::new(cfg, self.step, lr);
        let d = decay as f32;
        let mut work = Vec::new();
        let tensors = params
            .iter_mut()
            .zip(grads)
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            .zip(self.ema.iter_mut());
        for (((p, g), (m, v)), e) in tensors {
            let chunks = p
                .chunks_mut(CHUNK)
                .zip(g.chunks(CHUNK))
                .zip(m.chunks_mut(CHUNK).zip(v.chunks_mut(CHUNK)))
                .zip(e.chunks_mut(CHUNK));
            work.extend(chunks);
        }
        work.into_par_iter().for_each(|(((p, g), (m, v)), e)| {
            c.apply(p, g, m, v);
            blend(e, p, d);
        });
        self.step += 1;
    }
}

/// AdamW's per-step constants, computed once for all tensors.
#[derive(Debug, Clone, Copy)]
struct AdamCoeffs {
    b1: f32,
    b2: f32,
    decay: f32,
    step_size: f32,
    bc2_sqrt: f32,
    eps: f32,
}

impl AdamCoeffs {
    /// The constants for step number `step + 1` at learning rate `lr`.
    fn new(cfg: &OptimConfig, step: usize, lr: f64) -> Self {
        let t = (step + 1) as i32;
        let bc1 = 1.0 - cfg.beta1.powi(t);
        let bc2 = 1.0 - cfg.beta2.powi(t);
        Self {
            b1: cfg.beta1 as f32,
            b2: cfg.beta2 as f32,
            decay: (1.0 - lr * cfg.weight_decay) as f32,
            step_size: (lr / bc1) as f32,
            bc2_sqrt: bc2.sqrt() as f32,
            eps: cfg.eps as f32,
        }
    }

    /// Update `param` and its moments `m`, `v` in place with `grad` (all the same length).
    fn apply(&self, param: &mut [f32], grad: &[f32], m: &mut [f32], v: &mut [f32]) {
        let (b1, b2) = (self.b1, self.b2);
        for k in 0..param.len() {
            let g = grad[k];
            m[k] = b1 * m[k] + (1.0 - b1) * g;
            v[k] = b2 * v[k] + (1.0 - b2) * g * g;
            let denom = v[k].sqrt() / self.bc2_sqrt + self.eps;
            param[k] = param[k] * self.decay - self.step_size * m[k] / denom;
        }
    }
}

/// `ema ← d · ema + (1 − d) · param`, element by element.
fn blend(ema: &mut [f32], param: &[f32], d: f32) {
    for (e, &p) in ema.iter_mut().zip(param) {
        *e = d * *e + (1.0 - d) * p;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_out_of_range_are_refused_by_name() {
        assert!(OptimConfig::default().validate().is_ok());
        let bad = |c: OptimConfig, name: &str| {
            let e = c.validate().unwrap_err();
            assert!(e.contains(name), "{e}");
        };
        let d = OptimConfig::default;
        bad(OptimConfig { lr: 0.0, ..d() }, "optim.lr");
        bad(OptimConfig { beta1: 1.0, ..d() }, "optim.beta1");
        bad(OptimConfig { beta2: -0.1, ..d() }, "optim.beta2");
        bad(OptimConfig { eps: 0.0, ..d() }, "optim.eps");
        bad(
            OptimConfig {
                weight_decay: f64::NAN,
                ..d()
            },
            "optim.weight_decay",
        );
        bad(
            OptimConfig {
                lr: 0.5,
                weight_decay: 2.0,
                ..d()
            },
            "optim.weight_decay",
        );
        bad(
            OptimConfig {
                ema_power: 0.0,
                ..d()
            },
            "optim.ema_power",
        );
        bad(
            OptimConfig {
                ema_max: 1.5,
                ..d()
            },
            "optim.ema_max",
        );
    }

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

    #[test]
    fn a_whole_step_equals_the_tensor_by_tensor_updates_bit_for_bit() {
        // Tensors larger and smaller than a work chunk, moments already non-zero.
        let sizes = [3usize, 70_000, 40_000, 1];
        let val = |i: usize, k: usize, s: f32| ((i * 7919 + k * 104_729) % 1000) as f32 * s - 0.5;
        let params: Vec<Vec<f32>> = sizes
            .iter()
            .enumerate()
            .map(|(i, &n)| (0..n).map(|k| val(i, k, 1e-3)).collect())
            .collect();
        let grads: Vec<Vec<f32>> = sizes
            .iter()
            .enumerate()
            .map(|(i, &n)| (0..n).map(|k| val(i + 1, k, 2e-3)).collect())
            .collect();
        let cfg = OptimConfig::default();
        let mut a = OptimState::new(&params);
        let (mut pa, mut pb) = (params.clone(), params.clone());
        for _ in 0..3 {
            for (i, (p, g)) in pa.iter_mut().zip(&grads).enumerate() {
                a.adamw(&cfg, i, 1e-4, p, g);
                a.ema_update(i, 0.9, p);
            }
            a.step += 1;
        }
        let mut b = OptimState::new(&params);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        pool.install(|| {
            for _ in 0..3 {
                b.step_all(&cfg, 1e-4, 0.9, &mut pb, &grads);
            }
        });
        assert_eq!(a, b);
        assert_eq!(pa, pb);
        assert_ne!(pa, params, "the parameters moved");
    }
}
