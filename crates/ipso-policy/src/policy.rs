//! A trained diffusion policy: network, schedule, normalisers and observation settings, saved
//! as a directory (`policy.json` + `model.safetensors`, or its shards past 20 MB: `weights.rs`),
//! with batched sampling.

use crate::config::UnetConfig;
use crate::error::{PolicyError, Result, check_finite};
use crate::fast::FastUnet;
use crate::features::ObsFeatures;
use crate::image::{ImageObs, ImagePart};
use crate::schedule::{
    NoiseSchedule, Sampler, ScheduleConfig, check_ddim_steps, check_noise_scale,
};
use crate::unet::{ConditionalUnet1d, named_tensors};
use burn::tensor::{Device, Tensor, TensorData};
use ipso_data::normalizer::MinMaxNormalizer;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

/// File name of the policy description inside a policy directory.
pub const META_FILE: &str = "policy.json";
/// File name of the (EMA) weights inside a policy directory (sharded past 20 MB).
pub use crate::weights::WEIGHTS_FILE;

/// Everything about a policy but its weights (a misplaced or misspelled key is refused, not
/// ignored).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyMeta {
    /// Network shape.
    pub unet: UnetConfig,
    /// Noise schedule.
    pub schedule: ScheduleConfig,
    /// Width of one observation step.
    pub obs_dim: usize,
    /// Observation steps To in the condition.
    pub obs_steps: usize,
    /// Actions executed per replan (Ta).
    pub action_steps: usize,
    /// Per-step observation normaliser (width obs_dim).
    pub obs_normalizer: MinMaxNormalizer,
    /// How normalised observations become the condition (absent in older files: none).
    #[serde(default)]
    pub obs_features: ObsFeatures,
    /// Action normaliser (width action_dim).
    pub action_normalizer: MinMaxNormalizer,
    /// Optimisation steps the weights were trained for.
    pub train_step: usize,
    /// Where the weights came from: data, config, command.
    pub provenance: serde_json::Value,
}

impl PolicyMeta {
    /// Check that the parts agree with each other (a keypoint policy's description).
    pub fn validate(&self) -> Result<()> {
        self.validate_with(None)
    }

    /// Check that the parts agree with each other and, for an image policy, with its
    /// `image` settings (the condition per step is then [state, image feature]).
    pub fn validate_with(&self, image: Option<&ImageObs>) -> Result<()> {
        self.unet.validate().map_err(PolicyError::Config)?;
        self.obs_features.validate().map_err(PolicyError::Config)?;
        let width = match image {
            None => self.obs_features.width(self.obs_dim),
            Some(_) if self.obs_features.fourier_octaves > 0 => {
                return Err(PolicyError::Config(
                    "an image policy takes no Fourier features".into(),
                ));
            }
            Some(i) => self.obs_dim + i.encoder.feature_dim(),
        };
        if self.obs_steps * width != self.unet.cond_dim {
            return Err(PolicyError::Config(format!(
                "obs_steps {} x feature width {} (obs_dim {}, {} Fourier octaves) != the network's cond_dim {}",
                self.obs_steps,
                width,
                self.obs_dim,
                self.obs_features.fourier_octaves,
                self.unet.cond_dim
            )));
        }
        for (name, n) in [
            ("obs_normalizer", &self.obs_normalizer),
            ("action_normalizer", &self.action_normalizer),
        ] {
            n.check()
                .map_err(|e| PolicyError::Config(format!("{name}: {e}")))?;
        }
        if self.obs_normalizer.dim() != self.obs_dim
            || self.action_normalizer.dim() != self.unet.action_dim
        {
            return Err(PolicyError::Config(format!(
                "normaliser widths ({}, {}) do not match obs_dim {} / action_dim {}",
                self.obs_normalizer.dim(),
                self.action_normalizer.dim(),
                self.obs_dim,
                self.unet.action_dim
            )));
        }
        let room = (self.unet.horizon + 1).saturating_sub(self.obs_steps);
        if self.obs_steps == 0 || self.action_steps == 0 || self.action_steps > room {
            return Err(PolicyError::Config(format!(
                "action_steps {} must be in 1..={room} (the executed steps start at obs_steps - 1 = {} of the horizon {})",
                self.action_steps,
                self.obs_steps.saturating_sub(1),
                self.unet.horizon
            )));
        }
        NoiseSchedule::new(self.schedule.clone()).map_err(PolicyError::Config)?;
        Ok(())
    }
}

