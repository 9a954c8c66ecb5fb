//! The maze's environment cost G and radial proposals.
//!
//! G counts the predicted steps whose segment touches an obstacle cell (the indicator summed
//! over the sequence); an optional smooth margin term Σ relu(margin − sdf) gives CEM a slope to
//! follow. Predictions start at the agent's position with the first executed step (index
//! To − 1 of the sequence).

use crate::extensions::redirect::Retarget;
use crate::phases::{Phase, timed};
use ipso_dynamics::DynamicsModel;
use ipso_dynamics::maze::MazeDynamics;
use ipso_envs::maze::{Cell, MazeLayout, MazeParams, ObstacleSet};
use rand::Rng;
use rand_distr::StandardNormal;

/// The environment cost of the maze with run-time obstacles.
#[derive(Debug, Clone)]
pub struct MazeObstacleCost {
    /// The analytic dynamics.
    pub dynamics: MazeDynamics,
    /// Obstacles known to the planner.
    pub obstacles: ObstacleSet,
    /// Agent radius used for contact (cells).
    pub agent_radius: f64,
    /// Margin of the smooth penalty (cells).
    pub margin: f64,
    /// Size of the maze (rows, columns): goals moved by the `redirected_samples` extension
    /// are kept inside its bounding box.
    /// It says nothing about the walls, which the planners do not know.
    pub extent: [f64; 2],
}

/// G, the smooth margin penalty, the goal distance and the predicted finish of one sequence.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EnvCost {
    /// Number of predicted steps touching an obstacle.
    pub violations: f64,
    /// Σ relu(margin − sdf) over the predicted positions.
    pub margin: f64,
    /// How far the predicted end of the sequence is from the task's goal (task units; 0 for a
    /// task cost that is not given a goal, as the maze's): what IPSO's `w_goal` weighs.
    pub goal: f64,
    /// The first predicted step (0-based, counted from the first predicted one) at which the
    /// task is predicted done (PushT: the fitted block pose covers the goal past the success
    /// threshold); None when it is not, or when the task cost does not report it.
    pub finish: Option<usize>,
}

impl MazeObstacleCost {
    /// The planners' cost on `layout` with the new obstacle `cells`: the task's dynamics and
    /// agent radius ([`MazeParams`] defaults) and a margin of 0.3 cells, the evaluation's.
    pub fn new(layout: &MazeLayout, cells: impl IntoIterator<Item = Cell>) -> Self {
        let params = MazeParams::default();
        Self {
            dynamics: MazeDynamics {
                max_step: params.max_step,
            },
            obstacles: ObstacleSet::from_cells(cells),
            agent_radius: params.agent_radius,
            margin: 0.3,
            extent: [layout.rows() as f64, layout.cols() as f64],
        }
    }

    /// Costs of raw displacement sequences (N, H, 2), predicted from `pos` starting at step
    /// `from` of each sequence.
    pub fn evaluate(&self, pos: &[f64], raw: &[f32], horizon: usize, from: usize) -> Vec<EnvCost> {
        let mut states = Vec::new();
        let tail = crate::cost::executed_tails(raw, horizon, 2, from);
        let h = horizon - from;
        timed(Phase::Dynamics, || {
            self.dynamics.predict(pos, &tail, h, &mut states)
        });
        states
            .chunks_exact(h * 2)
            .map(|traj| {
                let mut prev = [pos[0], pos[1]];
                let mut c = EnvCost::default();
                for p in traj.chunks_exact(2) {
                    let p = [p[0], p[1]];
                    if self
                        .obstacles
                        .first_contact(prev, p, self.agent_radius)
                        .is_some()
                    {
                        c.violations += 1.0;
                    }
                    let d = self.obstacles.signed_distance(p);
                    if d.is_finite() {
                        c.margin += (self.margin - d).max(0.0);
                    }
                    prev = p;
                }
                c
            })
            .collect()
    }
}

/// Radial proposals in raw units: `m` constant-displacement sequences of `horizon` steps in
/// directions spread over the circle, at the given speeds (cycled), then `rounds` of Gaussian
/// perturbation (std `noise` per step) each followed by a 3-tap moving average in time.
pub fn radial_proposals(
    m: usize,
    horizon: usize,
    speeds: &[f64],
    rounds: usize,
    noise: f64,
    rng: &mut impl Rng,
) -> Vec<Vec<f32>> {
    let offset: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    (0..m)
        .map(|i| {
            let angle = offset + std::f64::consts::TAU * i as f64 / m as f64;
            let v = speeds[i % speeds.len().max(1)];
            let mut seq: Vec<f64> = (0..horizon)
                .flat_map(|_| [v * angle.sin(), v * angle.cos()])
                .collect();
            for _ in 0..rounds {
                for x in seq.iter_mut() {
                    *x += noise * rng.sample::<f64, _>(StandardNormal);
                }
                seq = moving_average3(&seq, 2, 0);
            }
            seq.into_iter().map(|x| x as f32).collect()
        })
        .collect()
}

