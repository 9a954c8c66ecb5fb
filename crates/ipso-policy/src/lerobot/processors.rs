//! Normalisation statistics in both LeRobot layouts: the processor pipelines of LeRobot 0.4
//! (`policy_preprocessor.json` / `policy_postprocessor.json`, each naming a safetensors state
//! file of `<feature>.<stat>` tensors) and the buffers of earlier versions inside
//! `model.safetensors` (`normalize_inputs.buffer_<feature with _>.<stat>`, …); and how each
//! LeRobot mode becomes one ipso min-max range.

use super::config::write_json;
use super::features::{Feature, FeatureType, NormMap, NormMode, features_from_json, parse_err};
use crate::error::{PolicyError, Result, io_err};
use crate::tensors::{ShapedData, read_tensor_file, write_tensor_file};
use crate::unet::NamedTensor;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The pre-processor pipeline (rename, batch, device, normaliser).
pub const PREPROCESSOR_FILE: &str = "policy_preprocessor.json";
/// The post-processor pipeline (un-normaliser, device).
pub const POSTPROCESSOR_FILE: &str = "policy_postprocessor.json";
/// State file of the pre-processor's normaliser (its step 3).
pub const NORMALIZER_STATE_FILE: &str =
    "policy_preprocessor_step_3_normalizer_processor.safetensors";
/// State file of the post-processor's un-normaliser (its step 0).
pub const UNNORMALIZER_STATE_FILE: &str =
    "policy_postprocessor_step_0_unnormalizer_processor.safetensors";
/// Registry name of LeRobot's normaliser step.
pub const NORMALIZER: &str = "normalizer_processor";
/// Registry name of LeRobot's un-normaliser step.
pub const UNNORMALIZER: &str = "unnormalizer_processor";

/// Narrowest range ipso's min-max normaliser scales (below it, it centres the value instead).
const MIN_RANGE: f32 = 1e-6;

/// Statistics: feature name → statistic (`min`, `max`, `mean`, `std`, `q01`, …) → values.
pub type Stats = BTreeMap<String, BTreeMap<String, Vec<f32>>>;

/// A (un)normaliser step of a processor pipeline.
#[derive(Debug, Clone, PartialEq)]
pub struct NormStep {
    /// The features it (un)normalises.
    pub features: Vec<Feature>,
    /// Its mode per feature type.
    pub norm_map: NormMap,
    /// Its statistics.
    pub stats: Stats,
    /// The state file they came from.
    pub source: PathBuf,
}

/// Read the `registry` step of the pipeline `dir/file` and its state file.
pub fn read_norm_step(dir: &Path, file: &str, registry: &str) -> Result<NormStep> {
    let path = dir.join(file);
    if !path.is_file() {
        return Err(parse_err(
            &path,
            format!("missing processor file (LeRobot 0.4 keeps the `{registry}` statistics there)"),
        ));
    }
    let body = std::fs::read_to_string(&path).map_err(io_err(&path))?;
    let pipeline: Value =
        serde_json::from_str(&body).map_err(|e| parse_err(&path, e.to_string()))?;
    let steps = pipeline
        .get("steps")
        .and_then(Value::as_array)
        .ok_or_else(|| parse_err(&path, "no `steps` list".into()))?;
    let step = steps
        .iter()
        .find(|s| s.get("registry_name").and_then(Value::as_str) == Some(registry))
        .ok_or_else(|| parse_err(&path, format!("no `{registry}` step")))?;
    let config = step
        .get("config")
        .ok_or_else(|| parse_err(&path, format!("the `{registry}` step has no `config`")))?;
    let what = format!("{registry}.features");
    let features =
        features_from_json(config.get("features").unwrap_or(&Value::Null), &what, &path)?;
    let norm_map = NormMap::from_json(
        config.get("norm_map").unwrap_or(&Value::Null),
        &format!("{registry}.norm_map"),
        &path,
    )?;
    let state = step
        .get("state_file")
        .and_then(Value::as_str)
        .ok_or_else(|| {
            parse_err(
                &path,
                format!("the `{registry}` step names no `state_file`"),
            )
        })?;
    let state_path = dir.join(state);
    if !state_path.is_file() {
        return Err(parse_err(
            &state_path,
            format!("missing processor file (the state file {file} names for `{registry}`)"),
        ));
    }
    let mut stats = Stats::new();
    for (name, (_, values)) in read_tensor_file(&state_path)? {
        let (feature, stat) = name.rsplit_once('.').ok_or_else(|| {
            parse_err(
                &state_path,
                format!("tensor `{name}` is not named <feature>.<statistic>"),
            )
        })?;
        stats
            .entry(feature.to_string())
            .or_default()
            .insert(stat.to_string(), values);
    }
    Ok(NormStep {
        features,
        norm_map,
        stats,
        source: state_path,
    })
}

/// The statistics of `features` held as buffers in a pre-0.4 `model.safetensors` (`None`
/// when it holds none). Actions come from `unnormalize_outputs`, else `normalize_targets`.
pub fn stats_from_buffers(
    tensors: &BTreeMap<String, ShapedData>,
    features: &[Feature],
) -> Option<Stats> {
    let mut stats = Stats::new();
    for f in features {
        let prefixes: &[&str] = match f.kind {
            FeatureType::Action => &["unnormalize_outputs", "normalize_targets"],
            _ => &["normalize_inputs"],
        };
        let buffer = f.name.replace('.', "_");
        for prefix in prefixes {
            let head = format!("{prefix}.buffer_{buffer}.");
            let found: BTreeMap<String, Vec<f32>> = tensors
                .iter()
                .filter_map(|(k, (_, v))| k.strip_prefix(&head).map(|s| (s.to_string(), v.clone())))
                .collect();
            if !found.is_empty() {
                stats.insert(f.name.clone(), found);
                break;
            }
        }
    }
    (!stats.is_empty()).then_some(stats)
}

