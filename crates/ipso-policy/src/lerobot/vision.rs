//! The image input of a LeRobot diffusion checkpoint: its vision settings in `config.json`
//! (backbone, GroupNorm, crop, keypoints) as ipso's [`EncoderConfig`], and the image's
//! MEAN_STD statistics as ipso's per-channel [`ImageNorm`], both ways.

use super::config::text;
use super::features::{Feature, FeatureType, NormMode, parse_err};
use super::processors::Stats;
use crate::error::{PolicyError, Result};
use crate::vision::{EncoderConfig, ImageNorm};
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;

/// Width of one image's features in LeRobot's condition (SpatialSoftmax keypoints, x and y).
pub(super) fn image_feature_width(cfg: &Value) -> usize {
    2 * cfg
        .get("spatial_softmax_num_keypoints")
        .and_then(Value::as_u64)
        .unwrap_or(32) as usize
}

/// Stage widths of LeRobot's `resnet18` backbone.
const RESNET18_WIDTHS: [usize; 4] = [64, 128, 256, 512];

/// The encoder a config describes for its image input (None without one); what ipso's
/// encoder is not (another backbone, BatchNorm, a resize, several cameras) is refused by name.
pub(super) fn encoder_of(
    cfg: &Value,
    inputs: &[Feature],
    path: &Path,
) -> Result<Option<EncoderConfig>> {
    let images: Vec<&Feature> = inputs
        .iter()
        .filter(|f| f.kind == FeatureType::Visual)
        .collect();
    let f = match images[..] {
        [] => return Ok(None),
        [f] => f,
        _ => {
            return Err(parse_err(
                path,
                format!(
                    "{} image inputs: ipso's image policy has one camera",
                    images.len()
                ),
            ));
        }
    };
    let &[channels, image_h, image_w] = &f.shape[..] else {
        return Err(parse_err(
            path,
            format!(
                "image feature `{}` has shape {:?}, not (C, H, W)",
                f.name, f.shape
            ),
        ));
    };
    let backbone = text(cfg, "vision_backbone", "resnet18", path)?;
    if backbone != "resnet18" {
        return Err(parse_err(
            path,
            format!("vision_backbone `{backbone}` is not supported (only `resnet18`)"),
        ));
    }
    if cfg.get("use_group_norm").and_then(Value::as_bool) == Some(false) {
        return Err(parse_err(
            path,
            "use_group_norm = false is not supported (ipso's encoder has GroupNorm)".into(),
        ));
    }
    if !cfg.get("resize_shape").is_none_or(Value::is_null) {
        return Err(parse_err(
            path,
            "resize_shape is not supported (ipso's encoder crops the image as it comes)".into(),
        ));
    }
    if cfg
        .get("crop_ratio")
        .and_then(Value::as_f64)
        .is_some_and(|r| r != 1.0)
    {
        return Err(parse_err(
            path,
            "crop_ratio other than 1.0 is not supported (ipso crops to crop_shape)".into(),
        ));
    }
    let (crop_h, crop_w) = match cfg.get("crop_shape") {
        None | Some(Value::Null) => (image_h, image_w),
        Some(v) => match v
            .as_array()
            .and_then(|a| a.iter().map(Value::as_u64).collect::<Option<Vec<_>>>())
            .as_deref()
        {
            Some(&[h, w]) => (h as usize, w as usize),
            _ => {
                return Err(parse_err(
                    path,
                    format!("`crop_shape` must be null or [height, width], got {v}"),
                ));
            }
        },
    };
    let encoder = EncoderConfig {
        channels,
        image_h,
        image_w,
        crop_h,
        crop_w,
        widths: RESNET18_WIDTHS,
        keypoints: image_feature_width(cfg) / 2,
    };
    encoder
        .validate()
        .map_err(|e| parse_err(path, format!("the image encoder: {e}")))?;
    Ok(Some(encoder))
}

/// Refuse an encoder LeRobot's config cannot describe (it names only the ResNet-18 widths
/// and an RGB image).
pub fn check_lerobot_encoder(e: &EncoderConfig) -> Result<()> {
    if e.widths != RESNET18_WIDTHS || e.channels != 3 {
        return Err(PolicyError::Config(format!(
            "the image encoder has {} channels and stage widths {:?}; LeRobot's `resnet18` backbone has 3 and {RESNET18_WIDTHS:?}",
            e.channels, e.widths
        )));
    }
    Ok(())
}

/// The image statistics LeRobot's MEAN_STD needs: per-channel `mean` and `std` of values in
/// [0, 1] (written with shape (C, 1, 1), as LeRobot keeps image statistics).
pub fn image_stats(norm: &ImageNorm) -> BTreeMap<String, Vec<f32>> {
    BTreeMap::from([
        ("mean".to_string(), norm.mean.clone()),
        ("std".to_string(), norm.std.clone()),
    ])
}

/// ipso's normalisation of the image `feature` under LeRobot's `mode`: MEAN_STD its
/// per-channel statistics (LeRobot divides by std + 1e-8, ipso by std: a relative difference
/// under 1e-7 at PushT's spreads), IDENTITY mean 0 and std 1; other modes are refused.
/// `source` names the file in errors.
pub fn image_norm(
    feature: &Feature,
    mode: NormMode,
    stats: &Stats,
    source: &Path,
) -> Result<ImageNorm> {
    let channels = feature.shape.first().copied().unwrap_or(0);
    let norm = match mode {
        NormMode::Identity => ImageNorm {
            mean: vec![0.0; channels],
            std: vec![1.0; channels],
        },
        NormMode::MeanStd => {
            let stat = |s: &str| -> Result<Vec<f32>> {
                let v = stats
                    .get(&feature.name)
                    .and_then(|m| m.get(s))
                    .ok_or_else(|| {
                        parse_err(
                            source,
                            format!("no `{}.{s}` statistics for MEAN_STD", feature.name),
                        )
                    })?;
                if v.len() != channels {
                    return Err(parse_err(
                        source,
                        format!(
                            "statistics `{}.{s}` have {} values, the image has {channels} channels",
                            feature.name,
                            v.len()
                        ),
                    ));
                }
                Ok(v.clone())
            };
            ImageNorm {
                mean: stat("mean")?,
                std: stat("std")?,
            }
        }
        other => {
            return Err(PolicyError::Config(format!(
                "{}: image `{}` normalised {}: ipso's image policy normalises images by mean and std (MEAN_STD or IDENTITY)",
                source.display(),
                feature.name,
                other.as_str()
            )));
        }
    };
    if !norm.std.iter().all(|s| s.is_finite() && *s > 0.0)
        || !norm.mean.iter().all(|m| m.is_finite())
    {
        return Err(PolicyError::Config(format!(
            "{}: image `{}` statistics need finite means and positive stds, got {norm:?}",
            source.display(),
            feature.name
        )));
    }
    Ok(norm)
}

/// The image feature of a config's inputs, if any.
pub fn image_feature(inputs: &[Feature]) -> Option<&Feature> {
    inputs.iter().find(|f| f.kind == FeatureType::Visual)
}
