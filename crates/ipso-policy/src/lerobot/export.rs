//! Export: an ipso policy written as LeRobot 0.4 saves a trained `DiffusionPolicy` —
//! `config.json`, `model.safetensors` (the network only, condition columns in LeRobot's order)
//! and the pre/post-processor pipelines holding the min-max statistics.
//!
//! A keypoint policy's observation step splits into `observation.environment_state` (its
//! first values) and `observation.state` (its last `state_dim`, the agent: PushT's keypoint
//! observation is 18 keypoint values, then the agent's x, y). ipso normalises every value
//! min-max, so the mapping names MIN_MAX for ENV too (LeRobot leaves an unnamed ENV
//! unnormalised). An image policy's state is `observation.state` and its frame
//! `observation.image` (MEAN_STD with the policy's per-channel statistics); its encoder's
//! tensors go under `diffusion.rgb_encoder.` and its condition is already in LeRobot's order
//! ([state, image features]).

use super::config::{CONFIG_FILE, LeRobotConfig, config_json, write_json};
use super::features::{
    ACTION_KEY, Feature, FeatureType, IMAGE_KEY, NormMap, ObsLayout, permute_condition,
};
use super::processors::{Stats, write_processors};
use super::vision::{check_lerobot_encoder, image_stats};
use crate::error::{PolicyError, Result, io_err};
use crate::policy::DiffusionPolicy;
use crate::tensors::write_tensor_file;
use crate::unet::named_tensors;
use crate::vision::RGB_ENCODER_PREFIX;
use crate::weights::WEIGHTS_FILE;
use ipso_data::normalizer::MinMaxNormalizer;
use std::collections::BTreeMap;
use std::path::Path;

/// Width of `observation.state` when neither the caller nor the policy's provenance says:
/// the agent position, last in ipso's observations.
pub const DEFAULT_STATE_DIM: usize = 2;

/// Ranges narrower than this are constant to ipso's normaliser (as in `ipso-data`).
const MIN_RANGE: f32 = 1e-6;

/// How a policy's observation step splits into LeRobot features: `state_dim` if given, else
/// the `lerobot.state_dim` an import recorded, else [`DEFAULT_STATE_DIM`]. An image policy's
/// whole state is `observation.state` (a different `state_dim` is an error).
pub fn export_layout(policy: &DiffusionPolicy, state_dim: Option<usize>) -> Result<ObsLayout> {
    if policy.image_obs().is_some() {
        let width = policy.meta.obs_dim;
        if let Some(s) = state_dim.filter(|&s| s != width) {
            return Err(PolicyError::Config(format!(
                "an image policy exports its whole {width}-value state as observation.state (the image is its other input), not {s} values"
            )));
        }
        return Ok(ObsLayout {
            state: width,
            env: 0,
        });
    }
    let recorded = policy.meta.provenance["lerobot"]["state_dim"]
        .as_u64()
        .map(|v| v as usize);
    let state = state_dim.or(recorded).unwrap_or(DEFAULT_STATE_DIM);
    let width = policy.meta.obs_dim;
    if state == 0 || state > width {
        return Err(PolicyError::Config(format!(
            "observation.state of {state} values does not fit the policy's {width}-value observation"
        )));
    }
    if state == width {
        return Err(PolicyError::Config(format!(
            "the policy's whole {width}-value observation would be observation.state, and LeRobot refuses a diffusion policy with no environment state or image input (choose a smaller state width)"
        )));
    }
    Ok(ObsLayout {
        state,
        env: width - state,
    })
}

