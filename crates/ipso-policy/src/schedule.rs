//! Noise schedules: DDPM (`squaredcos_cap_v2`, fixed-small variance, x0 clipping, epsilon
//! prediction) and deterministic DDIM (η = 0), as diffusers' schedulers compute them.
//!
//! Everything here works on flat `f32` slices, so the planner's costs, guidance and sampling
//! share one implementation whatever produced the noise prediction.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// Settings of the noise schedule, saved with a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleConfig {
    /// Number of training diffusion steps T (100 in the reference).
    pub num_train_steps: usize,
    /// Clip the x0 estimate to [-clip_range, clip_range] in every reverse step.
    pub clip_sample: bool,
    /// Clipping bound for x0 (1.0: normalised actions live in [-1, 1]).
    pub clip_range: f32,
    /// Number of DDIM steps used when sampling (10 in the reference).
    pub ddim_steps: usize,
    /// How a policy draws its samples: deterministic DDIM over `ddim_steps` (the default,
    /// left out of `policy.json`) or stochastic DDPM over all T steps. Guidance and the
    /// SDEdit-style pulls towards the policy keep to the DDIM steps either way.
    #[serde(default, skip_serializing_if = "Sampler::is_ddim")]
    pub sampler: Sampler,
    /// Standard deviation of the starting noise of a policy sample (the sampling temperature;
    /// 1 is the reference, left out of `policy.json`). Below 1 the draws keep nearer the
    /// conditional mode. Guidance and the pulls towards the policy start from their own noise.
    #[serde(default = "unit_scale", skip_serializing_if = "is_unit_scale")]
    pub noise_scale: f32,
}

fn unit_scale() -> f32 {
    1.0
}

fn is_unit_scale(v: &f32) -> bool {
    *v == 1.0
}

/// Refuse a starting-noise scale that is not a positive finite number.
pub fn check_noise_scale(scale: f32) -> Result<(), String> {
    if scale.is_finite() && scale > 0.0 {
        Ok(())
    } else {
        Err(format!(
            "noise_scale must be a positive number, got {scale}"
        ))
    }
}

/// Refuse a DDIM step count outside 1..=`num_train_steps`.
pub fn check_ddim_steps(steps: usize, num_train_steps: usize) -> Result<(), String> {
    if (1..=num_train_steps).contains(&steps) {
        Ok(())
    } else {
        Err(format!(
            "ddim_steps must be in 1..={num_train_steps}, got {steps}"
        ))
    }
}

/// The reverse process a policy samples with.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// Deterministic DDIM (η = 0) over `ddim_steps` evenly spaced training steps.
    #[default]
    Ddim,
    /// Stochastic DDPM over every training step T − 1, …, 0 (fixed-small variance).
    Ddpm,
}

impl Sampler {
    /// True for DDIM (the default, left out of records).
    pub fn is_ddim(&self) -> bool {
        *self == Sampler::Ddim
    }

    /// Every sampler.
    pub const ALL: [Sampler; 2] = [Sampler::Ddim, Sampler::Ddpm];

    /// The name used in configs and on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            Sampler::Ddim => "ddim",
            Sampler::Ddpm => "ddpm",
        }
    }

    /// The sampler called `name` (see [`Sampler::name`]), if any.
    pub fn from_name(name: &str) -> Option<Sampler> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

impl Default for ScheduleConfig {
    fn default() -> Self {
        Self {
            num_train_steps: 100,
            clip_sample: true,
            clip_range: 1.0,
            ddim_steps: 10,
            sampler: Sampler::Ddim,
            noise_scale: 1.0,
        }
    }
}

/// Precomputed β_t and ᾱ_t of the `squaredcos_cap_v2` schedule.
#[derive(Debug, Clone)]
pub struct NoiseSchedule {
    /// The settings this schedule was built from.
    pub config: ScheduleConfig,
    /// β_t for t = 0..T.
    pub betas: Vec<f64>,
    /// ᾱ_t = Π_{s ≤ t} (1 - β_s).
    pub alphas_cumprod: Vec<f64>,
}

/// ᾱ(t) of the cosine schedule, t ∈ [0, 1].
fn cosine_alpha_bar(t: f64) -> f64 {
    ((t + 0.008) / 1.008 * std::f64::consts::FRAC_PI_2)
        .cos()
        .powi(2)
}

impl NoiseSchedule {
    /// Build the schedule (fails on zero steps, a DDIM step count, noise scale or clip range
    /// out of range).
    pub fn new(config: ScheduleConfig) -> Result<Self, String> {
        let n = config.num_train_steps;
        if n == 0 {
            return Err("num_train_steps must be positive".into());
        }
        check_ddim_steps(config.ddim_steps, n)?;
        check_noise_scale(config.noise_scale)?;
        if config.clip_sample && !(config.clip_range.is_finite() && config.clip_range > 0.0) {
            return Err(format!(
                "clip_range must be a positive number when clip_sample is on, got {}",
                config.clip_range
            ));
        }
        // Stored as f32 values, as the reference keeps them: β in f32, 1 - β in f32, and the
        // running product accumulated in f64 but rounded to f32 at each step. The f32 rounding
        // of ᾱ matters at the 1e-6 level near t = 0, where √(1 - ᾱ) is steep.
        let betas: Vec<f64> = (0..n)
            .map(|i| {
                let a0 = cosine_alpha_bar(i as f64 / n as f64);
                let a1 = cosine_alpha_bar((i + 1) as f64 / n as f64);
                (1.0 - a1 / a0).min(0.999) as f32 as f64
            })
            .collect();
        let mut acc = 1.0f64;
        let alphas_cumprod = betas
            .iter()
            .map(|&b| {
                acc *= (1.0 - b as f32) as f64;
                acc = acc as f32 as f64;
                acc
            })
            .collect();
        Ok(Self {
            config,
            betas,
            alphas_cumprod,
        })
    }

