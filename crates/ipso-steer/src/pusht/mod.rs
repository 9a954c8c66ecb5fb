//! PushT's environment cost G with run-time disc obstacles.
//!
//! A dynamics model predicts one keypoint observation per step (9 block keypoints, agent);
//! each predicted step is checked for the agent disc or the T (fitted to the predicted
//! keypoints by least squares) touching an obstacle: G counts those steps (the indicator
//! summed over the sequence). A smooth margin term Σ relu(margin − clearance), with the
//! clearance the smaller of the agent's and the block's signed distance to each obstacle,
//! gives CEM a slope to follow. Given the goal's keypoints, it also reports the goal distance
//! (the last predicted step's mean block-keypoint distance to them), which IPSO's `w_goal` and
//! goal pick use; given the goal pose, the predicted finish (the first predicted step past the
//! success coverage), which the finish pick uses. Predictions start from the planning state
//! with the first executed step (index `from` of each sequence), as in [`crate::maze`].

use crate::maze::EnvCost;
use crate::phases::{Phase, timed};
use ipso_dynamics::DynamicsModel;
use ipso_dynamics::pusht::agent_of;
use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::keypoints::{KEYPOINT_OBS_DIM, pose_from_obs};
use ipso_envs::pusht::obstacle::t_signed_distance;
use ipso_envs::pusht::{Obstacle, Pose};

/// The environment cost of PushT with run-time obstacles, over a planning model `D` whose
/// predicted steps are 20-wide keypoint observations.
#[derive(Debug, Clone)]
pub struct PushTObstacleCost<D> {
    /// The planning model.
    pub dynamics: D,
    /// Obstacles known to the planner.
    pub obstacles: Vec<Obstacle>,
    /// Agent radius, px (15 in the reference).
    pub agent_radius: f64,
    /// Margin of the smooth penalty, px.
    pub margin: f64,
    /// The goal's 9 world keypoints, when the cost reports the goal distance (the mean
    /// distance of the last predicted step's block keypoints to these, px); None: 0.
    pub goal: Option<[[f64; 2]; 9]>,
    /// The goal pose and the success coverage, when the cost reports the predicted finish
    /// ([`EnvCost::finish`]: the first predicted step whose fitted block pose covers the goal
    /// by more than this); None: never.
    pub finish: Option<(Pose, f64)>,
    /// Check the agent disc along the segment from its previous predicted position (the
    /// planning state's, for the first step) to each predicted one, not only at the predicted
    /// positions: the environment checks contact after every substep, so a disc passing the
    /// obstacle between two steps touches it.
    pub swept: bool,
    /// More planning models whose predictions G also checks (an ensemble's other members): a
    /// sequence's violations and margin are the largest any model predicts; the goal terms
    /// and the finish stay `dynamics`'. Empty: `dynamics` alone.
    pub checkers: Vec<D>,
}

/// Clearances of one predicted step to one obstacle: (agent disc, block T), px (negative =
/// overlapping). With `prev` (the agent's position before
/// this step) the agent's is the clearance of its whole step, from `prev` to `agent`.
fn clearances(
    o: &Obstacle,
    pose: &Pose,
    agent: [f64; 2],
    prev: Option<[f64; 2]>,
    agent_radius: f64,
) -> (f64, f64) {
    let agent_clearance = match prev {
        Some(p) => o.segment_signed_distance(p, agent),
        None => o.signed_distance(agent),
    };
    (
        agent_clearance - agent_radius,
        t_signed_distance(o.center, pose) - o.radius,
    )
}

/// Mean distance of the 9 block keypoints of a keypoint observation to `goal`'s, px.
pub fn keypoint_distance(obs: &[f64], goal: &[[f64; 2]; 9]) -> f64 {
    let sum: f64 = obs
        .chunks_exact(2)
        .zip(goal)
        .map(|(k, g)| (k[0] - g[0]).hypot(k[1] - g[1]))
        .sum();
    sum / goal.len() as f64
}

