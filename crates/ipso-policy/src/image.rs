//! Image policies: a [`DiffusionPolicy`] whose observation per step is a state (PushT: the
//! agent position) and one RGB frame. The frames go through the policy's [`RgbEncoder`]
//! (centre crop at inference) and the condition per step is [normalised state, image
//! feature], LeRobot's layout. `policy.json` records the encoder sizes and the image
//! normalisation under the key `image`; the encoder's weights sit beside the U-Net's under
//! LeRobot's names (`diffusion.rgb_encoder.…`).

use crate::error::{PolicyError, Result, check_finite};
use crate::policy::{DiffusionPolicy, PolicyMeta};
use crate::schedule::NoiseSchedule;
use crate::unet::ConditionalUnet1d;
use crate::vision::{CondLayout, EncoderConfig, ImageNorm, RgbEncoder};
use burn::tensor::Device;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Key of the image settings in `policy.json` (absent for keypoint policies).
pub const IMAGE_KEY: &str = "image";

/// What an image policy records about its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageObs {
    /// The encoder's sizes (image, crop, stage widths, keypoints).
    pub encoder: EncoderConfig,
    /// Per-channel mean/std normalisation of frames with values in [0, 1].
    pub norm: ImageNorm,
}

impl ImageObs {
    /// Check the encoder sizes and that the normalisation has one positive std per channel.
    pub fn validate(&self) -> Result<()> {
        self.encoder.validate()?;
        let c = self.encoder.channels;
        let n = &self.norm;
        if n.mean.len() != c || n.std.len() != c {
            return Err(PolicyError::Config(format!(
                "image.norm has {} means and {} stds for {c} channels",
                n.mean.len(),
                n.std.len()
            )));
        }
        let ok =
            n.mean.iter().all(|m| m.is_finite()) && n.std.iter().all(|s| s.is_finite() && *s > 0.0);
        if !ok {
            return Err(PolicyError::Config(format!(
                "image.norm needs finite means and positive stds, got {n:?}"
            )));
        }
        Ok(())
    }

    /// Values of one frame, C · H · W.
    pub fn frame_len(&self) -> usize {
        let e = &self.encoder;
        e.channels * e.image_h * e.image_w
    }
}

/// The image half of a loaded policy.
pub(crate) struct ImagePart {
    pub(crate) obs: ImageObs,
    pub(crate) encoder: RgbEncoder,
}

impl DiffusionPolicy {
    /// Assemble an image policy: `meta.obs_dim` is the state width, `unet`'s condition is
    /// To · (state + feature) wide and `encoder` was built for `image.encoder`.
    pub fn new_image(
        meta: PolicyMeta,
        unet: ConditionalUnet1d,
        image: ImageObs,
        encoder: RgbEncoder,
        device: Device,
    ) -> Result<Self> {
        image.validate()?;
        meta.validate_with(Some(&image))?;
        if encoder.config() != &image.encoder {
            return Err(PolicyError::Config(format!(
                "the encoder was built for {:?}, the policy describes {:?}",
                encoder.config(),
                image.encoder
            )));
        }
        let schedule = NoiseSchedule::new(meta.schedule.clone()).map_err(PolicyError::Config)?;
        Self::assemble(
            meta,
            schedule,
            unet,
            Some(ImagePart {
                obs: image,
                encoder,
            }),
            device,
        )
    }

    /// The image settings, for an image policy.
    pub fn image_obs(&self) -> Option<&ImageObs> {
        self.image_part().map(|p| &p.obs)
    }

    /// The image encoder, for an image policy.
    pub fn encoder(&self) -> Option<&RgbEncoder> {
        self.image_part().map(|p| &p.encoder)
    }

    /// Where state and image features sit in the condition (image policies only).
    pub fn cond_layout(&self) -> Option<CondLayout> {
        let p = self.image_part()?;
        Some(CondLayout {
            obs_steps: self.meta.obs_steps,
            state_dim: self.meta.obs_dim,
            feature_dim: p.obs.encoder.feature_dim(),
        })
    }

    /// Conditions (B, cond_dim) of an image policy from raw state histories `obs`
    /// (B, To · state) and their frames `images` (B, To, C, H, W), values in [0, 1] as
    /// `PushTObs::image` holds them: states min-max normalised, frames mean/std normalised,
    /// centre-cropped and encoded. Wrong sizes, channel counts and non-finite values are
    /// errors.
    pub fn condition_with_images(&self, obs: &[f32], images: &[f32]) -> Result<Vec<f32>> {
        let Some(p) = self.image_part() else {
            return Err(PolicyError::Shape(
                "this policy observes no images: use sample / normalize_obs".into(),
            ));
        };
        let (to, sd) = (self.meta.obs_steps, self.meta.obs_dim);
        if obs.is_empty() || !obs.len().is_multiple_of(to * sd) {
            return Err(PolicyError::Shape(format!(
                "state history has {} values, expected a multiple of {} (To={to} x state={sd})",
                obs.len(),
                to * sd
            )));
        }
        let b = obs.len() / (to * sd);
        let e = &p.obs.encoder;
        let frame = p.obs.frame_len();
        if images.len() != b * to * frame {
            return Err(PolicyError::Shape(format!(
                "{} image values for {b} histories of {to} frames, expected {} \
                 ({} channels x {} x {} pixels per frame)",
                images.len(),
                b * to * frame,
                e.channels,
                e.image_h,
                e.image_w
            )));
        }
        check_finite("observation", obs)?;
        check_finite("observation image", images)?;
        let mut states = obs.to_vec();
        self.meta.obs_normalizer.tiled(to).normalize(&mut states);
        let mut frames = images.to_vec();
        p.obs.norm.normalize_chw(&mut frames, e.image_h, e.image_w);
        let shape = [b * to, e.channels, e.image_h, e.image_w];
        let features = p.encoder.forward(&frames, shape)?;
        let layout = self.cond_layout().expect("an image policy");
        Ok(layout.compose(&states, &features, b)?)
    }

    /// Draw `n` action sequences in raw units for each history of an image policy: states
    /// `obs` (B, To · state) and frames `images` (B, To, C, H, W) in [0, 1] → (B · n, H, A).
    pub fn sample_with_images(
        &self,
        obs: &[f32],
        images: &[f32],
        n: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>> {
        let cond = self.condition_with_images(obs, images)?;
        Ok(self.sample_from_condition(&cond, n, rng))
    }
}
