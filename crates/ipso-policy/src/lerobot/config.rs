//! LeRobot's `config.json` for a `DiffusionPolicy`: read (features, U-Net, scheduler,
//! normalisation mapping, with what ipso cannot reproduce refused by name) and written in full,
//! as LeRobot 0.4 saves it.

use super::features::{
    ACTION_KEY, ENV_KEY, Feature, FeatureType, NormMap, ObsLayout, STATE_KEY, features_from_json,
    features_to_json, parse_err,
};
use super::vision::{encoder_of, image_feature_width};
use crate::config::UnetConfig;
use crate::error::{PolicyError, Result, io_err};
use crate::schedule::{Sampler, ScheduleConfig};
use crate::vision::EncoderConfig;
use serde_json::{Value, json};
use std::path::Path;

/// File name of the policy configuration.
pub const CONFIG_FILE: &str = "config.json";

/// What a LeRobot diffusion config says, in ipso's terms.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotConfig {
    /// Input features as listed.
    pub inputs: Vec<Feature>,
    /// The action feature.
    pub action: Feature,
    /// `normalization_mapping`.
    pub norm_map: NormMap,
    /// The U-Net (cond_dim in LeRobot's condition layout).
    pub unet: UnetConfig,
    /// The noise schedule and sampler.
    pub schedule: ScheduleConfig,
    /// `n_obs_steps`.
    pub obs_steps: usize,
    /// `n_action_steps`.
    pub action_steps: usize,
    /// The image encoder, when an input is an image (LeRobot's ResNet-18 with GroupNorm at
    /// the image's shape, `crop_shape` and `spatial_softmax_num_keypoints`).
    pub encoder: Option<EncoderConfig>,
}

impl LeRobotConfig {
    /// The vector parts of an observation step. With an image input only `observation.state`
    /// may join it (ipso's image condition is [state, image features]).
    pub fn layout(&self, path: &Path) -> Result<ObsLayout> {
        let image = self.inputs.iter().find(|f| f.kind == FeatureType::Visual);
        let env = self.inputs.iter().find(|f| f.kind == FeatureType::Env);
        if let (Some(i), Some(e)) = (image, env) {
            return Err(PolicyError::Config(format!(
                "{}: image feature `{}` with `{}`: ipso's image policy observes the state and the image only",
                path.display(),
                i.name,
                e.name
            )));
        }
        let width = |key: &str| {
            self.inputs
                .iter()
                .find(|f| f.name == key)
                .map(Feature::width)
        };
        Ok(ObsLayout {
            state: width(STATE_KEY).unwrap_or(0),
            env: width(ENV_KEY).unwrap_or(0),
        })
    }
}

fn get<'a>(cfg: &'a Value, key: &str, path: &Path) -> Result<&'a Value> {
    cfg.get(key)
        .ok_or_else(|| parse_err(path, format!("missing field `{key}`")))
}

fn count(cfg: &Value, key: &str, path: &Path) -> Result<usize> {
    get(cfg, key, path)?
        .as_u64()
        .map(|x| x as usize)
        .ok_or_else(|| parse_err(path, format!("`{key}` must be a non-negative integer")))
}

pub(super) fn text<'a>(
    cfg: &'a Value,
    key: &str,
    default: &'a str,
    path: &Path,
) -> Result<&'a str> {
    match cfg.get(key) {
        None => Ok(default),
        Some(v) => v
            .as_str()
            .ok_or_else(|| parse_err(path, format!("`{key}` must be a string"))),
    }
}

