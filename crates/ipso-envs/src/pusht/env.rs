//! The PushT environment: PD-controlled agent, rapier world, seeded resets, observations,
//! coverage, success and obstacle violations, behind the crate's [`Env`] trait.

use super::coverage::{coverage, reward};
use super::keypoints::{KEYPOINT_OBS_DIM, keypoint_obs};
use super::obstacle::{Contact, Obstacle};
use super::params::PushTParams;
use super::render::{Scene, render_frame, render_image_chw};
use super::reset::ResetDraws;
use super::shape::{P2, Pose, legacy_origin};
use super::world::World;
use crate::{Env, Step, Violation};

/// Errors of PushT inputs a user controls.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PushTError {
    /// The reference seeds numpy's `RandomState`, which takes seeds in `[0, 2^32)`.
    #[error("PushT seed {0} is out of range: numpy's RandomState takes seeds in [0, 2^32)")]
    SeedOutOfRange(u64),
    /// A state or action holds NaN or an infinity.
    #[error("PushT {what} must be finite, got {values:?}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// The offending values.
        values: Vec<f64>,
    },
}

/// What the policy and the evaluation see after a reset or a step.
#[derive(Debug, Clone, PartialEq)]
pub struct PushTObs {
    /// [agent_x, agent_y, block_x, block_y, angle mod 2π] (block x, y = body origin).
    pub state: [f64; 5],
    /// 9 world keypoints flattened + agent (x, y).
    pub keypoints: [f64; KEYPOINT_OBS_DIM],
    /// Coverage of the goal by the block, in [0, 1].
    pub coverage: f64,
    /// Reward: clip(coverage / 0.95, 0, 1).
    pub reward: f64,
    /// The 96 x 96 policy image, CHW floats in [0, 1], when image observations are on.
    pub image: Option<Vec<f32>>,
}

/// The PushT task (see `spec/pusht.md`); deterministic for a seed.
///
/// ```
/// use ipso_envs::Env;
/// use ipso_envs::pusht::{PushT, PushTParams};
///
/// let mut env = PushT::new(PushTParams::default());
/// let first = env.try_reset(100_000)?; // the reference's first evaluation seed
/// assert_eq!(env.try_reset(100_000)?.state, first.state, "same seed, same start");
/// // Actions are target positions of the agent (pixels); the agent is driven towards them.
/// let step = env.step(&[first.state[0] + 10.0, first.state[1]]);
/// assert!(step.obs.state[0] > first.state[0]);
/// assert!((0.0..=1.0).contains(&step.obs.coverage));
/// # Ok::<(), ipso_envs::pusht::PushTError>(())
/// ```
pub struct PushT {
    /// Task parameters.
    params: PushTParams,
    /// Physics.
    world: World,
    /// Agent position, px.
    agent_pos: P2,
    /// Agent velocity, px/s.
    agent_vel: P2,
    /// Goal pose.
    goal: Pose,
    /// Env steps since the reset.
    steps: usize,
    /// Run-time obstacles (not seen by the policy image).
    obstacles: Vec<Obstacle>,
    /// Whether observations include the 96 x 96 image.
    with_image: bool,
    /// The last action applied (drawn as a cross in visualisation frames).
    last_action: Option<P2>,
    /// The bodies touching an obstacle at the last step's first contact (None: no contact).
    last_contact: Option<Contact>,
}

impl PushT {
    /// A new environment (at the state of seed 0 until the first reset).
    pub fn new(params: PushTParams) -> Self {
        let goal = params.goal();
        let world = World::new(&params, [256.0, 400.0], Pose::new(256.0, 300.0, 0.0));
        let mut env = Self {
            params,
            world,
            agent_pos: [256.0, 400.0],
            agent_vel: [0.0, 0.0],
            goal,
            steps: 0,
            obstacles: Vec::new(),
            with_image: false,
            last_action: None,
            last_contact: None,
        };
        env.reset_draws(&ResetDraws::from_seed(0));
        env
    }

