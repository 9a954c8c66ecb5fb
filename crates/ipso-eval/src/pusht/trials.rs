//! Seeded PushT trials: a reset seed per trial (random, or the reference's 100000 + i) and,
//! when asked, one obstacle disc placed by the spec's protocol (not overlapping the initial
//! agent, block or goal; within a radius of both block and goal).

use crate::seeds::trial_rng;
use ipso_envs::pusht::{Obstacle, ObstacleError, ObstacleSampler, PushT, PushTError, PushTParams};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Where the reset seeds come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EnvSeeds {
    /// A seeded random u32 per trial.
    Random,
    /// The reference evaluation seeds: 100000 + trial index.
    Reference,
}

/// One PushT trial.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PushTTrial {
    /// Index within the run.
    pub index: usize,
    /// Seed of the environment's reset (numpy RandomState semantics).
    pub env_seed: u32,
    /// The run-time obstacle, if any.
    pub obstacle: Option<Obstacle>,
}

/// Why trials could not be made.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The reset failed.
    #[error(transparent)]
    Reset(#[from] PushTError),
    /// No obstacle placement exists for a start.
    #[error("trial {trial} (reset seed {seed}): {cause}")]
    Placement {
        /// Trial index.
        trial: usize,
        /// Reset seed.
        seed: u32,
        /// The sampler's error.
        cause: ObstacleError,
    },
}

/// `n` trials of run seed `seed`; with `sampler`, each gets one obstacle.
pub fn make_pusht_trials(
    n: usize,
    seed: u64,
    seeds: EnvSeeds,
    sampler: Option<&ObstacleSampler>,
) -> Result<Vec<PushTTrial>, TrialError> {
    let params = PushTParams::default();
    let mut env = PushT::new(params.clone());
    (0..n)
        .map(|index| {
            let mut rng = trial_rng(seed ^ 0x9057, index);
            let env_seed = match seeds {
                EnvSeeds::Random => rng.random::<u32>(),
                EnvSeeds::Reference => 100_000 + index as u32,
            };
            let obstacle = match sampler {
                None => None,
                Some(s) => {
                    env.try_reset(env_seed as u64)?;
                    let (agent, _) = env.agent();
                    let placed = s.sample(
                        rng.random::<u64>(),
                        agent,
                        params.agent_radius,
                        &env.block_pose(),
                        &env.goal(),
                    );
                    Some(placed.map_err(|cause| TrialError::Placement {
                        trial: index,
                        seed: env_seed,
                        cause,
                    })?)
                }
            };
            Ok(PushTTrial {
                index,
                env_seed,
                obstacle,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trials_are_seeded_and_obstacles_follow_the_protocol() {
        let sampler = ObstacleSampler::default();
        let a = make_pusht_trials(6, 1, EnvSeeds::Random, Some(&sampler)).unwrap();
        assert_eq!(
            a,
            make_pusht_trials(6, 1, EnvSeeds::Random, Some(&sampler)).unwrap()
        );
        assert_ne!(
            a,
            make_pusht_trials(6, 2, EnvSeeds::Random, Some(&sampler)).unwrap()
        );
        assert_eq!(
            make_pusht_trials(3, 1, EnvSeeds::Random, Some(&sampler)).unwrap()[..],
            a[..3]
        );
        let params = PushTParams::default();
        let mut env = PushT::new(params.clone());
        for t in &a {
            let o = t.obstacle.expect("an obstacle per trial");
            env.try_reset(t.env_seed as u64).unwrap();
            let (agent, _) = env.agent();
            assert!(sampler.is_valid(
                o.center,
                agent,
                params.agent_radius,
                &env.block_pose(),
                &env.goal()
            ));
        }
        let r = make_pusht_trials(3, 9, EnvSeeds::Reference, None).unwrap();
        let seeds: Vec<u32> = r.iter().map(|t| t.env_seed).collect();
        assert_eq!(seeds, [100_000, 100_001, 100_002]);
        assert!(r.iter().all(|t| t.obstacle.is_none()));
    }
}
