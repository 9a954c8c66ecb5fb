//! The oracle planning model: the Rust PushT simulator itself, restarted from the planning
//! state (agent position and velocity; block pose fitted to the keypoints).

use super::{OBS_DIM, PLAN_STATE_DIM, agent_of};
use crate::DynamicsModel;
use ipso_envs::pusht::keypoints::pose_from_obs;
use ipso_envs::pusht::{PushT, PushTParams};
use rayon::prelude::*;

/// Simulator-backed PushT dynamics (one simulation per sequence, in parallel).
#[derive(Debug, Clone, Default)]
pub struct OracleDynamics {
    /// Physics parameters of the simulated environment.
    pub params: PushTParams,
}

impl OracleDynamics {
    /// Roll one sequence of targets out from a planning state, one obs per step.
    fn rollout(&self, state: &[f64], seq: &[f32]) -> Vec<f64> {
        let (block, _) = pose_from_obs(&state[OBS_DIM..2 * OBS_DIM]);
        let (agent, vel) = agent_of(state);
        let mut env = PushT::new(self.params.clone());
        let mut out = Vec::with_capacity(seq.len() / 2 * OBS_DIM);
        let mut last = state[OBS_DIM..2 * OBS_DIM].to_vec();
        let ok = env.set_state(agent, vel, block).is_ok();
        for a in seq.chunks_exact(2) {
            if ok && let Ok(step) = env.try_step([a[0] as f64, a[1] as f64]) {
                last = step.obs.keypoints.to_vec();
            }
            // A rejected (non-finite) state or action leaves the prediction where it was.
            out.extend_from_slice(&last);
        }
        out
    }
}

impl DynamicsModel for OracleDynamics {
    fn state_dim(&self) -> usize {
        PLAN_STATE_DIM
    }

    fn predicted_dim(&self) -> usize {
        OBS_DIM
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        if horizon == 0 {
            return;
        }
        let per: Vec<Vec<f64>> = actions
            .par_chunks_exact(horizon * 2)
            .map(|seq| self.rollout(state, seq))
            .collect();
        for p in per {
            out.extend(p);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::planning_state;

    /// Drive the env with a scripted push so the block is moving when we branch off.
    fn pushed_env() -> (PushT, Vec<f64>, Vec<[f64; 2]>) {
        let mut env = PushT::new(PushTParams::default());
        let o = env.try_reset(5).unwrap();
        let pose = env.block_pose();
        let cog = pose.apply([0.0, 45.0]);
        // March the agent towards and through the block's centre of gravity.
        let (start, _) = env.agent();
        let mut prev = o.keypoints.to_vec();
        let mut cur = prev.clone();
        let mut targets = Vec::new();
        for k in 1..=40 {
            let f = k as f64 / 25.0;
            targets.push([
                start[0] + f * (cog[0] - start[0]),
                start[1] + f * (cog[1] - start[1]),
            ]);
        }
        for a in &targets[..30] {
            prev = cur;
            cur = env.try_step(*a).unwrap().obs.keypoints.to_vec();
        }
        let (_, v) = env.agent();
        (env, planning_state(&prev, &cur, v), targets[30..].to_vec())
    }

    #[test]
    fn prediction_matches_stepping_the_env() {
        let (mut env, state, future) = pushed_env();
        let start_block = env.block_pose();
        let seq: Vec<f32> = future
            .iter()
            .flat_map(|a| [a[0] as f32, a[1] as f32])
            .collect();
        let h = future.len();
        let oracle = OracleDynamics::default();
        let mut out = Vec::new();
        // Two copies of the sequence: both must give the same prediction.
        let two: Vec<f32> = seq.iter().chain(&seq).copied().collect();
        oracle.predict(&state, &two, h, &mut out);
        assert_eq!(out.len(), 2 * h * OBS_DIM);
        assert_eq!(out[..h * OBS_DIM], out[h * OBS_DIM..]);

        // An env restored to the same state, stepped with f32-rounded actions: identical.
        let (block, agent) = pose_from_obs(&state[20..40]);
        let mut twin = PushT::new(PushTParams::default());
        twin.set_state(agent, [state[40], state[41]], block)
            .unwrap();
        for (k, a) in seq.chunks_exact(2).enumerate() {
            let o = twin
                .try_step([a[0] as f64, a[1] as f64])
                .unwrap()
                .obs
                .keypoints;
            for (x, y) in o.iter().zip(&out[k * OBS_DIM..(k + 1) * OBS_DIM]) {
                assert!((x - y).abs() < 1e-9, "step {k}: {x} vs {y}");
            }
        }

        // The original env continued with the same actions: close (the restored world lacks
        // the contact warm-start and one substep of block motion), and the block did move.
        let mut worst = 0.0f64;
        for (k, a) in future.iter().enumerate() {
            let o = env.try_step(*a).unwrap().obs.keypoints;
            for i in 0..10 {
                let p = &out[k * OBS_DIM + 2 * i..];
                worst =
                    worst.max(((o[2 * i] - p[0]).powi(2) + (o[2 * i + 1] - p[1]).powi(2)).sqrt());
            }
        }
        let moved = env.block_pose();
        let shift = ((moved.x - start_block.x).powi(2) + (moved.y - start_block.y).powi(2)).sqrt();
        assert!(shift > 5.0, "the block should be pushed, moved {shift}");
        assert!(
            worst < 3.0,
            "oracle vs env: worst keypoint error {worst} px"
        );
    }
}
