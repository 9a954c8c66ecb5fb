//! Training settings: windows, network size, schedule, optimiser, steps and checkpoints.

use super::optimizer::OptimConfig;
use crate::config::UnetConfig;
use crate::features::ObsFeatures;
use crate::schedule::ScheduleConfig;
use ipso_data::windows::WindowSpec;
use serde::{Deserialize, Serialize};

/// [`TrainConfig::backend`] value for the hand-written backward pass.
pub const BACKEND_FAST: &str = "fast";
/// [`TrainConfig::backend`] value for burn autodiff.
pub const BACKEND_BURN: &str = "burn";

/// Network size; action and condition widths come from the data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NetworkConfig {
    /// Channel widths of the down stages.
    pub down_dims: Vec<usize>,
    /// Convolution kernel size.
    pub kernel_size: usize,
    /// GroupNorm groups.
    pub n_groups: usize,
    /// Sinusoidal step-embedding width.
    pub step_embed_dim: usize,
}

impl Default for NetworkConfig {
    fn default() -> Self {
        Self {
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            n_groups: 8,
            step_embed_dim: 128,
        }
    }
}

/// The image encoder of an image policy (sizes of LeRobot's `DiffusionRgbEncoder`; the
/// frame size comes from the data).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageNetConfig {
    /// Square crop side, pixels (random in training, centred at inference).
    pub crop: usize,
    /// Channels of the four ResNet stages (ResNet-18: 64, 128, 256, 512).
    pub widths: [usize; 4],
    /// SpatialSoftmax keypoints (features per frame: twice as many).
    pub keypoints: usize,
}

impl Default for ImageNetConfig {
    fn default() -> Self {
        Self {
            crop: 84,
            widths: [64, 128, 256, 512],
            keypoints: 32,
        }
    }
}

/// The most training steps a config may ask for (checked before anything is allocated).
pub const MAX_STEPS: usize = 100_000_000;

/// The largest batch a config may ask for (checked before anything is allocated).
pub const MAX_BATCH_SIZE: usize = 65_536;

/// Everything that defines a training run (one TOML file under `configs/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Prediction horizon H.
    pub horizon: usize,
    /// Observation steps To.
    pub obs_steps: usize,
    /// Executed action steps Ta.
    pub action_steps: usize,
    /// Steps a training window may run past its episode's end, the last frame repeated
    /// (default: Ta - 1, the reference; at most horizon - obs_steps). A long horizon needs
    /// more, or every episode shorter than about the horizon is left out of training. Not
    /// written when left at the default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pad_after: Option<usize>,
    /// Network size.
    pub network: NetworkConfig,
    /// Condition features of the observations (default: the normalised observation only).
    pub obs_features: ObsFeatures,
    /// Noise schedule.
    pub schedule: ScheduleConfig,
    /// Optimiser, LR schedule and EMA.
    pub optim: OptimConfig,
    /// Total optimisation steps.
    pub steps: usize,
    /// Windows per batch.
    pub batch_size: usize,
    /// Seed of initialisation, split, batches and noise.
    pub seed: u64,
    /// Fraction of episodes held out for validation.
    pub val_fraction: f64,
    /// Validation loss every this many steps (0: never).
    pub val_every: usize,
    /// Most validation windows used (a fixed, seeded subset).
    pub val_windows: usize,
    /// Write a resumable checkpoint every this many steps (0: only at the end).
    pub checkpoint_every: usize,
    /// Also keep the EMA policy of every this many steps, as `snapshots/step_NNNNNN/` (0: off),
    /// so that checkpoints can be compared afterwards. Changes no result, so a run may be
    /// resumed with another value.
    #[serde(skip_serializing_if = "is_zero")]
    pub snapshot_every: usize,
    /// How gradients are computed: `"fast"` (default; the hand-written backward pass of
    /// `fast::FastUnet::loss_and_grads`, several times quicker) or `"burn"` (burn autodiff on
    /// the flex backend, the reference). Both feed the same AdamW and EMA.
    pub backend: String,
    /// Start from the weights of this policy directory instead of a fresh initialisation
    /// (a warm start: the schedule, optimiser state and EMA begin anew). Relative paths are
    /// taken from the working directory.
    pub init_from: Option<String>,
    /// With `init_from` on an image run: also start the image encoder and its frame
    /// normalisation from that policy (default). `false` warm-starts the U-Net alone and
    /// begins the encoder from its seeded random initialisation. Not written when true.
    #[serde(skip_serializing_if = "is_true")]
    pub init_encoder: bool,
    /// Standard deviation of Gaussian noise added to every training observation value, in
    /// the observation's own units (pixels for PushT), before normalisation (0: off, the
    /// reference). Validation windows stay clean. Not written when 0.
    #[serde(skip_serializing_if = "is_zero_f64")]
    pub obs_noise: f64,
    /// The image encoder, for a policy that observes frames (`[train.image]`; the data must
    /// then carry images). Not written when absent.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<ImageNetConfig>,
}

/// Serde helper: leave a zero count out of the written config.
fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Serde helper: leave a flag at its default (on) out of the written config.
fn is_true(b: &bool) -> bool {
    *b
}

