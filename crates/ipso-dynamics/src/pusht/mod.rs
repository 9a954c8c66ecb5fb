//! PushT planning models.
//!
//! # Planning state
//! A PushT planning state is 42 floats: `[obs_{t-1} (20), obs_t (20), agent_vx, agent_vy]`,
//! where each obs is the keypoint observation (9 block keypoints (x, y) then the agent (x, y),
//! pixels) and the velocity is the agent's, px/s (the runner reads it from the environment; a
//! learned model may ignore it). At the first step of an episode obs_{t-1} = obs_t. Every
//! model predicts one 20-wide keypoint observation per step.
//!
//! Models: [`oracle::OracleDynamics`] (the simulator itself) and [`model::LearnedDynamics`]
//! (an MLP trained on demonstrations and simulated pushes; [`mlp`], [`kernels`], [`adam`],
//! [`features`], [`data`], [`train`], [`io`], [`eval`]).

pub mod adam;
pub mod data;
pub mod eval;
pub mod features;
pub mod io;
pub mod kernels;
pub mod mlp;
pub mod model;
pub mod oracle;
pub mod train;

use ipso_envs::pusht::PushTParams;
use ipso_envs::pusht::shape::P2;

/// Width of one keypoint observation.
pub const OBS_DIM: usize = 20;
/// Width of the planning state: two observations and the agent velocity.
pub const PLAN_STATE_DIM: usize = 2 * OBS_DIM + 2;

/// Assemble a planning state from the previous and current observations and the agent velocity.
pub fn planning_state(prev: &[f64], cur: &[f64], agent_vel: P2) -> Vec<f64> {
    let mut s = Vec::with_capacity(PLAN_STATE_DIM);
    s.extend_from_slice(&prev[..OBS_DIM]);
    s.extend_from_slice(&cur[..OBS_DIM]);
    s.extend(agent_vel);
    s
}

/// The agent's current position and velocity in a planning state ([`planning_state`]'s layout).
pub fn agent_of(state: &[f64]) -> (P2, P2) {
    let w = OBS_DIM;
    (
        [state[2 * w - 2], state[2 * w - 1]],
        [state[2 * w], state[2 * w + 1]],
    )
}

/// The PD agent's per-axis linear step map over one env step: `(p', v') = M (p, v, target)`,
/// rows `[p' coefficients; v' coefficients]`, found by running the substep law on unit inputs.
fn pd_step_matrix(params: &PushTParams) -> [[f64; 3]; 2] {
    let run = |mut p: f64, mut v: f64, a: f64| {
        for _ in 0..params.substeps {
            v += (params.k_p * (a - p) + params.k_v * (0.0 - v)) * params.dt;
            p += v * params.dt;
        }
        [p, v]
    };
    let cols = [run(1.0, 0.0, 0.0), run(0.0, 1.0, 0.0), run(0.0, 0.0, 1.0)];
    [
        [cols[0][0], cols[1][0], cols[2][0]],
        [cols[0][1], cols[1][1], cols[2][1]],
    ]
}

/// The PD agent's env step on both axes ([`PdLaw::step`]), its step map computed once.
#[derive(Debug, Clone, Copy)]
pub struct PdLaw([[f64; 3]; 2]);

impl PdLaw {
    /// The law of the agent under `params`.
    pub fn new(params: &PushTParams) -> Self {
        Self(pd_step_matrix(params))
    }

    /// Position and velocity after one env step driving towards `target` from `pos` at `vel`
    /// (the agent is kinematic: nothing else moves it).
    pub fn step(&self, pos: P2, vel: P2, target: P2) -> (P2, P2) {
        let next = |row: [f64; 3], d: usize| row[0] * pos[d] + row[1] * vel[d] + row[2] * target[d];
        (
            std::array::from_fn(|d| next(self.0[0], d)),
            std::array::from_fn(|d| next(self.0[1], d)),
        )
    }
}

/// The agent velocity at step t recovered from its positions at t−1 and t and the action
/// applied at t−1 (the PD law is linear, so this is exact up to float rounding).
pub fn agent_velocity(params: &PushTParams, prev_pos: P2, pos: P2, prev_action: P2) -> P2 {
    let m = pd_step_matrix(params);
    std::array::from_fn(|d| {
        let v_prev = (pos[d] - m[0][0] * prev_pos[d] - m[0][2] * prev_action[d]) / m[0][1];
        m[1][0] * prev_pos[d] + m[1][1] * v_prev + m[1][2] * prev_action[d]
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipso_envs::pusht::PushT;

    #[test]
    fn velocity_recovery_matches_the_env() {
        let mut env = PushT::new(PushTParams::default());
        env.try_reset(3).unwrap();
        let actions = [[100.0, 200.0], [300.0, 120.0], [310.0, 400.0], [50.0, 60.0]];
        let (mut p, _) = env.agent();
        for a in actions {
            env.try_step(a).unwrap();
            let (q, v) = env.agent();
            let got = agent_velocity(env.params(), p, q, a);
            for d in 0..2 {
                assert!((got[d] - v[d]).abs() < 1e-6, "{got:?} vs {v:?}");
            }
            assert!(v[0].abs() + v[1].abs() > 1.0);
            p = q;
        }
    }

    #[test]
    fn the_pd_step_is_the_env_agent() {
        let mut env = PushT::new(PushTParams::default());
        env.try_reset(4).unwrap();
        let (mut p, mut v) = env.agent();
        let law = PdLaw::new(env.params());
        for a in [[100.0, 200.0], [300.0, 120.0], [310.0, 400.0]] {
            env.try_step(a).unwrap();
            (p, v) = law.step(p, v, a);
            let (q, w) = env.agent();
            for d in 0..2 {
                assert!((p[d] - q[d]).abs() < 1e-9 && (v[d] - w[d]).abs() < 1e-9);
            }
        }
        assert!(v[0].abs() + v[1].abs() > 1.0, "the agent moved");
    }

    #[test]
    fn planning_state_layout() {
        let a: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let b: Vec<f64> = (0..20).map(|i| 100.0 + i as f64).collect();
        let s = planning_state(&a, &b, [7.0, 8.0]);
        assert_eq!(s.len(), PLAN_STATE_DIM);
        assert_eq!(s[19], 19.0);
        assert_eq!(s[20], 100.0);
        assert_eq!(&s[40..], &[7.0, 8.0]);
        assert_eq!(agent_of(&s), ([118.0, 119.0], [7.0, 8.0]));
    }
}
