//! Extension `policy_variants`: random-walk copies of the policy's draws join CEM's proposals,
//! so the search can start from detours that keep the policy's intent.

use super::{ProposalSource, Replan};
use ipso_policy::error::PolicyError;
use rand_chacha::ChaCha8Rng;

/// `per_draw` copies of every policy draw, each with a smooth random walk of spread `std` per
/// step (raw units) added from the first executed step on.
pub struct PolicyVariants {
    /// Copies per draw.
    pub per_draw: usize,
    /// Per-step spread of the random walk (raw units).
    pub std: f64,
}

impl ProposalSource for PolicyVariants {
    fn propose(
        &mut self,
        at: &Replan<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Vec<f32>>, PolicyError> {
        let p = at.policy;
        let (h, a, from) = (p.horizon(), p.action_dim(), p.meta.obs_steps - 1);
        let mut out = Vec::new();
        for seq in at.draws.chunks_exact(h * a) {
            for _ in 0..self.per_draw {
                out.push(random_walk_variant(seq, a, from, self.std, rng));
            }
        }
        Ok(out)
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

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
