//! Import: a LeRobot diffusion checkpoint directory — `config.json`, `model.safetensors`, and
//! the statistics either in LeRobot 0.4's processor files or (before 0.4) as buffers in the
//! model — becomes an ipso policy whose observation step is ipso's [environment state, state],
//! or, with an image input, an image policy observing the state and the image.

use super::config::{CONFIG_FILE, LeRobotConfig, read_config};
use super::features::{Feature, FeatureType, ObsLayout, parse_err, permute_condition};
use super::processors::{
    NORMALIZER, POSTPROCESSOR_FILE, PREPROCESSOR_FILE, Stats, UNNORMALIZER, min_max,
    read_norm_step, stats_from_buffers,
};
use super::vision::{image_feature, image_norm};
use crate::error::Result;
use crate::image::ImageObs;
use crate::policy::{DiffusionPolicy, PolicyMeta};
use crate::tensors::{ShapedData, read_tensor_file};
use crate::unet::{ConditionalUnet1d, unet_from_tensors};
use crate::vision::{ImageNorm, RGB_ENCODER_PREFIX, rgb_encoder_from_tensors};
use crate::weights::WEIGHTS_FILE;
use burn::tensor::Device;
use ipso_data::normalizer::MinMaxNormalizer;
use serde_json::json;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where an imported checkpoint kept its statistics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StatsLayout {
    /// LeRobot 0.4: processor pipelines next to the model.
    Processors,
    /// Before 0.4: buffers inside `model.safetensors`.
    ModelBuffers,
}

impl StatsLayout {
    /// A description for provenance records.
    pub fn describe(self) -> &'static str {
        match self {
            Self::Processors => "processor files (LeRobot 0.4)",
            Self::ModelBuffers => "model.safetensors buffers (LeRobot before 0.4)",
        }
    }
}

/// The U-Net of a LeRobot checkpoint as LeRobot runs it (condition columns in LeRobot's
/// order), without statistics: for comparing networks output for output.
pub fn load_lerobot_unet(
    dir: &Path,
    device: &Device,
) -> Result<(LeRobotConfig, ConditionalUnet1d)> {
    let cfg = read_config(&dir.join(CONFIG_FILE))?;
    let tensors = read_tensor_file(&dir.join(WEIGHTS_FILE))?;
    let unet = unet_from_tensors(&cfg.unet, &tensors, device)?;
    Ok((cfg, unet))
}

/// One feature's ipso min-max range under a step's mode and statistics.
struct Source<'a> {
    norm_map: &'a super::features::NormMap,
    stats: &'a Stats,
    listed: Option<&'a [Feature]>,
    path: PathBuf,
}

impl Source<'_> {
    fn range(&self, f: &Feature) -> Result<(Vec<f32>, Vec<f32>)> {
        self.check_listed(f)?;
        min_max(f, self.norm_map.mode(f.kind), self.stats, &self.path)
    }

    /// The image feature `f`'s mean/std normalisation.
    fn image(&self, f: &Feature) -> Result<ImageNorm> {
        self.check_listed(f)?;
        image_norm(f, self.norm_map.mode(f.kind), self.stats, &self.path)
    }

    /// Fail unless the step lists `f` as config.json does (when it lists its features).
    fn check_listed(&self, f: &Feature) -> Result<()> {
        if let Some(listed) = self.listed {
            match listed.iter().find(|g| g.name == f.name) {
                Some(g) if g.kind == f.kind && g.width() == f.width() => {}
                Some(g) => {
                    return Err(parse_err(
                        &self.path,
                        format!(
                            "feature `{}` is {} {:?} here but {} {:?} in config.json",
                            f.name,
                            g.kind.as_str(),
                            g.shape,
                            f.kind.as_str(),
                            f.shape
                        ),
                    ));
                }
                None => {
                    return Err(parse_err(
                        &self.path,
                        format!("the (un)normaliser does not list feature `{}`", f.name),
                    ));
                }
            }
        }
        Ok(())
    }
}

fn normalizer(parts: Vec<(Vec<f32>, Vec<f32>)>) -> MinMaxNormalizer {
    let (mut min, mut max) = (Vec::new(), Vec::new());
    for (lo, hi) in parts {
        min.extend(lo);
        max.extend(hi);
    }
    MinMaxNormalizer { min, max }
}

/// An imported checkpoint's normalisation, in ipso's terms.
struct Norms {
    /// The vector observation's min-max ranges, ipso's order.
    obs: MinMaxNormalizer,
    /// The action's.
    action: MinMaxNormalizer,
    /// The image's mean/std, with an image input.
    image: Option<ImageNorm>,
    /// Where the statistics came from.
    source: StatsLayout,
}

