//! Building an [`RgbEncoder`] from tensors: LeRobot-named ones (`diffusion.rgb_encoder.…`,
//! checked for presence, shape and finiteness, each error naming the tensor) or plain values in
//! [`EncoderConfig::param_specs`] order, packed into the layers of `resnet.rs`.

use std::collections::BTreeMap;

use super::config::has_downsample;
use super::conv2d::Conv2d;
use super::norm2d::GroupNorm2d;
use super::resnet::{Block, Net};
use super::{EncoderConfig, RgbEncoder, VisionError};
use crate::fast::gemm::PackedLinear;
use crate::tensors::ShapedData;

/// Build the encoder from a loaded tensor map (e.g. `ipso_policy::tensors::read_tensor_file` of
/// a LeRobot `model.safetensors`), its tensors named `prefix` + spec name (LeRobot:
/// [`super::RGB_ENCODER_PREFIX`]). Other tensors in the map are ignored.
pub fn rgb_encoder_from_tensors(
    cfg: &EncoderConfig,
    tensors: &BTreeMap<String, ShapedData>,
    prefix: &str,
) -> Result<RgbEncoder, VisionError> {
    RgbEncoder::from_tensors(cfg, prefix, |name| tensors.get(name).cloned())
}

/// The first non-finite value of `data`, as an error naming tensor `name`.
fn finite(name: &str, data: &[f32]) -> Result<(), VisionError> {
    match data.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(VisionError::BadValues {
            name: name.to_string(),
            msg: format!("non-finite value {} at index {i}", data[i]),
        }),
        None => Ok(()),
    }
}

impl RgbEncoder {
    /// Build from tensors named `prefix` + spec name; `get` returns (shape, row-major values)
    /// or `None` when absent. Missing tensors, wrong shapes, wrong lengths and NaN/∞ are errors
    /// naming the tensor.
    pub fn from_tensors(
        cfg: &EncoderConfig,
        prefix: &str,
        get: impl Fn(&str) -> Option<(Vec<usize>, Vec<f32>)>,
    ) -> Result<Self, VisionError> {
        cfg.validate()?;
        let mut values = Vec::new();
        for (name, expected) in cfg.param_specs() {
            let full = format!("{prefix}{name}");
            let Some((found, data)) = get(&full) else {
                return Err(VisionError::Missing {
                    name: full,
                    expected,
                });
            };
            if found != expected {
                return Err(VisionError::Shape {
                    name: full,
                    expected,
                    found,
                });
            }
            finite(&full, &data)?;
            values.push(data);
        }
        Self::from_values(cfg, values)
    }

    /// Build from every tensor's values in [`EncoderConfig::param_specs`] order and torch
    /// layout (`pos_grid` last), e.g. [`RgbEncoder::values`] after an optimiser step.
    pub fn from_values(cfg: &EncoderConfig, values: Vec<Vec<f32>>) -> Result<Self, VisionError> {
        cfg.validate()?;
        let specs = cfg.param_specs();
        if values.len() != specs.len() {
            return Err(VisionError::Input {
                what: "values",
                msg: format!(
                    "{} tensors given, the encoder has {}",
                    values.len(),
                    specs.len()
                ),
            });
        }
        for ((name, shape), v) in specs.iter().zip(&values) {
            let need: usize = shape.iter().product();
            if v.len() != need {
                return Err(VisionError::BadValues {
                    name: name.clone(),
                    msg: format!("{} values, its shape {shape:?} needs {need}", v.len()),
                });
            }
            finite(name, v)?;
        }
        let net = build(cfg, &values);
        Ok(Self {
            cfg: cfg.clone(),
            net,
            values,
        })
    }
}

/// Pack the layers from values in `param_specs` order (lengths already checked).
fn build(cfg: &EncoderConfig, values: &[Vec<f32>]) -> Net {
    let w = cfg.widths;
    let mut idx = 0usize;
    let mut take = |n: usize| {
        let out = &values[idx..idx + n];
        idx += n;
        out
    };
    let norm = |v: &[Vec<f32>], c: usize| GroupNorm2d {
        groups: c / 16,
        gamma: v[0].clone(),
        beta: v[1].clone(),
    };
    let stem = Conv2d::new(&take(1)[0], None, [w[0], cfg.channels, 7], 2, 3);
    let stem_gn = norm(take(2), w[0]);
    let mut blocks = Vec::new();
    let mut c_in = w[0];
    for (s, &ws) in w.iter().enumerate() {
        for j in 0..2 {
            let (cin, stride) = if j == 0 {
                (c_in, if s > 0 { 2 } else { 1 })
            } else {
                (ws, 1)
            };
            let conv1 = Conv2d::new(&take(1)[0], None, [ws, cin, 3], stride, 1);
            let gn1 = norm(take(2), ws);
            let conv2 = Conv2d::new(&take(1)[0], None, [ws, ws, 3], 1, 1);
            let gn2 = norm(take(2), ws);
            let down = (j == 0 && has_downsample(s, c_in, ws)).then(|| {
                let conv = Conv2d::new(&take(1)[0], None, [ws, cin, 1], stride, 0);
                (conv, norm(take(2), ws))
            });
            blocks.push(Block {
                conv1,
                gn1,
                conv2,
                gn2,
                down,
            });
        }
        c_in = ws;
    }
    let k = cfg.keypoints;
    let kv = take(2);
    let kp = Conv2d::new(&kv[0], Some(&kv[1]), [k, w[3], 1], 1, 0);
    let f = cfg.feature_dim();
    let ov = take(2);
    let ow = &ov[0];
    let out = PackedLinear::new(f, f, |p, j| ow[j * f + p], &ov[1]);
    let pos = take(1)[0].clone();
    Net {
        stem,
        stem_gn,
        blocks,
        kp,
        pos,
        out,
    }
}