    /// Number of training steps T.
    pub fn num_train_steps(&self) -> usize {
        self.betas.len()
    }

    /// The discrete step for a continuous noise level t̂ ∈ (0, 1]: round(t̂·T) − 1, at least 0.
    pub fn step_for_level(&self, level: f64) -> usize {
        let k = (level * self.num_train_steps() as f64).round() as i64 - 1;
        k.clamp(0, self.num_train_steps() as i64 - 1) as usize
    }

    /// DDIM timesteps, descending: for 10 of 100 steps, 90, 80, …, 0.
    pub fn ddim_timesteps(&self, steps: usize) -> Vec<usize> {
        let ratio = self.num_train_steps() / steps.max(1);
        (0..steps.max(1)).rev().map(|i| i * ratio).collect()
    }

    /// ᾱ_t as the f32 the reference computes with.
    fn ac(&self, t: usize) -> f32 {
        self.alphas_cumprod[t] as f32
    }

    /// Forward process: √ᾱ_t x0 + √(1-ᾱ_t) ε, element-wise with per-row timesteps.
    /// `x0` and `noise` are (B, D) flattened; `t` has B entries.
    pub fn add_noise(&self, x0: &[f32], noise: &[f32], t: &[usize]) -> Vec<f32> {
        let d = x0.len() / t.len().max(1);
        let mut out = Vec::with_capacity(x0.len());
        for (b, &tb) in t.iter().enumerate() {
            let a = self.ac(tb);
            let (sa, sb) = (a.sqrt(), (1.0 - a).sqrt());
            for j in b * d..(b + 1) * d {
                out.push(sa * x0[j] + sb * noise[j]);
            }
        }
        out
    }

    /// The one-step x0 estimate (x_t − √(1-ᾱ_t) ε̂) / √ᾱ_t, unclipped.
    pub fn x0_estimate(&self, x_t: &[f32], eps: &[f32], t: usize) -> Vec<f32> {
        let a = self.ac(t);
        let (sa, sb) = (a.sqrt(), (1.0 - a).sqrt());
        x_t.iter()
            .zip(eps)
            .map(|(&x, &e)| (x - sb * e) / sa)
            .collect()
    }

    fn clipped_x0(&self, x_t: &[f32], eps: &[f32], t: usize) -> Vec<f32> {
        let mut x0 = self.x0_estimate(x_t, eps, t);
        if self.config.clip_sample {
            let r = self.config.clip_range;
            x0.iter_mut().for_each(|v| *v = v.clamp(-r, r));
        }
        x0
    }

    /// Variance of the DDPM reverse step at t (`fixed_small`): (1-ᾱ_{t-1})/(1-ᾱ_t) β̃_t with
    /// β̃_t = 1 - ᾱ_t/ᾱ_{t-1}; 0 at t = 0.
    pub fn ddpm_variance(&self, t: usize) -> f64 {
        if t == 0 {
            return 0.0;
        }
        let (a, ap) = (self.ac(t), self.ac(t - 1));
        let beta = 1.0 - a / ap;
        ((1.0 - ap) / (1.0 - a) * beta).max(1e-20) as f64
    }

    /// One DDPM reverse step x_t → x_{t-1}; returns (x_{t-1}, clipped x0 estimate).
    /// `noise` supplies the Gaussian draw for t > 0.
    pub fn ddpm_step(
        &self,
        x_t: &[f32],
        eps: &[f32],
        t: usize,
        noise: &[f32],
    ) -> (Vec<f32>, Vec<f32>) {
        let a = self.ac(t);
        let ap = if t > 0 { self.ac(t - 1) } else { 1.0 };
        let alpha = a / ap;
        let beta = 1.0 - alpha;
        let x0 = self.clipped_x0(x_t, eps, t);
        let c0 = ap.sqrt() * beta / (1.0 - a);
        let ct = alpha.sqrt() * (1.0 - ap) / (1.0 - a);
        let std = self.ddpm_variance(t).sqrt() as f32;
        let prev = x0
            .iter()
            .zip(x_t)
            .enumerate()
            .map(|(i, (&x0i, &xi))| {
                let z = if t > 0 { std * noise[i] } else { 0.0 };
                c0 * x0i + ct * xi + z
            })
            .collect();
        (prev, x0)
    }

    /// One deterministic DDIM step (η = 0) from `t` to `prev_t` (`None`: to the clean sample,
    /// ᾱ = 1); returns (x_prev, clipped x0 estimate).
    pub fn ddim_step(
        &self,
        x_t: &[f32],
        eps: &[f32],
        t: usize,
        prev_t: Option<usize>,
    ) -> (Vec<f32>, Vec<f32>) {
        let ap = prev_t.map_or(1.0, |p| self.ac(p));
        let x0 = self.clipped_x0(x_t, eps, t);
        let (sa, sb) = (ap.sqrt(), (1.0 - ap).sqrt());
        let prev = x0
            .iter()
            .zip(eps)
            .map(|(&x0i, &e)| sa * x0i + sb * e)
            .collect();
        (prev, x0)
    }
}

/// Draw `n` standard normal values.
pub fn randn(rng: &mut impl Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| rng.sample::<f32, _>(StandardNormal))
        .collect()
}
