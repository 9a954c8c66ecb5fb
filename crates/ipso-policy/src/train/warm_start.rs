//! Warm start: begin a new training run (its own schedule, fresh optimiser state) from the
//! weights of a finished policy — e.g. to train a shipped policy longer with a new learning
//! rate cycle. The policy must have the run's network, condition and normalisers.

use crate::error::{PolicyError, Result};
use crate::policy::{DiffusionPolicy, PolicyMeta};
use std::path::Path;

/// The weights (burn visit order) of the policy in `dir`, after checking it fits `meta`.
pub fn warm_start_params(dir: &Path, meta: &PolicyMeta) -> Result<Vec<Vec<f32>>> {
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
    Ok(super::params::param_values(&p.unet))
}
