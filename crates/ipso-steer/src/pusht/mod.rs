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
//! with the first executed step (index `from` of each sequence), as in [`crate::maze`]. The
//! redirected observations live in `redirect.rs`.

mod redirect;

use crate::maze::EnvCost;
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
}

/// Clearances of one predicted step to one obstacle: (agent disc, block T), px (negative =
/// overlapping). With `prev` (the agent's position before this step) the agent's is the
/// clearance of its whole step, from `prev` to `agent`.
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
        self.cost_of_paths(None, predicted, horizon)
    }

    /// As [`Self::cost_of_predictions`]; with `start` (the agent's position before the first
    /// predicted step) the agent disc is checked along each step's segment ([`Self::swept`]).
    fn cost_of_paths(
        &self,
        start: Option<[f64; 2]>,
        predicted: &[f64],
        horizon: usize,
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
                    if let Some((goal, need)) = &self.finish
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
                if let (Some(goal), Some(last)) = (&self.goal, traj.chunks_exact(w).last()) {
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
        let tail: Vec<f32> = raw
            .chunks_exact(horizon * 2)
            .flat_map(|s| s[from * 2..].iter().copied())
            .collect();
        let h = horizon - from;
        if h == 0 {
            return vec![EnvCost::default(); raw.len() / (horizon * 2).max(1)];
        }
        let mut pred = Vec::new();
        self.dynamics.predict(state, &tail, h, &mut pred);
        let start = (self.swept && state.len() >= 2 * KEYPOINT_OBS_DIM).then(|| agent_of(state).0);
        self.cost_of_paths(start, &pred, h)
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

    fn redirects(&self) -> bool {
        true
    }

    fn has_goal(&self) -> bool {
        self.goal.is_some()
    }

    /// See [`redirect::redirected_histories`].
    fn redirected_observations(
        &self,
        obs_history: &[f32],
        _plan_state: &[f64],
        count: usize,
        distances: &[f64],
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<f32> {
        redirect::redirected_histories(obs_history, count, distances, rng)
    }

    /// The real history shifted by the chosen redirect's offset, for as many replans as the
    /// controller allows: the goal the shifted policy pushes towards is not known to the
    /// planner, so there is no "reached" test.
    fn keep_target(
        &self,
        obs_history: &[f32],
        _plan_state: &[f64],
        redirected: &[f32],
        made_from: &[f32],
    ) -> Option<Vec<f32>> {
        redirect::kept_history(obs_history, redirected, made_from)
    }

    fn unredirect(&self, obs_history: &[f32], redirected: &[f32], seq: &mut [f32]) {
        redirect::shift_back(obs_history, redirected, seq);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipso_dynamics::pusht::eval::NoMotion;
    use ipso_dynamics::pusht::oracle::OracleDynamics;
    use ipso_dynamics::pusht::planning_state;
    use ipso_envs::pusht::Pose;
    use ipso_envs::pusht::keypoints::keypoint_obs;

    fn cost<D>(dynamics: D, center: [f64; 2]) -> PushTObstacleCost<D> {
        PushTObstacleCost {
            dynamics,
            obstacles: vec![Obstacle {
                center,
                radius: 20.0,
            }],
            agent_radius: 15.0,
            margin: 10.0,
            goal: None,
            finish: None,
            swept: false,
        }
    }

    /// Block far in the top-left corner, agent at (300, 300) at rest.
    fn state() -> Vec<f64> {
        let o = keypoint_obs(&Pose::new(90.0, 60.0, 0.0), [300.0, 300.0]);
        planning_state(&o, &o, [0.0, 0.0])
    }

    #[test]
    fn agent_through_the_obstacle_is_counted() {
        // Targets marching +10 px/step in x from the agent, through an obstacle at (400, 300).
        let seq: Vec<f32> = (1..=20)
            .flat_map(|k| [300.0 + 10.0 * k as f32, 300.0])
            .collect();
        let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 0);
        // The agent (lagging its targets) spends several steps within 35 px of x = 400.
        assert!(c[0].violations >= 3.0, "{:?}", c[0]);
        assert!(c[0].violations < 20.0, "{:?}", c[0]);
        assert!(c[0].margin > 0.0);
        // Far away (the agent goes the other way): nothing.
        let away: Vec<f32> = (1..=20)
            .flat_map(|k| [300.0 - 5.0 * k as f32, 300.0 + 5.0 * k as f32])
            .collect();
        let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &away, 20, 0);
        assert_eq!(c[0], EnvCost::default());
    }

    #[test]
    fn goal_distance_is_the_mean_keypoint_distance_after_the_last_predicted_step() {
        use ipso_envs::pusht::keypoints::world_keypoints;
        // Nothing moves, so the last predicted step is the block at (90, 60, 0): a goal pose
        // shifted by (30, 40) without turning is 50 px away at every keypoint.
        let mut c = cost(NoMotion, [400.0, 400.0]);
        assert_eq!(c.evaluate(&state(), &[300.0; 6], 3, 0)[0].goal, 0.0);
        c.goal = Some(world_keypoints(&Pose::new(120.0, 100.0, 0.0)));
        let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
        assert!((r[0].goal - 50.0).abs() < 1e-9, "{:?}", r[0]);
        // Turned by π about its own origin, keypoint k moves by 2|k| (the local keypoints'
        // mean norm, doubled).
        c.goal = Some(world_keypoints(&Pose::new(
            90.0,
            60.0,
            std::f64::consts::PI,
        )));
        let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
        let local = ipso_envs::pusht::keypoints::LOCAL_KEYPOINTS;
        let expect = local.iter().map(|k| 2.0 * k[0].hypot(k[1])).sum::<f64>() / 9.0;
        assert!(
            (r[0].goal - expect).abs() < 1e-6,
            "{} vs {expect}",
            r[0].goal
        );
        // The oracle pushes the block: targets driving the agent from the left into the T's
        // bar (x 90..210, y 200..230 at pose (150, 200, 0)) towards +x move it, so a goal
        // 100 px along +x gets nearer than with the agent standing still.
        let push: Vec<f32> = (1..=16)
            .flat_map(|k| [75.0 + 8.0 * k as f32, 215.0])
            .collect();
        let o = keypoint_obs(&Pose::new(150.0, 200.0, 0.0), [75.0, 215.0]);
        let st = planning_state(&o, &o, [0.0, 0.0]);
        let mut c = cost(OracleDynamics::default(), [450.0, 450.0]);
        c.goal = Some(world_keypoints(&Pose::new(250.0, 200.0, 0.0)));
        let still: Vec<f32> = (1..=16).flat_map(|_| [75.0f32, 215.0]).collect();
        let both: Vec<f32> = push.iter().chain(&still).copied().collect();
        let r = c.evaluate(&st, &both, 16, 0);
        assert!((r[1].goal - 100.0).abs() < 1e-6, "{:?}", r[1]);
        assert!(r[0].goal < 90.0, "{:?}", r[0]);
    }

    #[test]
    fn the_finish_is_the_first_predicted_step_past_the_success_coverage() {
        // The T (3600 px² bar, 120 wide, plus a 2700 px² stem, 90 tall) shifted d px along x
        // from the goal loses d·(30 + 90) px² of 6300: 2 px covers 0.962, 3 px 0.943.
        let goal = Pose::new(256.0, 256.0, 0.0);
        let at = |dx: f64| {
            let o = keypoint_obs(&Pose::new(256.0 - dx, 256.0, goal.angle), [450.0, 60.0]);
            planning_state(&o, &o, [0.0, 0.0])
        };
        // Three steps of the agent standing still, far from the block.
        const STILL: [f32; 6] = [450.0, 60.0, 450.0, 60.0, 450.0, 60.0];
        fn finish<D: DynamicsModel>(c: &PushTObstacleCost<D>, st: &[f64]) -> Option<usize> {
            c.evaluate(st, &STILL, 3, 0)[0].finish
        }
        let mut c = cost(NoMotion, [60.0, 450.0]);
        assert_eq!(finish(&c, &at(0.0)), None, "not asked");
        c.finish = Some((goal, 0.95));
        assert_eq!(finish(&c, &at(0.0)), Some(0));
        assert_eq!(finish(&c, &at(2.0)), Some(0));
        assert_eq!(finish(&c, &at(3.0)), None);
        // Sliding 1 px a step towards the goal: from 4 px off, 3 px after the first predicted
        // step, 2 px after the second; from 2 px off it is done at once.
        let mut c = cost(CREEP, [60.0, 450.0]);
        c.finish = Some((goal, 0.95));
        assert_eq!(finish(&c, &at(4.0)), Some(1));
        assert_eq!(finish(&c, &at(2.0)), Some(0));
        assert_eq!(finish(&c, &at(6.0)), None, "3 px off after the last step");
        // Two sequences at once: each has its own finish.
        let two: Vec<f32> = STILL.iter().chain(&STILL).copied().collect();
        let r = c.evaluate(&at(4.0), &two, 3, 0);
        assert_eq!((r[0].finish, r[1].finish), (Some(1), Some(1)));
    }

    /// A test model: nothing moves, then `.0` edits each predicted step (its index from the
    /// first predicted one, the observation, the step's action).
    struct Scripted(fn(usize, &mut [f64], &[f32]));

    impl DynamicsModel for Scripted {
        fn state_dim(&self) -> usize {
            NoMotion.state_dim()
        }
        fn predicted_dim(&self) -> usize {
            KEYPOINT_OBS_DIM
        }
        fn action_dim(&self) -> usize {
            2
        }
        fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
            NoMotion.predict(state, actions, horizon, out);
            for (k, (obs, a)) in out
                .chunks_exact_mut(KEYPOINT_OBS_DIM)
                .zip(actions.chunks_exact(2))
                .enumerate()
            {
                (self.0)(k % horizon, obs, a);
            }
        }
    }

    /// The agent arrives at each target at once.
    const TELEPORT: Scripted = Scripted(|_, obs, a| {
        obs[18] = a[0] as f64;
        obs[19] = a[1] as f64;
    });

    /// The block slides 1 px along +x per step.
    const CREEP: Scripted = Scripted(|k, obs, _| {
        for x in obs[..18].iter_mut().step_by(2) {
            *x += (k + 1) as f64;
        }
    });

    #[test]
    fn a_swept_agent_touches_an_obstacle_it_passes_between_two_steps() {
        // The block far away; the agent jumps from (200, 300) over an obstacle at (250, 300)
        // to (300, 300), then to (350, 300): both predicted positions keep 15 px of clearance.
        let o = keypoint_obs(&Pose::new(90.0, 60.0, 0.0), [200.0, 300.0]);
        let st = planning_state(&o, &o, [0.0, 0.0]);
        let jumps = [300.0f32, 300.0, 350.0, 300.0];
        let mut c = cost(TELEPORT, [250.0, 300.0]);
        let at_steps = c.evaluate(&st, &jumps, 2, 0)[0];
        assert_eq!(at_steps, EnvCost::default());
        c.swept = true;
        let swept = c.evaluate(&st, &jumps, 2, 0)[0];
        // The first segment passes through the centre: clearance −35 px, margin 10 + 35.
        assert_eq!(swept.violations, 1.0);
        assert!((swept.margin - 45.0).abs() < 1e-9, "{swept:?}");
        // Without a start (predictions alone) nothing is swept.
        let mut pred = Vec::new();
        TELEPORT.predict(&st, &jumps, 2, &mut pred);
        assert_eq!(c.cost_of_predictions(&pred, 2)[0], at_steps);
        // A jump that stays clear is clear swept too.
        let aside = [200.0f32, 350.0, 300.0, 350.0];
        assert_eq!(c.evaluate(&st, &aside, 2, 0)[0].violations, 0.0);
    }

    #[test]
    fn skips_the_steps_before_from() {
        // Steps 0..10 sit on the obstacle in the sequence but are already executed; the rest
        // stay at the (distant) agent position.
        let mut seq: Vec<f32> = (0..10).flat_map(|_| [400.0, 300.0]).collect();
        seq.extend((0..10).flat_map(|_| [300.0f32, 300.0]));
        let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 10);
        assert_eq!(c[0].violations, 0.0);
        let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 0);
        assert!(c[0].violations > 0.0);
    }

    #[test]
    fn block_overlapping_the_obstacle_is_counted() {
        // Nothing moves; the T's stem (x 75..105, y 90..180 at pose (90, 60, 0)) overlaps a
        // disc centred 10 px right of it, while the agent is far away.
        let c = cost(NoMotion, [115.0, 150.0]);
        let r = c.evaluate(&state(), &[300.0, 300.0, 300.0, 300.0, 300.0, 300.0], 3, 0);
        assert_eq!(r[0].violations, 3.0);
        // The same obstacle 40 px from the stem: clear, but inside the margin? 40 − 20 = 20 > 10.
        let c = cost(NoMotion, [145.0, 150.0]);
        let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
        assert_eq!(r[0], EnvCost::default());
        // 28 px from the stem: clear by 8 px, so only the margin term (2 px per step).
        let c = cost(NoMotion, [133.0, 150.0]);
        let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
        assert_eq!(r[0].violations, 0.0);
        assert!((r[0].margin - 6.0).abs() < 1e-9, "{:?}", r[0]);
    }

    #[test]
    fn a_rotated_block_fitted_from_noisy_keypoints_is_still_seen() {
        let pose = Pose::new(250.0, 250.0, 1.0);
        let mut o = keypoint_obs(&pose, [450.0, 450.0]);
        for (i, v) in o.iter_mut().take(18).enumerate() {
            *v += if i % 2 == 0 { 0.7 } else { -0.6 };
        }
        // The centre of gravity of the block lies inside the T: an obstacle there touches.
        let cog = pose.apply([0.0, 45.0]);
        let c = cost(NoMotion, cog);
        let r = c.cost_of_predictions(&o, 1);
        assert_eq!(r[0].violations, 1.0);
    }
}