/// The 3-tap moving average along time of `x`, laid out as steps of `width` values, from step
/// `from` on: each step becomes the mean of itself and its neighbours, an end step counting
/// itself for the missing one. Steps before `from` are copied and not averaged in.
pub(crate) fn moving_average3(x: &[f64], width: usize, from: usize) -> Vec<f64> {
    let h = x.len() / width.max(1);
    let mut out = x.to_vec();
    for t in from..h {
        let lo = t.saturating_sub(1).max(from);
        let hi = (t + 1).min(h - 1);
        for d in 0..width {
            let at = |k: usize| x[k * width + d];
            out[t * width + d] = (at(lo) + at(t) + at(hi)) / 3.0;
        }
    }
    out
}

impl crate::cost::TaskCost for MazeObstacleCost {
    fn evaluate(
        &self,
        plan_state: &[f64],
        raw: &[f32],
        horizon: usize,
        from: usize,
    ) -> Vec<EnvCost> {
        MazeObstacleCost::evaluate(self, plan_state, raw, horizon, from)
    }

    /// Constant displacements (the maze's actions), see [`radial_proposals`].
    fn radial_proposals(
        &self,
        _plan_state: &[f64],
        spec: &crate::cost::ProposalSpec<'_>,
        horizon: usize,
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<Vec<f32>> {
        radial_proposals(
            spec.count,
            horizon,
            spec.speeds,
            spec.noise_rounds,
            spec.noise_std,
            rng,
        )
    }

    fn retarget(&self) -> Option<std::sync::Arc<dyn Retarget>> {
        Some(std::sync::Arc::new(MazeRetarget {
            extent: self.extent,
        }))
    }
}

/// The maze's goal mover for the `redirected_samples` extension: the goal, part of the maze
/// observation, moved to points around the agent inside the maze's bounding box.
#[derive(Debug, Clone, Copy)]
pub struct MazeRetarget {
    /// Size of the maze (rows, columns).
    pub extent: [f64; 2],
}

impl Retarget for MazeRetarget {
    /// The observation is (row, col, goal row, goal col) per step: every step's goal is replaced
    /// by a point at one of `distances` (cycled) from the agent, directions spread over the
    /// circle from a random offset, clamped to the maze's bounding box.
    fn retargeted(
        &self,
        obs_history: &[f32],
        plan_state: &[f64],
        count: usize,
        distances: &[f64],
        rng: &mut rand_chacha::ChaCha8Rng,
    ) -> Vec<f32> {
        if distances.is_empty() || !obs_history.len().is_multiple_of(4) {
            return Vec::new();
        }
        let offset: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let mut out = Vec::with_capacity(count * obs_history.len());
        for i in 0..count {
            let angle = offset + std::f64::consts::TAU * i as f64 / count as f64;
            let d = distances[i % distances.len()];
            let goal = [
                (plan_state[0] + d * angle.sin()).clamp(0.0, self.extent[0] - 1.0),
                (plan_state[1] + d * angle.cos()).clamp(0.0, self.extent[1] - 1.0),
            ];
            out.extend(with_goal(obs_history, [goal[0] as f32, goal[1] as f32]));
        }
        out
    }