/// Read and check a LeRobot `config.json`.
pub fn read_config(path: &Path) -> Result<LeRobotConfig> {
    let body = std::fs::read_to_string(path).map_err(io_err(path))?;
    let cfg: Value = serde_json::from_str(&body).map_err(|e| parse_err(path, e.to_string()))?;
    let kind = text(&cfg, "type", "", path)?;
    if kind != "diffusion" {
        return Err(parse_err(
            path,
            format!("policy type `{kind}` is not `diffusion`"),
        ));
    }
    for (key, want) in [
        ("beta_schedule", "squaredcos_cap_v2"),
        ("prediction_type", "epsilon"),
    ] {
        let got = text(&cfg, key, want, path)?;
        if got != want {
            return Err(parse_err(
                path,
                format!("{key} `{got}` is not supported (only `{want}`)"),
            ));
        }
    }
    if cfg
        .get("use_film_scale_modulation")
        .and_then(Value::as_bool)
        == Some(false)
    {
        return Err(parse_err(
            path,
            "use_film_scale_modulation = false is not supported (ipso's FiLM has a scale)".into(),
        ));
    }
    let inputs = features_from_json(get(&cfg, "input_features", path)?, "input_features", path)?;
    for f in &inputs {
        let expected = match f.kind {
            FeatureType::State => Some(STATE_KEY),
            FeatureType::Env => Some(ENV_KEY),
            FeatureType::Visual => None,
            FeatureType::Action => {
                return Err(parse_err(
                    path,
                    format!("input feature `{}` has type ACTION", f.name),
                ));
            }
        };
        if let Some(key) = expected.filter(|k| *k != f.name) {
            return Err(parse_err(
                path,
                format!(
                    "input feature `{}` of type {}: LeRobot only uses it under the name `{key}`",
                    f.name,
                    f.kind.as_str()
                ),
            ));
        }
    }
    if !inputs.iter().any(|f| f.kind == FeatureType::State) {
        return Err(parse_err(
            path,
            format!("input_features has no `{STATE_KEY}`, which LeRobot's diffusion policy needs"),
        ));
    }
    let outputs = features_from_json(get(&cfg, "output_features", path)?, "output_features", path)?;
    let action = outputs
        .into_iter()
        .find(|f| f.name == ACTION_KEY && f.kind == FeatureType::Action)
        .ok_or_else(|| parse_err(path, "output_features has no ACTION `action`".into()))?;
    let obs_steps = count(&cfg, "n_obs_steps", path)?;
    let per_step: usize = inputs
        .iter()
        .map(|f| match f.kind {
            FeatureType::Visual => image_feature_width(&cfg),
            _ => f.width(),
        })
        .sum();
    let down_dims = get(&cfg, "down_dims", path)?
        .as_array()
        .and_then(|a| a.iter().map(Value::as_u64).collect::<Option<Vec<_>>>())
        .ok_or_else(|| parse_err(path, "`down_dims` must be a list of integers".into()))?;
    let unet = UnetConfig {
        action_dim: action.width(),
        horizon: count(&cfg, "horizon", path)?,
        cond_dim: obs_steps * per_step,
        down_dims: down_dims.into_iter().map(|d| d as usize).collect(),
        kernel_size: count(&cfg, "kernel_size", path)?,
        n_groups: count(&cfg, "n_groups", path)?,
        step_embed_dim: count(&cfg, "diffusion_step_embed_dim", path)?,
    };
    unet.validate()
        .map_err(|e| parse_err(path, format!("the U-Net: {e}")))?;
    let train_steps = count(&cfg, "num_train_timesteps", path)?;
    let inference = match cfg.get("num_inference_steps") {
        None | Some(Value::Null) => train_steps,
        Some(_) => count(&cfg, "num_inference_steps", path)?,
    };
    let sampler = match text(&cfg, "noise_scheduler_type", "DDPM", path)? {
        "DDIM" => Sampler::Ddim,
        "DDPM" if inference == train_steps => Sampler::Ddpm,
        "DDPM" => {
            return Err(parse_err(
                path,
                format!(
                    "DDPM over {inference} of {train_steps} steps is not supported (ipso's DDPM runs every step)"
                ),
            ));
        }
        other => {
            return Err(parse_err(
                path,
                format!("noise_scheduler_type `{other}` is neither DDPM nor DDIM"),
            ));
        }
    };
    let schedule = ScheduleConfig {
        num_train_steps: train_steps,
        clip_sample: cfg
            .get("clip_sample")
            .and_then(Value::as_bool)
            .unwrap_or(true),
        clip_range: cfg
            .get("clip_sample_range")
            .and_then(Value::as_f64)
            .unwrap_or(1.0) as f32,
        ddim_steps: if sampler == Sampler::Ddim {
            inference
        } else {
            10
        },
        sampler,
        noise_scale: 1.0,
    };
    let norm_map = match cfg.get("normalization_mapping") {
        Some(v) => NormMap::from_json(v, "normalization_mapping", path)?,
        None => NormMap::default(),
    };
    let encoder = encoder_of(&cfg, &inputs, path)?;
    Ok(LeRobotConfig {
        inputs,
        action,
        norm_map,
        unet,
        schedule,
        obs_steps,
        action_steps: count(&cfg, "n_action_steps", path)?,
        encoder,
    })
}

