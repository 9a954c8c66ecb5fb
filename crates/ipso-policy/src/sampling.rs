//! Sampling from a [`DiffusionPolicy`]: DDIM or DDPM draws of action sequences, the
//! SDEdit-style pull of given sequences towards the policy, and skipping draws' noise.

use crate::DiffusionPolicy;
use crate::error::Result;
use crate::schedule::{Sampler, randn};
use rand::Rng;

impl DiffusionPolicy {
    /// Draw `n` normalised action sequences for each of the B normalised conditions with the
    /// schedule config's sampler (DDIM over `ddim_steps`, or DDPM over every training step)
    /// → (B · n, H, A), row b·n + j for condition b.
    pub fn sample_normalized(&self, cond: &[f32], n: usize, rng: &mut impl Rng) -> Vec<f32> {
        let b = cond.len() / self.cond_dim();
        let rows = b * n;
        let per = self.horizon() * self.action_dim();
        let mut conds = Vec::with_capacity(rows * self.cond_dim());
        for row in cond.chunks_exact(self.cond_dim()) {
            for _ in 0..n {
                conds.extend_from_slice(row);
            }
        }
        let mut x = randn(rng, rows * per);
        let scale = self.meta.schedule.noise_scale;
        if scale != 1.0 {
            x.iter_mut().for_each(|v| *v *= scale);
        }
        if self.meta.schedule.sampler == Sampler::Ddpm {
            for t in (0..self.schedule.num_train_steps()).rev() {
                let eps = self.predict_noise(&x, &vec![t as f32; rows], &conds);
                let noise = if t > 0 {
                    randn(rng, x.len())
                } else {
                    Vec::new()
                };
                x = self.schedule.ddpm_step(&x, &eps, t, &noise).0;
            }
            return x;
        }
        let ts = self.schedule.ddim_timesteps(self.meta.schedule.ddim_steps);
        for (i, &t) in ts.iter().enumerate() {
            let eps = self.predict_noise(&x, &vec![t as f32; rows], &conds);
            x = self
                .schedule
                .ddim_step(&x, &eps, t, ts.get(i + 1).copied())
                .0;
        }
        x
    }

    /// Pull normalised sequences `x0` (N, H, A) towards what the policy would do under one
    /// normalised condition row `cond`: noise them to the training step of `level` (a fraction
    /// of the training steps, as for C_π) and run the DDIM steps below it down to a clean
    /// sample (SDEdit-style). Low levels keep a sequence's coarse shape and fix its details.
    pub fn denoise_from_level(
        &self,
        x0: &[f32],
        cond: &[f32],
        level: f64,
        rng: &mut impl Rng,
    ) -> Vec<f32> {
        let per = self.horizon() * self.action_dim();
        let rows = x0.len() / per;
        let k = self.schedule.step_for_level(level);
        let noise = randn(rng, x0.len());
        let mut x = self.schedule.add_noise(x0, &noise, &vec![k; rows]);
        let mut ts = vec![k];
        ts.extend(
            self.schedule
                .ddim_timesteps(self.meta.schedule.ddim_steps)
                .into_iter()
                .filter(|&t| t < k),
        );
        for (i, &t) in ts.iter().enumerate() {
            let eps = self.predict_noise_shared(&x, t as f32, cond);
            x = self
                .schedule
                .ddim_step(&x, &eps, t, ts.get(i + 1).copied())
                .0;
        }
        x
    }

    /// Whether `n` draws for one condition equal a draw of `k` followed by a draw of `n − k` with
    /// the same generator, and [`Self::skip_draws`] can stand for a draw not made: true for
    /// DDIM, whose only randomness is the initial noise; false for DDPM, which draws every
    /// row's noise at every step.
    pub fn draws_split(&self) -> bool {
        self.meta.schedule.sampler != Sampler::Ddpm
    }

    /// Advance `rng` past the randomness of `n` DDIM draws for one condition, as
    /// [`Self::sample`] would consume it, without running the network (see
    /// [`Self::draws_split`]).
    pub fn skip_draws(&self, n: usize, rng: &mut impl Rng) {
        debug_assert!(self.draws_split());
        // The same calls as the draws' initial noise, so the generator ends where they leave it.
        let _ = randn(rng, n * self.horizon() * self.action_dim());
    }

    /// Draw `n` action sequences in raw units for each raw observation history in `obs`
    /// (B, To · obs_dim) → (B · n, H, A).
    pub fn sample(&self, obs: &[f32], n: usize, rng: &mut impl Rng) -> Result<Vec<f32>> {
        let cond = self.normalize_obs(obs)?;
        Ok(self.sample_from_condition(&cond, n, rng))
    }
}