/// The LeRobot config describing `policy` under `layout`; refuses what LeRobot cannot run
/// the same way.
pub fn lerobot_config(policy: &DiffusionPolicy, layout: ObsLayout) -> Result<LeRobotConfig> {
    let m = &policy.meta;
    if m.obs_features.fourier_octaves > 0 {
        return Err(PolicyError::Config(
            "this policy conditions on Fourier observation features, which LeRobot's diffusion policy does not have".into(),
        ));
    }
    if m.schedule.noise_scale != 1.0 {
        return Err(PolicyError::Config(format!(
            "this policy samples from noise scaled by {}, which LeRobot cannot express",
            m.schedule.noise_scale
        )));
    }
    let factor = 1usize << m.unet.down_dims.len();
    if !m.unet.horizon.is_multiple_of(factor) {
        return Err(PolicyError::Config(format!(
            "LeRobot 0.4 needs the horizon ({}) to be a multiple of 2^len(down_dims) = {factor}",
            m.unet.horizon
        )));
    }
    let encoder = policy.image_obs().map(|i| i.encoder.clone());
    let mut inputs = layout.features();
    if let Some(e) = &encoder {
        check_lerobot_encoder(e)?;
        let image = Feature {
            name: IMAGE_KEY.to_string(),
            kind: FeatureType::Visual,
            shape: vec![e.channels, e.image_h, e.image_w],
        };
        inputs.insert(0, image);
    }
    Ok(LeRobotConfig {
        inputs,
        action: Feature::vector(ACTION_KEY, FeatureType::Action, m.unet.action_dim),
        norm_map: NormMap::ipso_export(),
        unet: m.unet.clone(),
        schedule: m.schedule.clone(),
        obs_steps: m.obs_steps,
        action_steps: m.action_steps,
        encoder,
    })
}

/// `min` / `max` of dimensions `range` of a normaliser, with a constant dimension (which ipso
/// maps to x − midpoint) written as [midpoint − 1, midpoint + 1], LeRobot's range for that map.
fn min_max_stats(
    n: &MinMaxNormalizer,
    range: std::ops::Range<usize>,
) -> BTreeMap<String, Vec<f32>> {
    let (mut min, mut max) = (Vec::new(), Vec::new());
    for j in range {
        let (lo, hi) = (n.min[j], n.max[j]);
        if hi - lo < MIN_RANGE {
            let mid = 0.5 * (hi + lo);
            min.push(mid - 1.0);
            max.push(mid + 1.0);
        } else {
            min.push(lo);
            max.push(hi);
        }
    }
    BTreeMap::from([("min".to_string(), min), ("max".to_string(), max)])
}

/// The statistics LeRobot's processors need for `policy` under `layout`.
pub fn lerobot_stats(policy: &DiffusionPolicy, layout: ObsLayout) -> Stats {
    let m = &policy.meta;
    let mut stats = Stats::new();
    if let Some(i) = policy.image_obs() {
        stats.insert(IMAGE_KEY.to_string(), image_stats(&i.norm));
    }
    for f in layout.features() {
        let range = match f.kind {
            FeatureType::Env => 0..layout.env,
            _ => layout.env..layout.width(),
        };
        stats.insert(f.name, min_max_stats(&m.obs_normalizer, range));
    }
    stats.insert(
        ACTION_KEY.to_string(),
        min_max_stats(&m.action_normalizer, 0..m.unet.action_dim),
    );
    stats
}

/// Write `policy` into `dir` in LeRobot 0.4's layout (`state_dim`: see [`export_layout`]);
/// returns the layout used.
pub fn export_lerobot(
    policy: &DiffusionPolicy,
    dir: &Path,
    state_dim: Option<usize>,
) -> Result<ObsLayout> {
    let layout = export_layout(policy, state_dim)?;
    let cfg = lerobot_config(policy, layout)?;
    let stats = lerobot_stats(policy, layout);
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    write_json(&dir.join(CONFIG_FILE), &config_json(&cfg))?;
    let mut tensors = named_tensors(&policy.unet);
    match policy.encoder() {
        // [state, image features]: LeRobot's order already.
        Some(encoder) => tensors.extend(encoder.named_tensors(RGB_ENCODER_PREFIX)),
        None => {
            let map = layout.ipso_to_lerobot();
            for t in &mut tensors {
                let d = cfg.unet.step_embed_dim;
                permute_condition(&t.name, &t.shape, &mut t.data, d, cfg.obs_steps, &map)?;
            }
        }
    }
    write_tensor_file(&dir.join(WEIGHTS_FILE), &tensors, None)?;
    write_processors(dir, &cfg.inputs, &cfg.action, &cfg.norm_map, &stats)?;
    Ok(layout)
}