/// A diffusion policy ready for inference.
///
/// The noise model exists twice: the burn module (the reference path, shared with training)
/// and the plain-Rust [`FastUnet`] built from the same weights, which sampling and the
/// planner's costs use.
#[derive(Clone)]
pub struct DiffusionPolicy {
    /// Settings and normalisers.
    pub meta: PolicyMeta,
    /// The noise schedule (public: the alignment cost and guidance use it).
    pub schedule: NoiseSchedule,
    /// The noise model ε_θ (burn, inference device).
    pub unet: ConditionalUnet1d,
    fast: Arc<FastUnet>,
    /// The image observation's settings and encoder (image policies only).
    image: Option<Arc<ImagePart>>,
    device: Device,
    /// Route [`Self::predict_noise`] through the burn module (for timing comparisons).
    reference_path: bool,
}

impl std::fmt::Debug for DiffusionPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DiffusionPolicy")
            .field("meta", &self.meta)
            .finish_non_exhaustive()
    }
}

impl DiffusionPolicy {
    /// Assemble a policy from parts.
    pub fn new(meta: PolicyMeta, unet: ConditionalUnet1d, device: Device) -> Result<Self> {
        meta.validate()?;
        let schedule = NoiseSchedule::new(meta.schedule.clone()).map_err(PolicyError::Config)?;
        Self::assemble(meta, schedule, unet, None, device)
    }

    /// Build the fast path from checked parts.
    pub(crate) fn assemble(
        meta: PolicyMeta,
        schedule: NoiseSchedule,
        unet: ConditionalUnet1d,
        image: Option<ImagePart>,
        device: Device,
    ) -> Result<Self> {
        let named: BTreeMap<String, (Vec<usize>, Vec<f32>)> = named_tensors(&unet)
            .into_iter()
            .map(|t| (t.name, (t.shape, t.data)))
            .collect();
        let fast = FastUnet::from_tensors(&meta.unet, |n| named.get(n).cloned())?;
        Ok(Self {
            meta,
            schedule,
            unet,
            fast: Arc::new(fast),
            image: image.map(Arc::new),
            device,
            reference_path: false,
        })
    }

    /// The same policy with every noise prediction on the burn reference path instead of the
    /// fast one (outputs agree to 1e-5); for measuring what the fast path saves.
    pub fn with_reference_path(mut self, on: bool) -> Self {
        self.reference_path = on;
        self
    }

    /// The same policy sampling with `steps` DDIM steps instead of its own `ddim_steps` (an
    /// inference setting: the weights do not depend on it). Refused outside 1..=training steps.
    pub fn with_ddim_steps(mut self, steps: usize) -> Result<Self> {
        check_ddim_steps(steps, self.schedule.num_train_steps()).map_err(PolicyError::Config)?;
        self.meta.schedule.ddim_steps = steps;
        Ok(self)
    }

    /// The same policy executing `steps` of each sampled sequence per call instead of its own
    /// `action_steps` (a control setting: the weights do not depend on it). Refused outside
    /// 1..=(horizon − obs_steps + 1).
    pub fn with_action_steps(mut self, steps: usize) -> Result<Self> {
        self.meta.action_steps = steps;
        self.meta.validate_with(self.image_obs())?;
        Ok(self)
    }

    /// The same policy drawing its samples with `sampler` (an inference setting, like
    /// [`Self::with_ddim_steps`]).
    pub fn with_sampler(mut self, sampler: Sampler) -> Self {
        self.meta.schedule.sampler = sampler;
        self
    }

    /// The same policy starting its samples from noise of standard deviation `scale` (the
    /// sampling temperature, an inference setting like [`Self::with_ddim_steps`]). Refused
    /// unless positive and finite.
    pub fn with_noise_scale(mut self, scale: f32) -> Result<Self> {
        check_noise_scale(scale).map_err(PolicyError::Config)?;
        self.meta.schedule.noise_scale = scale;
        Ok(self)
    }

    /// Load a policy directory (`policy.json` + `model.safetensors` or its shards).
    ///
    /// ```
    /// use ipso_policy::DiffusionPolicy;
    /// use rand::SeedableRng;
    ///
    /// let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    /// let policy = DiffusionPolicy::load(std::path::Path::new(dir))?;
    /// // Two observation steps of (row, col, goal row, goal col), raw maze cells.
    /// let history = [1.0f32, 1.0, 1.0, 4.0, 1.0, 1.0, 1.0, 4.0];
    /// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    /// let seqs = policy.sample(&history, 3, &mut rng)?; // 3 draws of (H, A), raw displacements
    /// assert_eq!(seqs.len(), 3 * policy.horizon() * policy.action_dim());
    /// # Ok::<(), ipso_policy::error::PolicyError>(())
    /// ```
    pub fn load(dir: &Path) -> Result<Self> {
        crate::policy_dir::read_policy_dir(dir)
    }