/// The full `config.json` LeRobot 0.4.4 writes for this policy. The vision settings are the
/// encoder's (crop, keypoints; random crops in training as ipso trains), LeRobot's defaults
/// without an image input; the optimiser and LR-scheduler fields are
/// LeRobot's training presets for fine-tuning, not a record of how ipso trained the weights.
pub fn config_json(cfg: &LeRobotConfig) -> Value {
    let u = &cfg.unet;
    let s = &cfg.schedule;
    let (scheduler, inference) = match s.sampler {
        Sampler::Ddim => ("DDIM", json!(s.ddim_steps)),
        Sampler::Ddpm => ("DDPM", Value::Null),
    };
    let drop_last = (u.horizon + 1).saturating_sub(cfg.action_steps + cfg.obs_steps);
    let head = json!({
        "type": "diffusion",
        "n_obs_steps": cfg.obs_steps,
        "input_features": features_to_json(&cfg.inputs),
        "output_features": features_to_json(std::slice::from_ref(&cfg.action)),
        "device": "cpu",
        "use_amp": false,
        "use_peft": false,
        "push_to_hub": false,
        "repo_id": null,
        "private": null,
        "tags": null,
        "license": null,
        "pretrained_path": null,
        "horizon": u.horizon,
        "n_action_steps": cfg.action_steps,
        "normalization_mapping": cfg.norm_map.to_json(),
        "drop_n_last_frames": drop_last,
    });
    let vision = json!({
        "vision_backbone": "resnet18",
        "resize_shape": null,
        "crop_ratio": 1.0,
        "crop_shape": cfg.encoder.as_ref().map(|e| [e.crop_h, e.crop_w]),
        "crop_is_random": true,
        "pretrained_backbone_weights": null,
        "use_group_norm": true,
        "spatial_softmax_num_keypoints": cfg.encoder.as_ref().map_or(32, |e| e.keypoints),
        "use_separate_rgb_encoder_per_camera": false,
    });
    let network = json!({
        "down_dims": u.down_dims,
        "kernel_size": u.kernel_size,
        "n_groups": u.n_groups,
        "diffusion_step_embed_dim": u.step_embed_dim,
        "use_film_scale_modulation": true,
        "noise_scheduler_type": scheduler,
        "num_train_timesteps": s.num_train_steps,
        "beta_schedule": "squaredcos_cap_v2",
        "beta_start": 0.0001,
        "beta_end": 0.02,
        "prediction_type": "epsilon",
        "clip_sample": s.clip_sample,
        "clip_sample_range": s.clip_range,
        "num_inference_steps": inference,
    });
    let training = json!({
        "compile_model": false,
        "compile_mode": "reduce-overhead",
        "do_mask_loss_for_padding": false,
        "optimizer_lr": 0.0001,
        "optimizer_betas": [0.95, 0.999],
        "optimizer_eps": 1e-08,
        "optimizer_weight_decay": 1e-06,
        "scheduler_name": "cosine",
        "scheduler_warmup_steps": 500,
    });
    let mut all = serde_json::Map::new();
    for part in [head, vision, network, training] {
        if let Value::Object(m) = part {
            all.extend(m);
        }
    }
    Value::Object(all)
}

/// Write `value` as pretty JSON to `path`.
pub(crate) fn write_json(path: &Path, value: &Value) -> Result<()> {
    let body = serde_json::to_string_pretty(value).expect("JSON values serialise");
    crate::error::write_file(path, body)
}
