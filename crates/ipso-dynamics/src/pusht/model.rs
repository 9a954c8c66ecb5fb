//! The learned keypoint dynamics: an [`Mlp`] predicting the standardised change of the
//! keypoint observation from `(obs_{t-1}, obs_t, action_t)`, rolled out autoregressively.

use super::features::{FeatureKind, Standardizer, decode_target, encode_input};
use super::mlp::Mlp;
use super::{OBS_DIM, PLAN_STATE_DIM, PdLaw, agent_of};
use crate::DynamicsModel;
use ipso_envs::pusht::PushTParams;
use ipso_envs::pusht::keypoints::{pose_from_keypoints, world_keypoints};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Identifies the saved format.
pub const FORMAT: &str = "ipso-pusht-keypoint-dynamics-v1";

/// What a saved model declares about itself (`config.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Always [`FORMAT`].
    pub format: String,
    /// Input encoding.
    pub features: FeatureKind,
    /// Layer widths, input (`features.input_dim()`) to output (OBS_DIM).
    pub sizes: Vec<usize>,
    /// Demonstration hold-out used in training: seed.
    pub holdout_seed: u64,
    /// Held-out fraction of episodes.
    pub holdout_fraction: f64,
    /// Minimum held-out episodes.
    pub holdout_min: usize,
    /// Snap each predicted step's 9 keypoints onto the nearest rigid T (least-squares pose
    /// fit) before feeding it back; an inference-time option.
    #[serde(default)]
    pub project_rigid: bool,
    /// Replace each predicted agent position by the PD law's ([`PdLaw`], from the
    /// planning state's position and velocity): the agent is kinematic, so its path follows
    /// from the targets alone, and the block's next inputs then see the exact agent; an
    /// inference-time option.
    #[serde(default)]
    pub exact_agent: bool,
    /// How it was trained (config, data counts, time, losses); informational.
    #[serde(default)]
    pub provenance: serde_json::Value,
}

/// A trained keypoint dynamics model.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnedDynamics {
    /// Shape and provenance.
    pub config: ModelConfig,
    /// Standardiser of the encoded inputs.
    pub input_norm: Standardizer,
    /// Standardiser of the targets (obs_{t+1} − obs_t).
    pub output_norm: Standardizer,
    /// The network.
    pub mlp: Mlp,
}

/// Rows per parallel forward chunk.
const ROWS: usize = 128;

impl LearnedDynamics {
    /// Standardised network inputs of a batch of transitions (rows of prev, cur, action).
    pub fn inputs(&self, prev: &[f64], cur: &[f64], action: &[f64]) -> Vec<f32> {
        let n = action.len() / 2;
        let dim = self.config.features.input_dim();
        let mut x = vec![0f32; n * dim];
        for (i, row) in x.chunks_exact_mut(dim).enumerate() {
            let o = i * OBS_DIM;
            encode_input(
                self.config.features,
                &prev[o..o + OBS_DIM],
                &cur[o..o + OBS_DIM],
                [action[2 * i], action[2 * i + 1]],
                row,
            );
        }
        self.input_norm.apply(&mut x);
        x
    }

    /// One step for a batch: next observations (N, 20) from prev, cur (N, 20) and actions (N, 2).
    pub fn step(&self, prev: &[f64], cur: &[f64], action: &[f64]) -> Vec<f64> {
        let x = self.inputs(prev, cur, action);
        let mut d: Vec<f32> = x
            .par_chunks(ROWS * self.config.features.input_dim())
            .flat_map_iter(|c| self.mlp.forward(c))
            .collect();
        self.output_norm.invert(&mut d);
        let mut next = Vec::with_capacity(cur.len());
        let mut delta = [0f64; OBS_DIM];
        for (c, dr) in cur.chunks_exact(OBS_DIM).zip(d.chunks_exact(OBS_DIM)) {
            for (v, x) in delta.iter_mut().zip(dr) {
                *v = *x as f64;
            }
            decode_target(self.config.features, c, &mut delta);
            let start = next.len();
            next.extend(c.iter().zip(&delta).map(|(a, b)| a + b));
            if self.config.project_rigid {
                let row = &mut next[start..];
                let kp: [[f64; 2]; 9] = std::array::from_fn(|i| [row[2 * i], row[2 * i + 1]]);
                for (i, k) in world_keypoints(&pose_from_keypoints(&kp))
                    .iter()
                    .enumerate()
                {
                    row[2 * i] = k[0];
                    row[2 * i + 1] = k[1];
                }
            }
        }
        next
    }
}

impl DynamicsModel for LearnedDynamics {
    fn state_dim(&self) -> usize {
        PLAN_STATE_DIM
    }

    fn predicted_dim(&self) -> usize {
        OBS_DIM
    }

    fn action_dim(&self) -> usize {
        2
    }

