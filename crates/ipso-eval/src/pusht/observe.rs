//! What the policy observes of a PushT trial, chosen from the policy itself ([`PolicyInput`]):
//! a keypoint policy the 20-value keypoint observation of each step; an image policy the
//! agent position and the 96 × 96 RGB frame of each step, rendered as the dataset's
//! `data/img` was (`ipso_envs::pusht::render::render_image`, obstacles not drawn), as CHW
//! floats in [0, 1] — byte for byte what its training read, before the policy's own mean/std
//! normalisation. The planning state and the environment cost see the keypoints either way.

use ipso_envs::pusht::keypoints::KEYPOINT_OBS_DIM;
use ipso_envs::pusht::render::render_image_chw;
use ipso_envs::pusht::{PushT, PushTObs, PushTParams};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_policy::obs::{Frames, ObsHistory};

/// Width of an image policy's state per step: the agent position (x, y), px.
pub const AGENT_STATE_DIM: usize = 2;

/// Channels of a PushT frame (RGB).
const CHANNELS: usize = 3;

/// What a PushT policy observes per step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PolicyInput {
    /// The keypoint observation (9 block keypoints, then the agent), px.
    Keypoints,
    /// The agent position and the `size` × `size` RGB frame.
    Pixels {
        /// Side of the frame, px (the environment's `image_size`, 96).
        size: usize,
    },
}

impl PolicyInput {
    /// The input `policy` reads in an environment of `params`: a keypoint policy needs 20
    /// values per step, an image policy 2 (the agent) and frames of 3 × `image_size` ×
    /// `image_size`; anything else is an error saying what was expected.
    pub fn for_policy(policy: &DiffusionPolicy, params: &PushTParams) -> Result<Self, PolicyError> {
        let (obs_dim, actions) = (policy.meta.obs_dim, policy.action_dim());
        if actions != 2 {
            return Err(PolicyError::Config(format!(
                "not a PushT policy: it acts in {actions} dimensions, PushT's actions are 2 (target x, y)"
            )));
        }
        let size = params.image_size;
        match policy.frame_shape() {
            None if obs_dim == KEYPOINT_OBS_DIM => Ok(Self::Keypoints),
            None => Err(PolicyError::Config(format!(
                "not a keypoint PushT policy (it observes {obs_dim} values per step, the keypoint observation has {KEYPOINT_OBS_DIM}) nor an image one (the agent's {AGENT_STATE_DIM} values and a frame)"
            ))),
            Some(_) if obs_dim != AGENT_STATE_DIM => Err(PolicyError::Config(format!(
                "not a PushT image policy: its state has {obs_dim} values per step, PushT's image policy observes the agent's {AGENT_STATE_DIM} (x, y) and a frame"
            ))),
            Some(chw) if chw != [CHANNELS, size, size] => Err(PolicyError::Config(format!(
                "the image policy observes {} x {} x {} (C x H x W) frames, PushT renders {CHANNELS} x {size} x {size}",
                chw[0], chw[1], chw[2]
            ))),
            Some(_) => Ok(Self::Pixels { size }),
        }
    }

    /// Values of one step's state.
    fn state_dim(self) -> usize {
        match self {
            Self::Keypoints => KEYPOINT_OBS_DIM,
            Self::Pixels { .. } => AGENT_STATE_DIM,
        }
    }

    /// The state (and frame; empty for keypoints) the policy sees of `env` observed as `obs`.
    fn observe(self, obs: &PushTObs, env: &PushT) -> (Vec<f32>, Vec<f32>) {
        match self {
            Self::Keypoints => (
                obs.keypoints.iter().map(|&v| v as f32).collect(),
                Vec::new(),
            ),
            Self::Pixels { size } => (
                obs.state[..AGENT_STATE_DIM]
                    .iter()
                    .map(|&v| v as f32)
                    .collect(),
                render_image_chw(&env.scene(), size),
            ),
        }
    }
}

/// The last To steps of what the policy observes, oldest first.
#[derive(Debug, Clone)]
pub struct InputHistory {
    input: PolicyInput,
    /// (To · state) raw states.
    states: Vec<f32>,
    /// (To, C, H, W) frames; empty for keypoints.
    frames: Vec<f32>,
}

impl InputHistory {
    /// A history of `steps` copies of the first observation `obs` of `env` (the reference
    /// pads the window's past with its first frame).
    pub fn new(input: PolicyInput, steps: usize, obs: &PushTObs, env: &PushT) -> Self {
        let (state, frame) = input.observe(obs, env);
        Self {
            input,
            states: state.repeat(steps),
            frames: frame.repeat(steps),
        }
    }

    /// Drop the oldest step and append the observation `obs` of `env`.
    pub fn push(&mut self, obs: &PushTObs, env: &PushT) {
        let (state, frame) = self.input.observe(obs, env);
        self.states.drain(..self.input.state_dim());
        self.states.extend(state);
        self.frames.drain(..frame.len());
        self.frames.extend(frame);
    }

    /// The raw state history (To · state), what a controller's `obs_history` holds.
    pub fn states(&self) -> &[f32] {
        &self.states
    }

    /// The frames, for an image policy.
    pub fn frames(&self) -> Option<Frames<'_>> {
        match self.input {
            PolicyInput::Keypoints => None,
            PolicyInput::Pixels { size } => Some(Frames {
                chw: [CHANNELS, size, size],
                data: &self.frames,
            }),
        }
    }

    /// The whole observation, as the policy reads it.
    pub fn observation(&self) -> ObsHistory<'_> {
        ObsHistory {
            states: self.states(),
            frames: self.frames(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_history_keeps_the_last_steps_of_state_and_frame() {
        let params = PushTParams::default();
        let mut env = PushT::new(params.clone());
        let obs0 = env.try_reset(7).unwrap();
        let input = PolicyInput::Pixels { size: 96 };
        let mut h = InputHistory::new(input, 2, &obs0, &env);
        let plane = 3 * 96 * 96;
        assert_eq!(h.frames().unwrap().data.len(), 2 * plane);
        let agent0 = [obs0.state[0] as f32, obs0.state[1] as f32];
        assert_eq!(h.states(), [agent0, agent0].concat());
        let step = env.try_step([300.0, 300.0]).unwrap();
        h.push(&step.obs, &env);
        let agent1 = [step.obs.state[0] as f32, step.obs.state[1] as f32];
        assert_ne!(agent0, agent1);
        assert_eq!(h.states(), [agent0, agent1].concat());
        let f = h.frames().unwrap().data;
        // The newest frame is the environment's own image observation, the oldest the reset's.
        env.set_image_obs(true);
        assert_eq!(&f[plane..], env.observe().image.unwrap().as_slice());
        assert_ne!(&f[..plane], &f[plane..]);
        let k = InputHistory::new(PolicyInput::Keypoints, 2, &obs0, &env);
        assert_eq!(k.states().len(), 2 * KEYPOINT_OBS_DIM);
        assert!(k.frames().is_none());
    }
}
