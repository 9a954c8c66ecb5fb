//! Warm start: begin a new training run (its own schedule, fresh optimiser state) from the
//! weights of a finished policy — e.g. to train a shipped policy longer with a new learning
//! rate cycle. The policy must have the run's network, condition and normalisers; an image
//! run also takes the policy's encoder and frame normalisation unless `init_encoder = false`.

use crate::error::{PolicyError, Result};
use crate::image::ImageObs;
use crate::policy::{DiffusionPolicy, PolicyMeta};
use std::path::Path;

/// What a warm start begins from.
pub(super) struct WarmStart {
    /// The U-Net's weights (burn visit order).
    pub(super) unet: Vec<Vec<f32>>,
    /// An image policy's frame settings and encoder tensors (the trained ones: no buffers).
    pub(super) encoder: Option<(ImageObs, Vec<Vec<f32>>)>,
}

/// The weights of the policy in `dir`, after checking it fits `meta` (and, when `image` is
/// given, that it has an encoder of those sizes, whose tensors come along).
pub(super) fn warm_start(
    dir: &Path,
    meta: &PolicyMeta,
    image: Option<&ImageObs>,
) -> Result<WarmStart> {
    let p = DiffusionPolicy::load(dir).map_err(|e| {
        PolicyError::Config(format!("init_from {}: cannot load it: {e}", dir.display()))
    })?;
    let mismatch = |what: &str| {
        PolicyError::Config(format!(
            "init_from {}: its {what} differs from this run's; a warm start needs the same",
            dir.display()
        ))
    };
    if p.meta.unet != meta.unet {
        return Err(mismatch("network (U-Net config)"));
    }
    if p.meta.obs_dim != meta.obs_dim
        || p.meta.obs_steps != meta.obs_steps
        || p.meta.obs_features != meta.obs_features
    {
        return Err(mismatch("observation condition"));
    }
    if p.meta.obs_normalizer != meta.obs_normalizer
        || p.meta.action_normalizer != meta.action_normalizer
    {
        return Err(mismatch("normaliser (was it trained on other data?)"));
    }
    let encoder = match image {
        None => None,
        Some(want) => {
            let (Some(obs), Some(enc)) = (p.image_obs(), p.encoder()) else {
                return Err(PolicyError::Config(format!(
                    "init_from {}: it has no image encoder to start this image run's from \
                     (set init_encoder = false to warm-start the U-Net alone)",
                    dir.display()
                )));
            };
            if obs.encoder != want.encoder {
                return Err(mismatch("image encoder (sizes)"));
            }
            Some((obs.clone(), enc.trained_values().to_vec()))
        }
    };
    Ok(WarmStart {
        unet: super::params::param_values(&p.unet),
        encoder,
    })
}
