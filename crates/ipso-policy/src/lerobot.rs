//! LeRobot `DiffusionPolicy` checkpoints (`config.json` + `model.safetensors`): import of the
//! U-Net (and of the min-max statistics when the file carries them), and export of an ipso
//! policy in that format.
//!
//! The condition is LeRobot's: per observation step the state features then the environment
//! state, concatenated, steps in time order. Image features are not supported.

use crate::config::UnetConfig;
use crate::error::{PolicyError, Result, io_err};
use crate::policy::{DiffusionPolicy, PolicyMeta};
use crate::schedule::{Sampler, ScheduleConfig};
use crate::tensors::{read_tensor_file, write_tensor_file};
use crate::unet::{ConditionalUnet1d, NamedTensor, named_tensors, unet_from_tensors};
use burn::tensor::Device;
use ipso_data::normalizer::MinMaxNormalizer;
use serde_json::{Value, json};
use std::path::Path;

/// What a LeRobot config says about the network, the schedule and the observations.
#[derive(Debug, Clone, PartialEq)]
pub struct LeRobotSpec {
    /// The U-Net.
    pub unet: UnetConfig,
    /// The noise schedule.
    pub schedule: ScheduleConfig,
    /// Observation steps.
    pub obs_steps: usize,
    /// Executed actions per replan.
    pub action_steps: usize,
    /// Non-visual input features in condition order, with their widths.
    pub features: Vec<(String, usize)>,
}

fn field<'a>(cfg: &'a Value, key: &str, path: &Path) -> Result<&'a Value> {
    cfg.get(key).ok_or_else(|| PolicyError::Parse {
        path: path.to_path_buf(),
        msg: format!("missing field `{key}`"),
    })
}

fn as_usize(v: &Value, key: &str, path: &Path) -> Result<usize> {
    v.as_u64()
        .map(|x| x as usize)
        .ok_or_else(|| PolicyError::Parse {
            path: path.to_path_buf(),
            msg: format!("field `{key}` must be a non-negative integer"),
        })
}

fn width(feature: &Value, name: &str, path: &Path) -> Result<usize> {
    let shape = feature
        .get("shape")
        .and_then(Value::as_array)
        .ok_or_else(|| PolicyError::Parse {
            path: path.to_path_buf(),
            msg: format!("feature `{name}` has no shape"),
        })?;
    shape
        .iter()
        .map(|d| as_usize(d, name, path))
        .product::<Result<usize>>()
}