/// The observation, action and image normalisation, in ipso's order, and where they came
/// from.
fn normalizers(
    dir: &Path,
    cfg: &LeRobotConfig,
    tensors: &BTreeMap<String, ShapedData>,
) -> Result<Norms> {
    let (pre, post) = (dir.join(PREPROCESSOR_FILE), dir.join(POSTPROCESSOR_FILE));
    // ipso's observation order: environment state, then state (the image apart).
    let mut inputs: Vec<&Feature> = cfg
        .inputs
        .iter()
        .filter(|f| f.kind != FeatureType::Visual)
        .collect();
    inputs.sort_by_key(|f| f.kind != FeatureType::Env);
    let image = image_feature(&cfg.inputs);
    if pre.exists() || post.exists() {
        let n = read_norm_step(dir, PREPROCESSOR_FILE, NORMALIZER)?;
        let u = read_norm_step(dir, POSTPROCESSOR_FILE, UNNORMALIZER)?;
        let obs = Source {
            norm_map: &n.norm_map,
            stats: &n.stats,
            listed: Some(&n.features),
            path: n.source.clone(),
        };
        let act = Source {
            norm_map: &u.norm_map,
            stats: &u.stats,
            listed: Some(&u.features),
            path: u.source.clone(),
        };
        let o = inputs.iter().map(|f| obs.range(f)).collect::<Result<_>>()?;
        let a = act.range(&cfg.action)?;
        return Ok(Norms {
            obs: normalizer(o),
            action: normalizer(vec![a]),
            image: image.map(|f| obs.image(f)).transpose()?,
            source: StatsLayout::Processors,
        });
    }
    let mut all = cfg.inputs.clone();
    all.push(cfg.action.clone());
    let model = dir.join(WEIGHTS_FILE);
    let Some(stats) = stats_from_buffers(tensors, &all) else {
        return Err(parse_err(
            dir,
            format!(
                "no normalisation statistics: neither {PREPROCESSOR_FILE} / {POSTPROCESSOR_FILE} (LeRobot 0.4) nor normalize_inputs buffers in {WEIGHTS_FILE} (before 0.4)"
            ),
        ));
    };
    let src = Source {
        norm_map: &cfg.norm_map,
        stats: &stats,
        listed: None,
        path: model,
    };
    let o = inputs.iter().map(|f| src.range(f)).collect::<Result<_>>()?;
    let a = src.range(&cfg.action)?;
    Ok(Norms {
        obs: normalizer(o),
        action: normalizer(vec![a]),
        image: image.map(|f| src.image(f)).transpose()?,
        source: StatsLayout::ModelBuffers,
    })
}

/// Import a LeRobot diffusion checkpoint directory (either layout) as an ipso policy.
pub fn import_lerobot(dir: &Path) -> Result<(DiffusionPolicy, StatsLayout)> {
    let cfg_path = dir.join(CONFIG_FILE);
    let cfg = read_config(&cfg_path)?;
    let layout: ObsLayout = cfg.layout(&cfg_path)?;
    let mut tensors = read_tensor_file(&dir.join(WEIGHTS_FILE))?;
    let norms = normalizers(dir, &cfg, &tensors)?;
    let source = norms.source;
    // With an image the condition is [state, image features] in both (no environment state).
    if cfg.encoder.is_none() {
        let map = layout.lerobot_to_ipso();
        for (name, (shape, data)) in tensors.iter_mut() {
            let d = cfg.unet.step_embed_dim;
            permute_condition(name, shape, data, d, cfg.obs_steps, &map)?;
        }
    }
    let device = Device::flex();
    let unet = unet_from_tensors(&cfg.unet, &tensors, &device)?;
    let observation = match &cfg.encoder {
        None => format!(
            "per step: observation.environment_state ({} values), then observation.state ({})",
            layout.env, layout.state
        ),
        Some(e) => format!(
            "per step: observation.state ({} values) and observation.image ({} x {} x {})",
            layout.state, e.channels, e.image_h, e.image_w
        ),
    };
    let meta = PolicyMeta {
        obs_dim: layout.width(),
        obs_steps: cfg.obs_steps,
        action_steps: cfg.action_steps,
        obs_normalizer: norms.obs,
        obs_features: Default::default(),
        action_normalizer: norms.action,
        unet: cfg.unet,
        schedule: cfg.schedule,
        train_step: 0,
        provenance: json!({"lerobot": {
            "from": dir.display().to_string(),
            "statistics": source.describe(),
            "state_dim": layout.state,
            "env_dim": layout.env,
            "observation": observation,
        }}),
    };
    let policy = match (cfg.encoder, norms.image) {
        (Some(encoder), Some(norm)) => {
            let net = rgb_encoder_from_tensors(&encoder, &tensors, RGB_ENCODER_PREFIX)?;
            let image = ImageObs { encoder, norm };
            DiffusionPolicy::new_image(meta, unet, image, net, device)?
        }
        _ => DiffusionPolicy::new(meta, unet, device)?,
    };
    Ok((policy, source))
}
