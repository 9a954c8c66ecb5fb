//! The controller seam: observation history in, an action chunk out. Policy, Planner, IPSO,
//! PHR and Guided are all controllers, so one runner evaluates them on identical trials.

use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_policy::obs::{Frames, ObsHistory};
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// What a controller sees at a replanning step.
pub struct Context<'a> {
    /// Raw observation history (To · obs_dim), oldest first (an image policy: the state
    /// part of each step).
    pub obs_history: &'a [f32],
    /// The history's frames (To, C, H, W) in [0, 1], for an image policy; None otherwise.
    pub frames: Option<Frames<'a>>,
    /// The planning state the dynamics model starts from (maze: the position).
    pub plan_state: &'a [f64],
    /// The trial's generator; every random draw of the controller comes from it.
    pub rng: &'a mut ChaCha8Rng,
}

impl<'a> Context<'a> {
    /// The observation the policy reads: the history and, for an image policy, its frames.
    pub fn observation(&self) -> ObsHistory<'a> {
        ObsHistory {
            states: self.obs_history,
            frames: self.frames,
        }
    }
}

/// What a controller decided.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Decision {
    /// Raw actions to execute now, (Ta, A) row-major.
    pub actions: Vec<f32>,
    /// Raw full sequences considered (policy samples, planner result), for pictures.
    pub samples: Vec<Vec<f32>>,
    /// True when the planner (CEM) chose the actions.
    pub planned: bool,
}

/// Observation history → action chunk.
pub trait Controller {
    /// Method name as it appears in tables.
    fn name(&self) -> &str;
    /// Choose the next action chunk.
    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError>;
    /// CEM's elite sequences (raw, H × A each, lowest cost first) of the last call when it
    /// planned, for pictures; empty otherwise and for controllers that do not plan.
    fn elites(&self) -> &[Vec<f32>] {
        &[]
    }
}

/// The slice of a full predicted sequence (H, A) that is executed now: Ta steps starting at
/// To − 1 (the window starts To − 1 steps in the past).
pub fn executed_slice<'s>(policy: &DiffusionPolicy, seq: &'s [f32]) -> &'s [f32] {
    let a = policy.action_dim();
    let start = (policy.meta.obs_steps - 1) * a;
    &seq[start..start + policy.meta.action_steps * a]
}

/// The diffusion policy alone: one sample per replan, its next Ta actions executed.
pub struct PolicyController {
    policy: Arc<DiffusionPolicy>,
}

impl PolicyController {
    /// Wrap a policy.
    pub fn new(policy: Arc<DiffusionPolicy>) -> Self {
        Self { policy }
    }
}

impl Controller for PolicyController {
    fn name(&self) -> &str {
        "policy"
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let seq = self.policy.sample_obs(&ctx.observation(), 1, ctx.rng)?;
        Ok(Decision {
            actions: executed_slice(&self.policy, &seq).to_vec(),
            samples: vec![seq],
            planned: false,
        })
    }
}