    /// A policy from the text of its `policy.json` and the bytes of its one
    /// `model.safetensors`, checked as [`Self::load`] checks a directory.
    pub fn from_bytes(policy_json: &str, weights: &[u8]) -> Result<Self> {
        crate::policy_dir::policy_from_bytes(policy_json, weights)
    }

    /// Save to a directory (created if needed).
    pub fn save(&self, dir: &Path) -> Result<()> {
        let image = self.image_part().map(|p| (&p.obs, &p.encoder));
        crate::policy_dir::write_policy_dir(dir, &self.meta, &self.unet, image)
    }

    /// The image half, for an image policy.
    pub(crate) fn image_part(&self) -> Option<&ImagePart> {
        self.image.as_deref()
    }

    /// Prediction horizon H.
    pub fn horizon(&self) -> usize {
        self.meta.unet.horizon
    }

    /// Action width A.
    pub fn action_dim(&self) -> usize {
        self.meta.unet.action_dim
    }

    /// Width of one condition row (To · the feature width of one observation step).
    pub fn cond_dim(&self) -> usize {
        self.meta.unet.cond_dim
    }

    /// Normalise raw observation histories (B, To · obs_dim) into conditions (B, cond_dim):
    /// min-max normalisation, then the policy's observation features.
    pub fn normalize_obs(&self, obs: &[f32]) -> Result<Vec<f32>> {
        if self.image.is_some() {
            return Err(PolicyError::Shape(
                "this policy observes images too: use condition_with_images / sample_with_images"
                    .into(),
            ));
        }
        let raw = self.meta.obs_steps * self.meta.obs_dim;
        if obs.is_empty() || !obs.len().is_multiple_of(raw) {
            return Err(PolicyError::Shape(format!(
                "observation history has {} values, expected a multiple of {} (To={} x obs_dim={})",
                obs.len(),
                raw,
                self.meta.obs_steps,
                self.meta.obs_dim
            )));
        }
        check_finite("observation", obs)?;
        let mut c = obs.to_vec();
        self.meta
            .obs_normalizer
            .tiled(self.meta.obs_steps)
            .normalize(&mut c);
        Ok(self.meta.obs_features.encode(&c, self.meta.obs_dim))
    }

    /// Map raw actions (…, A) into the policy's normalised space, in place.
    pub fn normalize_actions(&self, actions: &mut [f32]) {
        self.meta.action_normalizer.normalize(actions);
    }

    /// Map normalised actions (…, A) back to raw units, in place.
    pub fn unnormalize_actions(&self, actions: &mut [f32]) {
        self.meta.action_normalizer.unnormalize(actions);
    }

    /// ε_θ(x, t, cond) on the fast path: `x` (B, H, A) normalised, one timestep per row,
    /// `cond` (B, cond_dim) normalised → (B, H, A).
    pub fn predict_noise(&self, x: &[f32], timesteps: &[f32], cond: &[f32]) -> Vec<f32> {
        if self.reference_path {
            return self.predict_noise_reference(x, timesteps, cond);
        }
        self.fast
            .forward(x, timesteps, cond)
            .expect("inputs sized by the policy")
    }

    /// ε_θ for a batch sharing one timestep and one condition row (the CEM population).
    pub fn predict_noise_shared(&self, x: &[f32], timestep: f32, cond: &[f32]) -> Vec<f32> {
        if self.reference_path {
            let b = x.len() / (self.horizon() * self.action_dim());
            let conds: Vec<f32> = (0..b).flat_map(|_| cond.iter().copied()).collect();
            return self.predict_noise_reference(x, &vec![timestep; b], &conds);
        }
        self.fast
            .forward_shared(x, timestep, cond)
            .expect("inputs sized by the policy")
    }

    /// ε_θ on the burn reference path (same contract as [`Self::predict_noise`]).
    pub fn predict_noise_reference(&self, x: &[f32], timesteps: &[f32], cond: &[f32]) -> Vec<f32> {
        let b = timesteps.len();
        let (h, a) = (self.horizon(), self.action_dim());
        let xt = Tensor::<3>::from_data(TensorData::new(x.to_vec(), [b, h, a]), &self.device);
        let ct = Tensor::<2>::from_data(
            TensorData::new(cond.to_vec(), [b, self.cond_dim()]),
            &self.device,
        );
        self.unet
            .forward(xt, timesteps, ct)
            .into_data()
            .try_to_vec()
            .expect("f32 output")
    }
}

pub use crate::policy_dir::save_policy_dir;