/// Read a LeRobot `config.json`.
pub fn read_lerobot_config(path: &Path) -> Result<LeRobotSpec> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let cfg: Value = serde_json::from_str(&text).map_err(|e| PolicyError::Parse {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    let get = |k: &str| field(&cfg, k, path);
    let kind = get("type")?.as_str().unwrap_or("");
    if kind != "diffusion" {
        return Err(PolicyError::Config(format!(
            "{}: policy type `{kind}` is not `diffusion`",
            path.display()
        )));
    }
    for (key, want) in [
        ("beta_schedule", "squaredcos_cap_v2"),
        ("prediction_type", "epsilon"),
    ] {
        let got = get(key)?.as_str().unwrap_or("");
        if got != want {
            return Err(PolicyError::Config(format!(
                "{}: {key} `{got}` is not supported (only `{want}`)",
                path.display()
            )));
        }
    }
    let inputs = get("input_features")?
        .as_object()
        .ok_or_else(|| PolicyError::Config("input_features must be an object".into()))?;
    let mut features = Vec::new();
    for key in ["observation.state", "observation.environment_state"] {
        if let Some(f) = inputs.get(key) {
            features.push((key.to_string(), width(f, key, path)?));
        }
    }
    if let Some(k) = inputs.keys().find(|k| k.starts_with("observation.image")) {
        return Err(PolicyError::Config(format!(
            "{}: image feature `{k}` needs the vision encoder, which ipso does not load yet",
            path.display()
        )));
    }
    let action = get("output_features")?
        .get("action")
        .ok_or_else(|| PolicyError::Config("output_features has no `action`".into()))?;
    let obs_steps = as_usize(get("n_obs_steps")?, "n_obs_steps", path)?;
    let per_step: usize = features.iter().map(|f| f.1).sum();
    let down_dims = get("down_dims")?
        .as_array()
        .ok_or_else(|| PolicyError::Config("down_dims must be a list".into()))?
        .iter()
        .map(|d| as_usize(d, "down_dims", path))
        .collect::<Result<Vec<_>>>()?;
    let unet = UnetConfig {
        action_dim: width(action, "action", path)?,
        horizon: as_usize(get("horizon")?, "horizon", path)?,
        cond_dim: obs_steps * per_step,
        down_dims,
        kernel_size: as_usize(get("kernel_size")?, "kernel_size", path)?,
        n_groups: as_usize(get("n_groups")?, "n_groups", path)?,
        step_embed_dim: as_usize(
            get("diffusion_step_embed_dim")?,
            "diffusion_step_embed_dim",
            path,
        )?,
    };
    unet.validate().map_err(PolicyError::Config)?;
    let schedule = ScheduleConfig {
        num_train_steps: as_usize(get("num_train_timesteps")?, "num_train_timesteps", path)?,
        clip_sample: get("clip_sample")?.as_bool().unwrap_or(true),
        clip_range: get("clip_sample_range")?.as_f64().unwrap_or(1.0) as f32,
        ddim_steps: cfg
            .get("num_inference_steps")
            .and_then(Value::as_u64)
            .map_or(10, |v| v as usize),
        sampler: Sampler::Ddim,
        noise_scale: 1.0,
    };
    Ok(LeRobotSpec {
        unet,
        schedule,
        obs_steps,
        action_steps: as_usize(get("n_action_steps")?, "n_action_steps", path)?,
        features,
    })
}

/// Load the U-Net of a LeRobot checkpoint directory (no normalisation statistics needed).
pub fn load_lerobot_unet(dir: &Path, device: &Device) -> Result<(LeRobotSpec, ConditionalUnet1d)> {
    let spec = read_lerobot_config(&dir.join("config.json"))?;
    let tensors = read_tensor_file(&dir.join("model.safetensors"))?;
    let unet = unet_from_tensors(&spec.unet, &tensors, device)?;
    Ok((spec, unet))
}

/// Load a LeRobot checkpoint as a full policy; its `model.safetensors` must carry the min-max
/// buffers (`normalize_inputs.buffer_<feature>.{min,max}`, `normalize_targets.buffer_action`).
pub fn load_lerobot_policy(dir: &Path) -> Result<DiffusionPolicy> {
    let device = Device::flex();
    let (spec, unet) = load_lerobot_unet(dir, &device)?;
    let tensors = read_tensor_file(&dir.join("model.safetensors"))?;
    let stat = |prefix: &str, key: &str, which: &str| -> Result<Vec<f32>> {
        let name = format!("{prefix}.buffer_{}.{which}", key.replace('.', "_"));
        tensors
            .get(&name)
            .map(|(_, v)| v.clone())
            .ok_or_else(|| PolicyError::MissingTensor(format!(
                "{name} (normalisation statistics; this checkpoint keeps them elsewhere or not at all)"
            )))
    };
    let (mut min, mut max) = (Vec::new(), Vec::new());
    for (key, _) in &spec.features {
        min.extend(stat("normalize_inputs", key, "min")?);
        max.extend(stat("normalize_inputs", key, "max")?);
    }
    let meta = PolicyMeta {
        obs_dim: spec.unet.cond_dim / spec.obs_steps.max(1),
        obs_steps: spec.obs_steps,
        action_steps: spec.action_steps,
        obs_normalizer: MinMaxNormalizer { min, max },
        obs_features: Default::default(),
        action_normalizer: MinMaxNormalizer {
            min: stat("normalize_targets", "action", "min")?,
            max: stat("normalize_targets", "action", "max")?,
        },
        unet: spec.unet,
        schedule: spec.schedule,
        train_step: 0,
        provenance: json!({"lerobot_checkpoint": dir.display().to_string()}),
    };
    DiffusionPolicy::new(meta, unet, device)
}

/// Write `policy` as a LeRobot checkpoint: `config.json` with one state feature of width
/// obs_dim, and `model.safetensors` with the U-Net and the min-max buffers.
pub fn export_lerobot(policy: &DiffusionPolicy, dir: &Path) -> Result<()> {
    let m = &policy.meta;
    let u = &m.unet;
    if m.obs_features.fourier_octaves > 0 {
        return Err(PolicyError::Config(
            "this policy conditions on Fourier observation features, which a LeRobot checkpoint cannot describe".into(),
        ));
    }
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let config = json!({
        "type": "diffusion",
        "n_obs_steps": m.obs_steps,
        "input_features": {"observation.state": {"type": "STATE", "shape": [m.obs_dim]}},
        "output_features": {"action": {"type": "ACTION", "shape": [u.action_dim]}},
        "horizon": u.horizon,
        "n_action_steps": m.action_steps,
        "normalization_mapping": {"STATE": "MIN_MAX", "ACTION": "MIN_MAX"},
        "down_dims": u.down_dims,
        "kernel_size": u.kernel_size,
        "n_groups": u.n_groups,
        "diffusion_step_embed_dim": u.step_embed_dim,
        "use_film_scale_modulation": true,
        "noise_scheduler_type": "DDIM",
        "num_train_timesteps": m.schedule.num_train_steps,
        "beta_schedule": "squaredcos_cap_v2",
        "prediction_type": "epsilon",
        "clip_sample": m.schedule.clip_sample,
        "clip_sample_range": m.schedule.clip_range,
        "num_inference_steps": m.schedule.ddim_steps,
    });
    let path = dir.join("config.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&config).expect("serialises"),
    )
    .map_err(io_err(&path))?;
    let mut tensors = named_tensors(&policy.unet);
    let mut buffer = |name: &str, v: &[f32]| {
        tensors.push(NamedTensor {
            name: name.to_string(),
            shape: vec![v.len()],
            data: v.to_vec(),
        })
    };
    buffer(
        "normalize_inputs.buffer_observation_state.min",
        &m.obs_normalizer.min,
    );
    buffer(
        "normalize_inputs.buffer_observation_state.max",
        &m.obs_normalizer.max,
    );
    for prefix in ["normalize_targets", "unnormalize_outputs"] {
        buffer(
            &format!("{prefix}.buffer_action.min"),
            &m.action_normalizer.min,
        );
        buffer(
            &format!("{prefix}.buffer_action.max"),
            &m.action_normalizer.max,
        );
    }
    write_tensor_file(&dir.join("model.safetensors"), &tensors, None)
}
