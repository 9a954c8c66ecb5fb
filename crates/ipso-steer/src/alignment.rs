//! The policy-alignment cost C_π(o, τ) = ‖τ − τ̂0‖₂: perturb τ slightly, restore it with the
//! policy's one-step x0 estimate, and measure how far it moved. Sequences the policy finds
//! plausible come back close to themselves.

use ipso_policy::DiffusionPolicy;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Settings of C_π.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AlignmentConfig {
    /// Continuous noise level t̂ ∈ (0, 1]; 0.01 is the first step of a 100-step schedule.
    pub noise_level: f64,
    /// Noise draws averaged per candidate (K).
    pub draws: usize,
    /// Use the same noise for every candidate of one evaluation (common random numbers).
    pub common_noise: bool,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            noise_level: 0.01,
            draws: 1,
            common_noise: true,
        }
    }
}

impl AlignmentConfig {
    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        crate::check(
            self.noise_level.is_finite() && self.noise_level > 0.0 && self.noise_level <= 1.0,
            "alignment.noise_level",
            "must be in (0, 1] (a fraction of the training steps)",
        )?;
        crate::check(self.draws >= 1, "alignment.draws", "must be >= 1")
    }
}

/// C_π for a population of normalised sequences `seqs` (N, H, A) under one normalised
/// condition row `cond`; one batched forward pass per noise draw. Returns N costs.
pub fn alignment_cost(
    policy: &DiffusionPolicy,
    cond: &[f32],
    seqs: &[f32],
    cfg: &AlignmentConfig,
    rng: &mut impl Rng,
) -> Vec<f64> {
    let per = policy.horizon() * policy.action_dim();
    let n = seqs.len() / per;
    let k = policy.schedule.step_for_level(cfg.noise_level);
    let abar = policy.schedule.alphas_cumprod[k];
    let sigma = (1.0 - abar).sqrt() as f32;
    let mut total = vec![0.0f64; n];
    for _ in 0..cfg.draws.max(1) {
        let noise: Vec<f32> = if cfg.common_noise {
            let one = ipso_policy::schedule::randn(rng, per);
            let mut all = Vec::with_capacity(n * per);
            for _ in 0..n {
                all.extend_from_slice(&one);
            }
            all
        } else {
            ipso_policy::schedule::randn(rng, n * per)
        };
        let perturbed: Vec<f32> = seqs
            .iter()
            .zip(&noise)
            .map(|(&x, &e)| x + sigma * e)
            .collect();
        let eps = policy.predict_noise_shared(&perturbed, k as f32, cond);
        let restored = policy.schedule.x0_estimate(&perturbed, &eps, k);
        for (i, t) in total.iter_mut().enumerate() {
            let range = i * per..(i + 1) * per;
            let d2: f64 = seqs[range.clone()]
                .iter()
                .zip(&restored[range])
                .map(|(&a, &b)| ((a - b) as f64).powi(2))
                .sum();
            *t += d2.sqrt();
        }
    }
    let draws = cfg.draws.max(1) as f64;
    total.iter().map(|t| t / draws).collect()
}