/// Serde helper: leave a zero amount out of the written config.
fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            horizon: 16,
            obs_steps: 2,
            action_steps: 8,
            pad_after: None,
            network: NetworkConfig::default(),
            obs_features: ObsFeatures::default(),
            schedule: ScheduleConfig::default(),
            optim: OptimConfig::default(),
            steps: 10_000,
            batch_size: 256,
            seed: 0,
            val_fraction: 0.02,
            val_every: 500,
            val_windows: 512,
            checkpoint_every: 1000,
            snapshot_every: 0,
            backend: BACKEND_FAST.into(),
            init_from: None,
            init_encoder: true,
            obs_noise: 0.0,
            image: None,
        }
    }
}

impl TrainConfig {
    /// The U-Net config for data of the given widths.
    pub fn unet(&self, obs_dim: usize, action_dim: usize) -> UnetConfig {
        UnetConfig {
            action_dim,
            horizon: self.horizon,
            cond_dim: self.obs_steps
                * match &self.image {
                    Some(i) => obs_dim + 2 * i.keypoints,
                    None => self.obs_features.width(obs_dim),
                },
            down_dims: self.network.down_dims.clone(),
            kernel_size: self.network.kernel_size,
            n_groups: self.network.n_groups,
            step_embed_dim: self.network.step_embed_dim,
        }
    }

    /// Whether a checkpoint written with `other` can be resumed under this config: the same
    /// in everything that changes results (`snapshot_every` does not).
    pub fn resumes(&self, other: &TrainConfig) -> bool {
        let mut theirs = other.clone();
        theirs.snapshot_every = self.snapshot_every;
        theirs == *self
    }

    /// How training windows are cut: the reference padding unless `pad_after` is set.
    pub fn window_spec(&self) -> WindowSpec {
        let reference = WindowSpec::reference(self.horizon, self.obs_steps, self.action_steps);
        WindowSpec {
            pad_after: self.pad_after.unwrap_or(reference.pad_after),
            ..reference
        }
    }

    /// Check settings that no network config catches.
    pub fn validate(&self) -> Result<(), String> {
        self.obs_features.validate()?;
        if self.steps == 0 || self.batch_size == 0 {
            return Err("steps and batch_size must be positive".into());
        }
        if self.steps > MAX_STEPS {
            return Err(format!("steps {} must be at most {MAX_STEPS}", self.steps));
        }
        if self.batch_size > MAX_BATCH_SIZE {
            return Err(format!(
                "batch_size {} must be at most {MAX_BATCH_SIZE}",
                self.batch_size
            ));
        }
        if !(0.0..1.0).contains(&self.val_fraction) {
            return Err(format!(
                "val_fraction must be in [0, 1), got {}",
                self.val_fraction
            ));
        }
        if self.action_steps == 0 || self.action_steps > self.horizon {
            return Err(format!(
                "action_steps {} must be in 1..=horizon ({})",
                self.action_steps, self.horizon
            ));
        }
        self.window_spec().validate()?;
        if self.backend != BACKEND_FAST && self.backend != BACKEND_BURN {
            return Err(format!(
                "backend must be \"{BACKEND_FAST}\" or \"{BACKEND_BURN}\", got {:?}",
                self.backend
            ));
        }
        if !self.init_encoder && (self.init_from.is_none() || self.image.is_none()) {
            return Err(
                "init_encoder = false only means something for an image run with init_from".into(),
            );
        }
        if !(self.obs_noise >= 0.0 && self.obs_noise.is_finite()) {
            return Err(format!(
                "obs_noise must be a finite standard deviation >= 0, got {}",
                self.obs_noise
            ));
        }
        self.optim.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_pad_by_the_executed_steps_unless_told_and_refuse_too_much() {
        let cfg = TrainConfig {
            horizon: 64,
            obs_steps: 2,
            action_steps: 8,
            ..TrainConfig::default()
        };
        assert_eq!(cfg.window_spec().pad_after, 7);
        let long = TrainConfig {
            pad_after: Some(62),
            ..cfg.clone()
        };
        assert_eq!(long.window_spec().pad_after, 62);
        assert!(long.validate().is_ok());
        let too_long = TrainConfig {
            pad_after: Some(63),
            ..cfg.clone()
        };
        let e = too_long.validate().unwrap_err();
        assert!(
            e.contains("pad_after 63 must be at most horizon - obs_steps (62)"),
            "{e}"
        );
        // Left at the default, the option is not written (earlier configs keep their text).
        let text = serde_json::to_string(&cfg).unwrap();
        assert!(!text.contains("pad_after"), "{text}");
        let text = serde_json::to_string(&long).unwrap();
        assert!(text.contains("\"pad_after\":62"), "{text}");
    }

    #[test]
    fn a_misspelt_key_in_any_part_of_the_config_is_refused() {
        let good = serde_json::to_value(TrainConfig::default()).unwrap();
        assert!(serde_json::from_value::<TrainConfig>(good.clone()).is_ok());
        for part in ["optim", "schedule", "network"] {
            let mut bad = good.clone();
            bad[part]["warmup"] = serde_json::json!(1000);
            let e = serde_json::from_value::<TrainConfig>(bad).unwrap_err();
            assert!(
                e.to_string().contains("unknown field `warmup`"),
                "{part}: {e}"
            );
        }
        let mut bad = good;
        bad["stepz"] = serde_json::json!(10);
        assert!(serde_json::from_value::<TrainConfig>(bad).is_err());
    }
}