impl<D: DynamicsModel> PushTObstacleCost<D> {
    /// Costs of predicted keypoint observations (N, H, 20), one per sequence, checked at the
    /// predicted steps.
    pub fn cost_of_predictions(&self, predicted: &[f64], horizon: usize) -> Vec<EnvCost> {
        self.cost_of_paths(None, predicted, horizon, true)
    }

    /// As [`Self::cost_of_predictions`]; with `start` (the agent's position before the first
    /// predicted step) the agent disc is checked along each step's segment ([`Self::swept`]);
    /// Without
    /// `progress` the goal distance and the finish are left out (an ensemble checker's
    /// predictions only count for G).
    fn cost_of_paths(
        &self,
        start: Option<[f64; 2]>,
        predicted: &[f64],
        horizon: usize,
        progress: bool,
    ) -> Vec<EnvCost> {
        let w = KEYPOINT_OBS_DIM;
        predicted
            .chunks_exact(horizon * w)
            .map(|traj| {
                let mut c = EnvCost::default();
                let mut prev = start;
                for (step, obs) in traj.chunks_exact(w).enumerate() {
                    let mut touched = false;
                    let (pose, agent) = pose_from_obs(obs);
                    if progress
                        && let Some((goal, need)) = &self.finish
                        && c.finish.is_none()
                        && coverage(&pose, goal) > *need
                    {
                        c.finish = Some(step);
                    }
                    for o in &self.obstacles {
                        let (da, db) = clearances(o, &pose, agent, prev, self.agent_radius);
                        touched |= da < 0.0 || db < 0.0;
                        c.margin += (self.margin - da.min(db)).max(0.0);
                    }
                    if touched {
                        c.violations += 1.0;
                    }
                    prev = prev.map(|_| agent);
                }
                if let (true, Some(goal), Some(last)) =
                    (progress, &self.goal, traj.chunks_exact(w).last())
                {
                    c.goal = keypoint_distance(last, goal);
                }
                c
            })
            .collect()
    }

    /// Costs of raw target sequences (N, H, 2), predicted from the planning `state` starting
    /// at step `from` of each sequence.
    pub fn evaluate(
        &self,
        state: &[f64],
        raw: &[f32],
        horizon: usize,
        from: usize,
    ) -> Vec<EnvCost> {
        assert_eq!(
            self.dynamics.predicted_dim(),
            KEYPOINT_OBS_DIM,
            "PushT G needs keypoint predictions"
        );
        let tail = crate::cost::executed_tails(raw, horizon, 2, from);
        let h = horizon - from;
        if h == 0 {
            return vec![EnvCost::default(); raw.len() / (horizon * 2).max(1)];
        }
        let mut pred = Vec::new();
        timed(Phase::Dynamics, || {
            self.dynamics.predict(state, &tail, h, &mut pred)
        });
        let full = state.len() >= 2 * KEYPOINT_OBS_DIM;
        let start = (self.swept && full).then(|| agent_of(state).0);
        let mut costs = self.cost_of_paths(start, &pred, h, true);
        for m in &self.checkers {
            timed(Phase::Dynamics, || m.predict(state, &tail, h, &mut pred));
            for (c, o) in costs
                .iter_mut()
                .zip(self.cost_of_paths(start, &pred, h, false))
            {
                c.violations = c.violations.max(o.violations);
                c.margin = c.margin.max(o.margin);
            }
        }
        costs
    }
}

impl<D: DynamicsModel + Send + Sync> crate::cost::TaskCost for PushTObstacleCost<D> {
    fn evaluate(
        &self,
        plan_state: &[f64],
        raw: &[f32],
        horizon: usize,
        from: usize,
    ) -> Vec<EnvCost> {
        PushTObstacleCost::evaluate(self, plan_state, raw, horizon, from)
    }

    /// Target points marching outward from the agent's observed position.
    fn radial_proposals(
        &self,
        plan_state: &[f64],
        spec: &crate::cost::ProposalSpec<'_>,
        horizon: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<Vec<f32>> {
        crate::cost::radial_targets(agent_of(plan_state).0, spec, horizon, rng)
    }

    fn has_goal(&self) -> bool {
        self.goal.is_some()
    }
}

#[cfg(test)]
mod tests;
