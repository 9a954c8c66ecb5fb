//! What IPSO does with the policy's own samples: checking them against the obstacle, picking
//! the one a replan executes (the first, the best-aligned, the medoid of the draws
//! ([`medoid_costs`]), the free one ending nearest the goal or predicted to finish soonest),
//! and perturbed copies that join the planner's proposals ([`random_walk_variant`]).

use super::{IpsoController, SamplePick};
use crate::alignment::alignment_cost;
use crate::cost::TaskCost;
use ipso_policy::error::PolicyError;
use rand_chacha::ChaCha8Rng;

impl<C: TaskCost> IpsoController<C> {
    /// The policy sample (raw, one of `seqs` (N, H, A)) a replan checks and executes, drawn
    /// for the raw observation history `obs` at the planning state `plan_state`
    /// (`sample_pick`).
    pub(super) fn pick_sample<'s>(
        &self,
        obs: &[f32],
        plan_state: &[f64],
        seqs: &'s [f32],
        rng: &mut ChaCha8Rng,
    ) -> Result<&'s [f32], PolicyError> {
        let p = &self.policy;
        let per = p.horizon() * p.action_dim();
        let n = seqs.len() / per;
        if n <= 1 || self.cfg.sample_pick == SamplePick::First {
            return Ok(&seqs[..per]);
        }
        let normalized = || {
            let mut norm = seqs.to_vec();
            p.normalize_actions(&mut norm);
            norm
        };
        let costs = match self.cfg.sample_pick {
            SamplePick::Aligned => {
                let cond = p.normalize_obs(obs)?;
                alignment_cost(p, &cond, &normalized(), &self.cfg.alignment, rng)
            }
            pick if pick.uses_goal() => {
                // Free draws first (a violating one only when none is free), then (finish) the
                // ones predicted to finish, soonest first, then the nearest the goal (with the
                // margin term too, weighed as in CEM's objective).
                let env = self
                    .cost
                    .evaluate(plan_state, seqs, p.horizon(), p.meta.obs_steps - 1);
                let cfg = &self.cfg;
                env.iter()
                    .map(|e| {
                        let blocked = e.violations > cfg.threshold;
                        let rank = match cfg.sample_pick {
                            SamplePick::GoalMargin => cfg.w_goal * e.goal + cfg.w_margin * e.margin,
                            SamplePick::Finish => match e.finish {
                                Some(step) => step as f64 - 1e9,
                                None => e.goal,
                            },
                            _ => e.goal,
                        };
                        rank + if blocked { 1e12 } else { 0.0 }
                    })
                    .collect()
            }
            _ => medoid_costs(&normalized(), per),
        };
        let k = crate::phr::argmin_first(&costs);
        Ok(&seqs[k * per..(k + 1) * per])
    }

    /// Σ G of raw policy draws (N, H, A), predicted from `plan_state`, over their first
    /// `steps` executed steps (0: the whole horizon): what the switch (with `switch_steps`),
    /// `free_draws` and a committed follow (whole horizon) compare with the threshold.
    pub(super) fn violations(&self, plan_state: &[f64], seqs: &[f32], steps: usize) -> Vec<f64> {
        let p = &self.policy;
        let (h, a, from) = (p.horizon(), p.action_dim(), p.meta.obs_steps - 1);
        let k = match steps {
            0 => h,
            s => (from + s).min(h),
        };
        let cut: Vec<f32> = seqs
            .chunks_exact(h * a)
            .flat_map(|s| s[..k * a].iter().copied())
            .collect();
        let costs = self.cost.evaluate(plan_state, &cut, k, from);
        costs.iter().map(|c| c.violations).collect()
    }
}

/// `seq` (H, `a`) raw, with a smooth random-walk offset added from step `from` on: Gaussian
/// increments of spread `std` per step and value, summed over time, then a 3-tap moving
/// average (the steps before `from`, in the past, are kept).
pub fn random_walk_variant(
    seq: &[f32],
    a: usize,
    from: usize,
    std: f64,
    rng: &mut impl rand::Rng,
) -> Vec<f32> {
    use rand_distr::StandardNormal;
    let h = seq.len() / a.max(1);
    let mut walk = vec![0.0f64; h * a];
    for t in from..h {
        for d in 0..a {
            let prev = if t > from { walk[(t - 1) * a + d] } else { 0.0 };
            walk[t * a + d] = prev + std * rng.sample::<f64, _>(StandardNormal);
        }
    }
    let smooth = crate::maze::moving_average3(&walk, a, from);
    let mut out = seq.to_vec();
    for i in from * a..h * a {
        out[i] += smooth[i] as f32;
    }
    out
}

/// For each of the sequences `seqs` (N, `per`): its summed L2 distance to all the others.
pub fn medoid_costs(seqs: &[f32], per: usize) -> Vec<f64> {
    let rows: Vec<&[f32]> = seqs.chunks_exact(per).collect();
    rows.iter()
        .map(|x| {
            rows.iter()
                .map(|y| {
                    x.iter()
                        .zip(*y)
                        .map(|(a, b)| ((a - b) as f64).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .sum()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn the_medoid_is_the_sample_nearest_the_others() {
        // Three 1-D "sequences" of two values: 0, 1 and 10 (both values alike). Summed
        // distances: 0 → 1 + 10, 1 → 1 + 9, 10 → 10 + 9 (each times √2).
        let seqs = [0.0f32, 0.0, 1.0, 1.0, 10.0, 10.0];
        let c = medoid_costs(&seqs, 2);
        let r2 = 2f64.sqrt();
        for (got, want) in c.iter().zip([11.0 * r2, 10.0 * r2, 19.0 * r2]) {
            assert!((got - want).abs() < 1e-9, "{got} vs {want}");
        }
        assert_eq!(crate::phr::argmin_first(&c), 1);
    }

    #[test]
    fn a_variant_keeps_the_past_and_drifts_more_later() {
        let seq = vec![1.0f32; 16 * 2];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (mut early, mut late) = (0.0f64, 0.0f64);
        for _ in 0..200 {
            let v = random_walk_variant(&seq, 2, 1, 1.0, &mut rng);
            assert_eq!(v[..2], [1.0, 1.0], "the past step is kept");
            early += ((v[2] - 1.0) as f64).powi(2);
            late += ((v[30] - 1.0) as f64).powi(2);
        }
        // A random walk's spread grows with time: about 1 after one step, √15 after fifteen
        // (the smoothing shrinks both a little).
        let (early, late) = ((early / 200.0).sqrt(), (late / 200.0).sqrt());
        assert!(early < 1.2 && late > 2.5, "early {early}, late {late}");
    }
}
