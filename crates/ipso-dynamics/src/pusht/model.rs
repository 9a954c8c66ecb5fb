//! The learned keypoint dynamics: an [`Mlp`] predicting the standardised change of the
//! keypoint observation from `(obs_{t-1}, obs_t, action_t)`, rolled out autoregressively.

use super::features::{FeatureKind, INPUT_DIM, Standardizer, encode_input};
use super::mlp::Mlp;
use super::{OBS_DIM, PLAN_STATE_DIM};
use crate::DynamicsModel;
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
    /// Layer widths, input (INPUT_DIM) to output (OBS_DIM).
    pub sizes: Vec<usize>,
    /// Demonstration hold-out used in training: seed.
    pub holdout_seed: u64,
    /// Held-out fraction of episodes.
    pub holdout_fraction: f64,
    /// Minimum held-out episodes.
    pub holdout_min: usize,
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
        let mut x = vec![0f32; n * INPUT_DIM];
        for (i, row) in x.chunks_exact_mut(INPUT_DIM).enumerate() {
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
            .par_chunks(ROWS * INPUT_DIM)
            .flat_map_iter(|c| self.mlp.forward(c))
            .collect();
        self.output_norm.invert(&mut d);
        cur.iter().zip(&d).map(|(c, d)| c + *d as f64).collect()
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
    /// state is not used (the observation difference carries the motion).
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        if horizon == 0 {
            return;
        }
        let n = actions.len() / (horizon * 2);
        let mut prev: Vec<f64> = (0..n)
            .flat_map(|_| state[..OBS_DIM].iter().copied())
            .collect();
        let mut cur: Vec<f64> = (0..n)
            .flat_map(|_| state[OBS_DIM..2 * OBS_DIM].iter().copied())
            .collect();
        out.resize(n * horizon * OBS_DIM, 0.0);
        let mut a = vec![0f64; n * 2];
        for k in 0..horizon {
            for i in 0..n {
                let s = (i * horizon + k) * 2;
                a[2 * i] = actions[s] as f64;
                a[2 * i + 1] = actions[s + 1] as f64;
            }
            let next = self.step(&prev, &cur, &a);
            for i in 0..n {
                let dst = (i * horizon + k) * OBS_DIM;
                out[dst..dst + OBS_DIM].copy_from_slice(&next[i * OBS_DIM..(i + 1) * OBS_DIM]);
            }
            prev = cur;
            cur = next;
        }
    }
}