/// The ipso min-max range (min, max) that reproduces LeRobot's `mode` for `feature`:
/// MIN_MAX, QUANTILES and QUANTILE10 are the same formula on other statistics; MEAN_STD is
/// min-max on [mean − std, mean + std]; IDENTITY is min-max on [−1, 1]. `source` names the
/// file in errors.
pub fn min_max(
    feature: &Feature,
    mode: NormMode,
    stats: &Stats,
    source: &Path,
) -> Result<(Vec<f32>, Vec<f32>)> {
    let w = feature.width();
    if mode == NormMode::Identity {
        return Ok((vec![-1.0; w], vec![1.0; w]));
    }
    let of = stats.get(&feature.name);
    let stat = |s: &str| -> Result<&Vec<f32>> {
        let v = of.and_then(|m| m.get(s)).ok_or_else(|| {
            parse_err(
                source,
                format!(
                    "no `{}.{s}` statistics for {} normalisation (LeRobot would leave `{}` unnormalised without a word)",
                    feature.name,
                    mode.as_str(),
                    feature.name
                ),
            )
        })?;
        if v.len() != w {
            return Err(parse_err(
                source,
                format!(
                    "statistics `{}.{s}` have {} values, the feature has {w}",
                    feature.name,
                    v.len()
                ),
            ));
        }
        Ok(v)
    };
    let (lo, hi) = match mode {
        NormMode::MinMax => (stat("min")?.clone(), stat("max")?.clone()),
        NormMode::Quantiles => (stat("q01")?.clone(), stat("q99")?.clone()),
        NormMode::Quantile10 => (stat("q10")?.clone(), stat("q90")?.clone()),
        NormMode::MeanStd => {
            let (mean, std) = (stat("mean")?, stat("std")?);
            (
                mean.iter().zip(std).map(|(m, s)| m - s).collect(),
                mean.iter().zip(std).map(|(m, s)| m + s).collect(),
            )
        }
        NormMode::Identity => unreachable!("handled above"),
    };
    for (j, (a, b)) in lo.iter().zip(&hi).enumerate() {
        if !(a.is_finite() && b.is_finite()) || b - a < MIN_RANGE {
            return Err(PolicyError::Config(format!(
                "{}: dimension {j} of `{}` spans [{a}, {b}] under {}: ipso's normaliser centres a range under {MIN_RANGE} where LeRobot scales it, so the import would change the policy",
                source.display(),
                feature.name,
                mode.as_str()
            )));
        }
    }
    Ok((lo, hi))
}

fn normalizer_config(features: &[Feature], norm_map: &NormMap) -> Value {
    json!({
        "eps": 1e-08,
        "features": super::features::features_to_json(features),
        "norm_map": norm_map.to_json(),
    })
}

/// Write both pipelines and their state files (each holds every feature's statistics, as
/// LeRobot writes them).
pub fn write_processors(
    dir: &Path,
    inputs: &[Feature],
    action: &Feature,
    norm_map: &NormMap,
    stats: &Stats,
) -> Result<()> {
    let device = json!({"registry_name": "device_processor", "config": {"device": "cpu", "float_dtype": null}});
    let mut all = inputs.to_vec();
    all.push(action.clone());
    let pre = json!({
        "name": "policy_preprocessor",
        "steps": [
            {"registry_name": "rename_observations_processor", "config": {"rename_map": {}}},
            {"registry_name": "to_batch_processor", "config": {}},
            device,
            {
                "registry_name": NORMALIZER,
                "config": normalizer_config(&all, norm_map),
                "state_file": NORMALIZER_STATE_FILE,
            },
        ],
    });
    let post = json!({
        "name": "policy_postprocessor",
        "steps": [
            {
                "registry_name": UNNORMALIZER,
                "config": normalizer_config(std::slice::from_ref(action), norm_map),
                "state_file": UNNORMALIZER_STATE_FILE,
            },
            device,
        ],
    });
    write_json(&dir.join(PREPROCESSOR_FILE), &pre)?;
    write_json(&dir.join(POSTPROCESSOR_FILE), &post)?;
    // LeRobot broadcasts an image's statistics over (C, H, W): they are kept as (C, 1, 1).
    let image = |feature: &str| {
        inputs
            .iter()
            .any(|f| f.name == feature && f.kind == FeatureType::Visual)
    };
    let tensors: Vec<NamedTensor> = stats
        .iter()
        .flat_map(|(feature, m)| {
            let per_channel = image(feature);
            m.iter().map(move |(stat, v)| NamedTensor {
                name: format!("{feature}.{stat}"),
                shape: if per_channel {
                    vec![v.len(), 1, 1]
                } else {
                    vec![v.len()]
                },
                data: v.clone(),
            })
        })
        .collect();
    write_tensor_file(&dir.join(NORMALIZER_STATE_FILE), &tensors, None)?;
    write_tensor_file(&dir.join(UNNORMALIZER_STATE_FILE), &tensors, None)
}