    /// Reached: the agent within half a cell of the moved goal.
    fn keep_goal(
        &self,
        obs_history: &[f32],
        plan_state: &[f64],
        moved: &[f32],
    ) -> Option<Vec<f32>> {
        if moved.len() < 4 || !obs_history.len().is_multiple_of(4) {
            return None;
        }
        let goal = &moved[moved.len() - 2..];
        let dist = (plan_state[0] - goal[0] as f64).hypot(plan_state[1] - goal[1] as f64);
        (dist >= 0.5).then(|| with_goal(obs_history, [goal[0], goal[1]]))
    }
}

/// A maze observation history (row, col, goal row, goal col per step) with every step's goal
/// replaced by `goal`.
fn with_goal(obs_history: &[f32], goal: [f32; 2]) -> Vec<f32> {
    obs_history
        .chunks_exact(4)
        .flat_map(|step| [step[0], step[1], goal[0], goal[1]])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn cost() -> MazeObstacleCost {
        MazeObstacleCost {
            dynamics: MazeDynamics { max_step: 0.2 },
            obstacles: ObstacleSet::from_cells([(1, 3)]),
            agent_radius: 0.0,
            margin: 0.3,
            extent: [9.0, 12.0],
        }
    }

    #[test]
    fn counts_steps_through_the_obstacle_and_skips_the_past() {
        // From (1, 1) moving +0.2 columns per step for 10 steps: x = 1.2 … 3.0. The obstacle
        // square spans columns 2.5..3.5, so the steps 2.4→2.6, 2.6→2.8 and 2.8→3.0 touch it.
        let mut seq = vec![0.0f32; 2];
        for _ in 0..10 {
            seq.extend([0.0, 0.2]);
        }
        let c = cost().evaluate(&[1.0, 1.0], &seq, 11, 1);
        assert_eq!(c[0].violations, 3.0);
        assert!(c[0].margin > 0.0);
        // Moving away never touches it.
        let away: Vec<f32> = (0..11).flat_map(|_| [0.0, -0.2]).collect();
        let c = cost().evaluate(&[1.0, 2.0], &away, 11, 1);
        assert_eq!(c[0].violations, 0.0);
        assert_eq!(c[0].margin, 0.0);
    }

    #[test]
    fn retargeted_observations_move_only_the_goal_around_the_agent() {
        let c = MazeRetarget {
            extent: cost().extent,
        };
        let history = [1.0f32, 2.0, 7.0, 10.0, 1.2, 2.1, 7.0, 10.0];
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let obs = c.retargeted(&history, &[1.2, 2.1], 6, &[2.0, 4.0], &mut rng);
        assert_eq!(obs.len(), 6 * history.len());
        let mut clamped = 0;
        for (i, h) in obs.chunks_exact(history.len()).enumerate() {
            let steps: Vec<&[f32]> = h.chunks_exact(4).collect();
            // Positions kept, the same goal in every step, inside the 9 x 12 box.
            assert_eq!([steps[0][0], steps[0][1]], [1.0, 2.0]);
            assert_eq!([steps[1][0], steps[1][1]], [1.2, 2.1]);
            assert_eq!(steps[0][2..], steps[1][2..]);
            let (g0, g1) = (steps[0][2] as f64, steps[0][3] as f64);
            assert!((0.0..=8.0).contains(&g0) && (0.0..=11.0).contains(&g1));
            let d = (g0 - 1.2).hypot(g1 - 2.1);
            let want = [2.0, 4.0][i % 2];
            if (d - want).abs() > 1e-5 {
                // Only a goal pushed back into the box may be nearer.
                assert!(d < want && (g0 == 0.0 || g1 == 0.0), "goal {i} at {d}");
                clamped += 1;
            }
        }
        assert!(clamped < 6);
        // A task without targets in its observation (wrong width) gets none.
        assert!(
            c.retargeted(&[1.0, 2.0, 3.0], &[1.0, 2.0], 4, &[2.0], &mut rng)
                .is_empty()
        );
    }

    #[test]
    fn a_kept_goal_follows_the_agent_until_it_is_reached() {
        let c = MazeRetarget {
            extent: cost().extent,
        };
        // A redirected history asking for the goal (3, 2); the agent has since moved on.
        let redirected = [1.0f32, 2.0, 3.0, 2.0, 1.2, 2.0, 3.0, 2.0];
        let now = [1.4f32, 2.0, 7.0, 10.0, 1.6, 2.0, 7.0, 10.0];
        let kept = c.keep_goal(&now, &[1.6, 2.0], &redirected).unwrap();
        assert_eq!(kept, [1.4, 2.0, 3.0, 2.0, 1.6, 2.0, 3.0, 2.0]);
        // Within half a cell of (3, 2): reached, nothing kept.
        assert!(c.keep_goal(&now, &[2.6, 2.1], &redirected).is_none());
        assert!(c.keep_goal(&now, &[2.4, 2.0], &redirected).is_some());
    }

    #[test]
    fn the_moving_average_repeats_the_ends_and_skips_the_past() {
        // One value per step: 0, 3, 6, 9. From step 0: (0+0+3)/3, (0+3+6)/3, (3+6+9)/3,
        // (6+9+9)/3. From step 2 the first two are copied and step 1 is not averaged in.
        let x = [0.0, 3.0, 6.0, 9.0];
        assert_eq!(moving_average3(&x, 1, 0), [1.0, 3.0, 6.0, 8.0]);
        assert_eq!(moving_average3(&x, 1, 2), [0.0, 3.0, 7.0, 8.0]);
        // Two values per step are averaged separately.
        let y = [0.0, 1.0, 3.0, 1.0, 6.0, 1.0];
        assert_eq!(moving_average3(&y, 2, 0), [1.0, 1.0, 3.0, 1.0, 5.0, 1.0]);
    }

    #[test]
    fn radial_proposals_spread_over_directions() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let p = radial_proposals(8, 16, &[0.15], 0, 0.0, &mut rng);
        assert_eq!(p.len(), 8);
        let mut angles: Vec<f64> = p.iter().map(|s| (s[0] as f64).atan2(s[1] as f64)).collect();
        angles.sort_by(f64::total_cmp);
        for w in angles.windows(2) {
            assert!((w[1] - w[0] - std::f64::consts::TAU / 8.0).abs() < 1e-4);
        }
        let speed = (p[0][0].powi(2) + p[0][1].powi(2)).sqrt();
        assert!((speed - 0.15).abs() < 1e-6);
    }
}