    /// Turn the 96 x 96 image observation on or off (off by default: it costs a render).
    pub fn set_image_obs(&mut self, on: bool) {
        self.with_image = on;
    }

    /// The parameters.
    pub fn params(&self) -> &PushTParams {
        &self.params
    }

    /// Seeded reset as the reference does it; errors for seeds numpy would reject.
    pub fn try_reset(&mut self, seed: u64) -> Result<PushTObs, PushTError> {
        let s = u32::try_from(seed).map_err(|_| PushTError::SeedOutOfRange(seed))?;
        Ok(self.reset_draws(&ResetDraws::from_seed(s)))
    }

    /// Reset from given draws with the legacy placement (position set before angle, about the
    /// centre of gravity), then one physics substep with the agent at rest.
    pub fn reset_draws(&mut self, d: &ResetDraws) -> PushTObs {
        let o = legacy_origin(
            d.block_x as f64,
            d.block_y as f64,
            d.angle,
            self.params.block_cog,
        );
        self.place(
            [d.agent_x as f64, d.agent_y as f64],
            Pose::new(o[0], o[1], d.angle),
        )
    }

    /// Reset to a recorded state `[ax, ay, bx, by, angle]` with the block's angle set before
    /// its position (the body origin lands exactly at (bx, by)), then one physics substep.
    pub fn reset_to_state(&mut self, state: [f64; 5]) -> Result<PushTObs, PushTError> {
        if state.iter().any(|v| !v.is_finite()) {
            return Err(PushTError::NonFinite {
                what: "state",
                values: state.to_vec(),
            });
        }
        Ok(self.place(
            [state[0], state[1]],
            Pose::new(state[2], state[3], state[4]),
        ))
    }

    /// Restore a mid-episode state: agent position and velocity, block at rest at `block`
    /// (as observed: no extra substep, the next [`PushT::try_step`] starts from it). Used by
    /// simulator-backed planning models; contact warm-start impulses are not restored.
    pub fn set_state(&mut self, agent: P2, agent_vel: P2, block: Pose) -> Result<(), PushTError> {
        let v = [
            agent[0],
            agent[1],
            agent_vel[0],
            agent_vel[1],
            block.x,
            block.y,
            block.angle,
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(PushTError::NonFinite {
                what: "state",
                values: v.to_vec(),
            });
        }
        self.world = World::new(&self.params, agent, block);
        self.agent_pos = agent;
        self.agent_vel = agent_vel;
        self.steps = 0;
        self.last_action = None;
        self.last_contact = None;
        Ok(())
    }

    /// Fresh world with the given agent position and block pose, then one substep.
    fn place(&mut self, agent: P2, block: Pose) -> PushTObs {
        self.world = World::new(&self.params, agent, block);
        self.agent_pos = agent;
        self.agent_vel = [0.0, 0.0];
        self.steps = 0;
        self.last_action = None;
        self.last_contact = None;
        self.world.substep(self.agent_pos, self.agent_vel);
        self.observe()
    }

    /// Apply one action (target agent position, px; not clipped), checking for obstacle
    /// contact after every substep.
    pub fn try_step(&mut self, action: P2) -> Result<Step<PushTObs>, PushTError> {
        if !(action[0].is_finite() && action[1].is_finite()) {
            return Err(PushTError::NonFinite {
                what: "action",
                values: action.to_vec(),
            });
        }
        let p = &self.params;
        let (kp, kv, dt) = (p.k_p, p.k_v, p.dt);
        let mut violation = None;
        self.last_contact = None;
        for _ in 0..p.substeps {
            for ((p, v), a) in self
                .agent_pos
                .iter_mut()
                .zip(&mut self.agent_vel)
                .zip(action)
            {
                let acc = kp * (a - *p) + kv * (0.0 - *v);
                *v += acc * dt;
                *p += *v * dt;
            }
            self.world.substep(self.agent_pos, self.agent_vel);
            if violation.is_none() {
                self.last_contact = self.obstacle_contact();
                if self.last_contact.is_some() {
                    violation = Some(Violation::Obstacle);
                }
            }
        }
        self.steps += 1;
        self.last_action = Some(action);
        let obs = self.observe();
        let success = obs.coverage > self.params.success_threshold;
        Ok(Step {
            obs,
            success,
            violation,
        })
    }

