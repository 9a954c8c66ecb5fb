//! What a policy is shown at a replan, for keypoint and image policies alike: observation
//! histories of raw states and, for an image policy, their frames ([`ObsHistory`]), and how
//! they become the U-Net's condition and action draws. Controllers call these so one code
//! path serves both kinds of policy.

use crate::DiffusionPolicy;
use crate::error::{PolicyError, Result};
use rand::Rng;

/// Frames of observation histories: CHW floats in [0, 1], with the shape of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frames<'a> {
    /// (channels, height, width) of one frame.
    pub chw: [usize; 3],
    /// (B, To, C, H, W) values, oldest frame of each history first.
    pub data: &'a [f32],
}

/// Observation histories as a policy reads them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsHistory<'a> {
    /// Raw states (B, To · obs_dim), oldest first (a keypoint policy's whole observation,
    /// an image policy's state part, e.g. PushT's agent position).
    pub states: &'a [f32],
    /// The histories' frames, for an image policy; None for a keypoint policy.
    pub frames: Option<Frames<'a>>,
}

impl<'a> ObsHistory<'a> {
    /// Histories of states alone (a keypoint policy's observation).
    pub fn states(states: &'a [f32]) -> Self {
        Self {
            states,
            frames: None,
        }
    }

    /// Histories of states and their frames (an image policy's observation).
    pub fn with_frames(states: &'a [f32], frames: Frames<'a>) -> Self {
        Self {
            states,
            frames: Some(frames),
        }
    }
}

impl DiffusionPolicy {
    /// The (channels, height, width) of the frames an image policy observes; None for a
    /// keypoint policy.
    pub fn frame_shape(&self) -> Option<[usize; 3]> {
        self.image_obs().map(|i| {
            let e = &i.encoder;
            [e.channels, e.image_h, e.image_w]
        })
    }

    /// Conditions (B, cond_dim) of observation histories: a keypoint policy normalises the
    /// states ([`Self::normalize_obs`]), an image policy also encodes the frames
    /// ([`Self::condition_with_images`]). Frames given to a keypoint policy, none given to an
    /// image policy, or frames of another shape than the policy's are errors.
    pub fn condition(&self, obs: &ObsHistory<'_>) -> Result<Vec<f32>> {
        match (self.frame_shape(), obs.frames) {
            (None, None) => self.normalize_obs(obs.states),
            (None, Some(f)) => Err(PolicyError::Shape(format!(
                "this policy observes no images, but {:?} (C, H, W) frames were given",
                f.chw
            ))),
            (Some(want), None) => Err(PolicyError::Shape(format!(
                "this image policy needs a {want:?} (C, H, W) frame per observation step, none were given"
            ))),
            (Some(want), Some(f)) if f.chw != want => Err(PolicyError::Shape(format!(
                "observation frames are {:?} (C, H, W), the policy observes {want:?}",
                f.chw
            ))),
            (Some(_), Some(f)) => self.condition_with_images(obs.states, f.data),
        }
    }

    /// Draw `n` action sequences in raw units for each of the B normalised conditions
    /// `cond` (from [`Self::condition`]) → (B · n, H, A): the same draws as
    /// [`Self::sample_obs`] of the histories behind them, without encoding them again.
    pub fn sample_from_condition(&self, cond: &[f32], n: usize, rng: &mut impl Rng) -> Vec<f32> {
        let mut x = self.sample_normalized(cond, n, rng);
        self.unnormalize_actions(&mut x);
        x
    }

    /// Draw `n` action sequences in raw units for each observation history → (B · n, H, A).
    pub fn sample_obs(
        &self,
        obs: &ObsHistory<'_>,
        n: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>> {
        let cond = self.condition(obs)?;
        Ok(self.sample_from_condition(&cond, n, rng))
    }
}
