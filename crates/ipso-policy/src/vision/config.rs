//! The encoder's sizes ([`EncoderConfig`]), the feature-map sizes they imply, and the list of
//! its parameter tensors in LeRobot's names and torch layout ([`EncoderConfig::param_specs`]).

use super::VisionError;
use serde::{Deserialize, Serialize};

/// Prefix of the RGB encoder's tensors in a LeRobot `DiffusionPolicy` checkpoint.
pub const RGB_ENCODER_PREFIX: &str = "diffusion.rgb_encoder.";

/// Sizes of LeRobot's `DiffusionRgbEncoder` with a ResNet-18-shaped, GroupNorm backbone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// Channels of an observation image (3 for RGB).
    pub channels: usize,
    /// Observation image height, pixels.
    pub image_h: usize,
    /// Observation image width, pixels.
    pub image_w: usize,
    /// Crop height, pixels (random in training, centred at inference).
    pub crop_h: usize,
    /// Crop width, pixels.
    pub crop_w: usize,
    /// Channels of the four residual stages (ResNet-18: 64, 128, 256, 512); the stem has
    /// `widths[0]`. Each a multiple of 16 (GroupNorm groups = channels / 16).
    pub widths: [usize; 4],
    /// SpatialSoftmax keypoints (LeRobot's `spatial_softmax_num_keypoints`).
    pub keypoints: usize,
}

impl EncoderConfig {
    /// The reference's encoder: 96 x 96 RGB, 84 x 84 crop, ResNet-18 widths, 32 keypoints.
    pub fn resnet18() -> Self {
        Self {
            channels: 3,
            image_h: 96,
            image_w: 96,
            crop_h: 84,
            crop_w: 84,
            widths: [64, 128, 256, 512],
            keypoints: 32,
        }
    }

    /// Width of the feature vector per image: 2 · keypoints (LeRobot's `feature_dim`).
    pub fn feature_dim(&self) -> usize {
        2 * self.keypoints
    }

    /// Fail unless the sizes describe a buildable encoder.
    pub fn validate(&self) -> Result<(), VisionError> {
        let bad = |m: String| Err(VisionError::Config(m));
        if self.channels == 0 || self.keypoints == 0 {
            return bad("channels and keypoints must be positive".into());
        }
        if let Some(w) = self.widths.iter().find(|&&w| w == 0 || w % 16 != 0) {
            return bad(format!("stage width {w} is not a positive multiple of 16"));
        }
        if self.crop_h == 0 || self.crop_w == 0 {
            return bad("the crop must be at least 1 x 1".into());
        }
        if self.crop_h > self.image_h || self.crop_w > self.image_w {
            return bad(format!(
                "crop {}x{} is larger than the image {}x{}",
                self.crop_h, self.crop_w, self.image_h, self.image_w
            ));
        }
        Ok(())
    }

    /// Height and width of each stage's output for the crop: the stem (conv 7x7 s2 p3),
    /// the max pool (3x3 s2 p1), then stages 1-4 (stride 1, 2, 2, 2).
    pub fn map_sizes(&self) -> [(usize, usize); 6] {
        let half = |n: usize| (n - 1) / 2 + 1;
        let stem = (half(self.crop_h), half(self.crop_w));
        let pool = (half(stem.0), half(stem.1));
        let s2 = (half(pool.0), half(pool.1));
        let s3 = (half(s2.0), half(s2.1));
        let s4 = (half(s3.0), half(s3.1));
        [stem, pool, pool, s2, s3, s4]
    }

    /// Height and width of the last feature map (3 x 3 for an 84 x 84 crop).
    pub fn final_map(&self) -> (usize, usize) {
        self.map_sizes()[5]
    }

    /// Every tensor of the encoder (names relative to [`RGB_ENCODER_PREFIX`]) with its torch
    /// shape, in a fixed order: parameters first, then the `pool.pos_grid` buffer last.
    pub fn param_specs(&self) -> Vec<(String, Vec<usize>)> {
        let mut out = Vec::new();
        let w = self.widths;
        let c = self.channels;
        let norm = |out: &mut Vec<(String, Vec<usize>)>, name: &str, ch: usize| {
            out.push((format!("{name}.weight"), vec![ch]));
            out.push((format!("{name}.bias"), vec![ch]));
        };
        out.push(("backbone.0.weight".into(), vec![w[0], c, 7, 7]));
        norm(&mut out, "backbone.1", w[0]);
        let mut c_in = w[0];
        for (s, &ws) in w.iter().enumerate() {
            for j in 0..2 {
                let p = format!("backbone.{}.{j}", 4 + s);
                let cin = if j == 0 { c_in } else { ws };
                out.push((format!("{p}.conv1.weight"), vec![ws, cin, 3, 3]));
                norm(&mut out, &format!("{p}.bn1"), ws);
                out.push((format!("{p}.conv2.weight"), vec![ws, ws, 3, 3]));
                norm(&mut out, &format!("{p}.bn2"), ws);
                if j == 0 && has_downsample(s, c_in, ws) {
                    out.push((format!("{p}.downsample.0.weight"), vec![ws, cin, 1, 1]));
                    norm(&mut out, &format!("{p}.downsample.1"), ws);
                }
            }
            c_in = ws;
        }
        let k = self.keypoints;
        out.push(("pool.nets.weight".into(), vec![k, w[3], 1, 1]));
        out.push(("pool.nets.bias".into(), vec![k]));
        let f = self.feature_dim();
        out.push(("out.weight".into(), vec![f, f]));
        out.push(("out.bias".into(), vec![f]));
        let (h, ww) = self.final_map();
        out.push((POS_GRID.into(), vec![h * ww, 2]));
        out
    }
}

/// Name of the SpatialSoftmax coordinate buffer (not a trained parameter).
pub(crate) const POS_GRID: &str = "pool.pos_grid";

/// Whether the first block of stage `s` (0-based) has a 1x1 downsample: torchvision adds one
/// when the stride is not 1 (stages 2-4) or the width changes.
pub(crate) fn has_downsample(s: usize, c_in: usize, c_out: usize) -> bool {
    s > 0 || c_in != c_out
}