    /// True when the agent or the block touches any obstacle now.
    pub fn touches_obstacle(&self) -> bool {
        self.obstacle_contact().is_some()
    }

    /// Which bodies touched an obstacle when the last step first touched one (None: it did
    /// not): the contact that made its violation.
    pub fn last_contact(&self) -> Option<Contact> {
        self.last_contact
    }

    /// Which bodies touch an obstacle now (any of them; None: neither).
    pub fn obstacle_contact(&self) -> Option<Contact> {
        let block = self.world.block_pose();
        let (mut agent, mut blk) = (false, false);
        for o in &self.obstacles {
            if let Some(c) = o.contact(self.agent_pos, self.params.agent_radius, &block) {
                agent |= c.agent();
                blk |= c.block();
            }
        }
        Contact::of(agent, blk)
    }

    /// The observation of the current state.
    pub fn observe(&self) -> PushTObs {
        let block = self.world.block_pose();
        let cov = coverage(&block, &self.goal);
        PushTObs {
            state: self.state(),
            keypoints: keypoint_obs(&block, self.agent_pos),
            coverage: cov,
            reward: reward(cov, self.params.success_threshold),
            image: self
                .with_image
                .then(|| render_image_chw(&self.scene(), self.params.image_size)),
        }
    }

    /// State vector [agent_x, agent_y, block_x, block_y, angle mod 2π].
    pub fn state(&self) -> [f64; 5] {
        let b = self.world.block_pose();
        let a = b.angle.rem_euclid(std::f64::consts::TAU);
        [self.agent_pos[0], self.agent_pos[1], b.x, b.y, a]
    }

    /// The block's body-origin pose (angle unwrapped).
    pub fn block_pose(&self) -> Pose {
        self.world.block_pose()
    }

    /// Agent position and velocity.
    pub fn agent(&self) -> (P2, P2) {
        (self.agent_pos, self.agent_vel)
    }

    /// The goal pose.
    pub fn goal(&self) -> Pose {
        self.goal
    }

    /// Env steps since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// True once the episode has used its step limit (`max_steps`, 300 by default).
    pub fn truncated(&self) -> bool {
        self.steps >= self.params.max_steps
    }

    /// Replace the run-time obstacles (kept across resets until replaced).
    pub fn set_obstacles(&mut self, obstacles: Vec<Obstacle>) {
        self.obstacles = obstacles;
    }

    /// The run-time obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// What a renderer needs of the current state.
    pub fn scene(&self) -> Scene<'_> {
        Scene {
            params: &self.params,
            agent: self.agent_pos,
            block: self.world.block_pose(),
            goal: self.goal,
            obstacles: &self.obstacles,
            action: self.last_action,
        }
    }

    /// The 512 x 512 visualisation frame (RGB, row-major HWC), obstacles in red.
    pub fn render(&self) -> Vec<u8> {
        render_frame(&self.scene())
    }
}

impl Env for PushT {
    type Obs = PushTObs;
    type Action = P2;

    /// Seeded reset; seeds at or above 2^32 (which numpy rejects) are reduced mod 2^32 —
    /// use [`PushT::try_reset`] to get an error instead.
    fn reset(&mut self, seed: u64) -> PushTObs {
        self.reset_draws(&ResetDraws::from_seed(seed as u32))
    }

    /// One step; a non-finite action leaves the state unchanged and reports a wall violation
    /// (use [`PushT::try_step`] to get the error instead).
    fn step(&mut self, action: &P2) -> Step<PushTObs> {
        self.try_step(*action).unwrap_or_else(|_| Step {
            obs: self.observe(),
            success: false,
            violation: Some(Violation::Wall),
        })
    }
}