    /// Autoregressive rollout, all N sequences batched per step; the velocity in the planning
    /// state is used only with `exact_agent` (else the observation difference carries the
    /// motion).
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        if horizon == 0 {
            return;
        }
        let n = actions.len() / (horizon * 2);
        let mut prev: Vec<f64> = state[..OBS_DIM].repeat(n);
        let mut cur: Vec<f64> = state[OBS_DIM..2 * OBS_DIM].repeat(n);
        out.resize(n * horizon * OBS_DIM, 0.0);
        let mut a = vec![0f64; n * 2];
        // With `exact_agent`: the PD law and each sequence's agent (position, velocity).
        let law = PdLaw::new(&PushTParams::default());
        let mut agents = if self.config.exact_agent {
            vec![agent_of(state); n]
        } else {
            Vec::new()
        };
        for k in 0..horizon {
            for i in 0..n {
                let s = (i * horizon + k) * 2;
                a[2 * i] = actions[s] as f64;
                a[2 * i + 1] = actions[s + 1] as f64;
            }
            let mut next = self.step(&prev, &cur, &a);
            for (i, (pos, vel)) in agents.iter_mut().enumerate() {
                (*pos, *vel) = law.step(*pos, *vel, [a[2 * i], a[2 * i + 1]]);
                next[(i + 1) * OBS_DIM - 2..(i + 1) * OBS_DIM].copy_from_slice(pos);
            }
            for i in 0..n {
                let dst = (i * horizon + k) * OBS_DIM;
                out[dst..dst + OBS_DIM].copy_from_slice(&next[i * OBS_DIM..(i + 1) * OBS_DIM]);
            }
            prev = cur;
            cur = next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::features::INPUT_DIM;
    use crate::pusht::planning_state;
    use ipso_envs::pusht::Pose;
    use ipso_envs::pusht::keypoints::keypoint_obs;

    /// An untrained model with large random outputs (non-rigid keypoint changes).
    fn random_model(project_rigid: bool) -> LearnedDynamics {
        let ones = |d: usize| Standardizer {
            mean: vec![0.0; d],
            std: vec![5.0; d],
        };
        LearnedDynamics {
            config: ModelConfig {
                format: FORMAT.into(),
                features: FeatureKind::AgentRelative,
                sizes: vec![INPUT_DIM, 16, OBS_DIM],
                holdout_seed: 0,
                holdout_fraction: 0.02,
                holdout_min: 4,
                project_rigid,
                exact_agent: false,
                provenance: serde_json::Value::Null,
            },
            input_norm: ones(INPUT_DIM),
            output_norm: ones(OBS_DIM),
            mlp: Mlp::new(&[INPUT_DIM, 16, OBS_DIM], 3),
        }
    }

    /// Largest distance of predicted keypoints from the rigid T fitted to them.
    fn rigid_residual(obs: &[f64]) -> f64 {
        let kp: [[f64; 2]; 9] = std::array::from_fn(|i| [obs[2 * i], obs[2 * i + 1]]);
        let fit = world_keypoints(&pose_from_keypoints(&kp));
        kp.iter()
            .zip(&fit)
            .map(|(a, b)| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt())
            .fold(0.0, f64::max)
    }

    #[test]
    fn rollout_shapes_and_rigid_projection() {
        let o = keypoint_obs(&Pose::new(250.0, 240.0, 0.4), [200.0, 330.0]);
        let s = planning_state(&o, &o, [0.0, 0.0]);
        let seq: Vec<f32> = (0..2 * 5 * 2).map(|i| 200.0 + i as f32).collect();
        let mut free = Vec::new();
        random_model(false).predict(&s, &seq, 5, &mut free);
        assert_eq!(free.len(), 2 * 5 * OBS_DIM);
        assert!(rigid_residual(&free[4 * OBS_DIM..]) > 0.1);
        let mut snapped = Vec::new();
        random_model(true).predict(&s, &seq, 5, &mut snapped);
        for step in snapped.chunks_exact(OBS_DIM) {
            assert!(rigid_residual(step) < 1e-9);
        }
        // The batch is row-independent: sequence 1 alone predicts what it did in the batch.
        let mut one = Vec::new();
        random_model(false).predict(&s, &seq[10..], 5, &mut one);
        assert_eq!(one[..], free[5 * OBS_DIM..]);
    }

    #[test]
    fn an_exact_agent_follows_the_simulators_agent() {
        use crate::pusht::agent_velocity;
        use ipso_envs::pusht::PushT;
        // The simulator's agent after two steps (for the planning state) and then 6 more.
        let mut env = PushT::new(PushTParams::default());
        env.try_reset(7).unwrap();
        let first = [[220.0, 300.0], [240.0, 310.0]];
        let mut obs = Vec::new();
        let mut prev_pos = env.agent().0;
        for a in first {
            prev_pos = env.agent().0;
            obs.push(env.try_step(a).unwrap().obs.keypoints.to_vec());
        }
        let vel = agent_velocity(env.params(), prev_pos, env.agent().0, first[1]);
        let s = planning_state(&obs[0], &obs[1], vel);
        let targets: Vec<[f64; 2]> = (1..=6).map(|k| [240.0 + 15.0 * k as f64, 320.0]).collect();
        let seq: Vec<f32> = targets
            .iter()
            .flat_map(|t| [t[0] as f32, t[1] as f32])
            .collect();
        let mut model = random_model(false);
        model.config.exact_agent = true;
        let mut got = Vec::new();
        model.predict(&s, &seq, 6, &mut got);
        for (step, t) in got.chunks_exact(OBS_DIM).zip(&targets) {
            env.try_step(*t).unwrap();
            let (q, _) = env.agent();
            assert!((step[18] - q[0]).abs() < 1e-6 && (step[19] - q[1]).abs() < 1e-6);
        }
        // Without the option the (untrained) network moves the agent somewhere else.
        model.config.exact_agent = false;
        model.predict(&s, &seq, 6, &mut got);
        let (q, _) = env.agent();
        assert!((got[5 * OBS_DIM + 18] - q[0]).abs() > 1.0);
    }
}
