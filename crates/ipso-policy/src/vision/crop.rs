//! Observation images into the encoder's input: shape checks, the crop (centred at inference,
//! random in training), the (N, C, H, W) → padded channels-last copy, and the per-channel
//! mean/std normalisation of 8-bit frames.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::VisionError;
use super::config::EncoderConfig;
use super::map::Dims;

/// Top-left corner (row, column) of a crop, pixels.
pub type CropAt = (usize, usize);

/// The centre crop's corner, as torchvision's `CenterCrop` places it:
/// `round((image − crop) / 2)`, halves rounded to even.
pub fn centre_crop(cfg: &EncoderConfig) -> CropAt {
    let half = |d: usize| ((d as f64) / 2.0).round_ties_even() as usize;
    (
        half(cfg.image_h - cfg.crop_h),
        half(cfg.image_w - cfg.crop_w),
    )
}

/// `n` crop corners drawn uniformly (every valid corner equally likely) from `rng`, one per
/// frame. (LeRobot's torchvision `RandomCrop` draws one corner per batch; robomimic, the
/// original Diffusion Policy's, one per frame.)
pub fn random_crops(cfg: &EncoderConfig, n: usize, rng: &mut impl Rng) -> Vec<CropAt> {
    let (dh, dw) = (cfg.image_h - cfg.crop_h, cfg.image_w - cfg.crop_w);
    (0..n)
        .map(|_| (rng.random_range(0..=dh), rng.random_range(0..=dw)))
        .collect()
}

/// Fail unless `images` is an (N, C, H, W) batch of finite values of the encoder's image size,
/// with `shape` saying so, and `crops` (when given) holds N corners inside the image.
pub(crate) fn check_images(
    cfg: &EncoderConfig,
    images: &[f32],
    shape: [usize; 4],
    crops: Option<&[CropAt]>,
) -> Result<(), VisionError> {
    let [n, c, h, w] = shape;
    if c != cfg.channels || h != cfg.image_h || w != cfg.image_w {
        return Err(VisionError::Image {
            found: shape,
            channels: cfg.channels,
            height: cfg.image_h,
            width: cfg.image_w,
        });
    }
    if images.len() != n * c * h * w {
        return Err(VisionError::Input {
            what: "images",
            msg: format!(
                "{} values for shape {shape:?} ({} needed)",
                images.len(),
                n * c * h * w
            ),
        });
    }
    super::error::check_finite("images", images)?;
    if let Some(crops) = crops {
        if crops.len() != n {
            return Err(VisionError::Input {
                what: "crops",
                msg: format!("{} crop corners for {n} images", crops.len()),
            });
        }
        let (dh, dw) = (h - cfg.crop_h, w - cfg.crop_w);
        if let Some(&(y, x)) = crops.iter().find(|&&(y, x)| y > dh || x > dw) {
            return Err(VisionError::Input {
                what: "crops",
                msg: format!(
                    "corner ({y}, {x}) puts the {}x{} crop outside the {h}x{w} image",
                    cfg.crop_h, cfg.crop_w
                ),
            });
        }
    }
    Ok(())
}

/// Crop frames `first .. first + out.n` of the (N, C, H, W) batch `images` at their corners
/// into `out` (channels-last with border, zeroed beforehand), image size from `cfg`.
pub(crate) fn crop_into(
    cfg: &EncoderConfig,
    images: &[f32],
    first: usize,
    crops: &[CropAt],
    out: &mut [f32],
    od: Dims,
) {
    let (c, h, w) = (cfg.channels, cfg.image_h, cfg.image_w);
    for b in 0..od.n {
        let (top, left) = crops[first + b];
        let img = &images[(first + b) * c * h * w..(first + b + 1) * c * h * w];
        for y in 0..od.h {
            let o = od.at(b, y, 0);
            for ch in 0..c {
                let src = &img[(ch * h + top + y) * w + left..][..od.w];
                for (x, &v) in src.iter().enumerate() {
                    out[o + x * c + ch] = v;
                }
            }
        }
    }
}

/// Per-channel normalisation of 8-bit frames, `(x / 255 − mean) / std` (LeRobot's MEAN_STD
/// for VISUAL features, with statistics of images in [0, 1]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageNorm {
    /// Per-channel mean of x / 255.
    pub mean: Vec<f32>,
    /// Per-channel standard deviation of x / 255.
    pub std: Vec<f32>,
}

impl ImageNorm {
    /// Per-channel statistics of (N, H, W, C) 8-bit frames scaled to [0, 1] (C = 3 here);
    /// a standard deviation below 1e-6 is raised to it.
    pub fn fit_hwc_u8(frames: &[u8], channels: usize) -> Result<Self, VisionError> {
        if channels == 0 || frames.is_empty() || !frames.len().is_multiple_of(channels) {
            return Err(VisionError::Input {
                what: "frames",
                msg: format!(
                    "{} bytes do not hold whole {channels}-channel pixels",
                    frames.len()
                ),
            });
        }
        let mut sum = vec![0.0f64; channels];
        let mut sq = vec![0.0f64; channels];
        for px in frames.chunks_exact(channels) {
            for (c, &v) in px.iter().enumerate() {
                let x = v as f64 / 255.0;
                sum[c] += x;
                sq[c] += x * x;
            }
        }
        let n = (frames.len() / channels) as f64;
        let mean: Vec<f32> = sum.iter().map(|s| (s / n) as f32).collect();
        let std = sum
            .iter()
            .zip(&sq)
            .map(|(s, q)| ((q / n - (s / n).powi(2)).max(0.0).sqrt() as f32).max(1e-6))
            .collect();
        Ok(Self { mean, std })
    }

    /// Normalise (…, C, H, W) frames with values in [0, 1] in place.
    pub fn normalize_chw(&self, images: &mut [f32], h: usize, w: usize) {
        let c = self.mean.len();
        for (i, plane) in images.chunks_mut(h * w).enumerate() {
            let (m, s) = (self.mean[i % c], self.std[i % c]);
            plane.iter_mut().for_each(|v| *v = (*v - m) / s);
        }
    }

    /// Normalise one (H, W, C) 8-bit frame into (C, H, W) floats appended to `out`.
    pub fn hwc_u8_to_chw(
        &self,
        frame: &[u8],
        h: usize,
        w: usize,
        out: &mut Vec<f32>,
    ) -> Result<(), VisionError> {
        let c = self.mean.len();
        if self.std.len() != c || frame.len() != h * w * c {
            return Err(VisionError::Input {
                what: "frame",
                msg: format!(
                    "{} bytes for {h}x{w} with {c} channels (mean {} / std {} values)",
                    frame.len(),
                    self.mean.len(),
                    self.std.len()
                ),
            });
        }
        if let Some(s) = self.std.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(VisionError::Input {
                what: "std",
                msg: format!("standard deviation {s} is not positive"),
            });
        }
        for ch in 0..c {
            let (m, s) = (self.mean[ch], self.std[ch]);
            out.extend((0..h * w).map(|i| (frame[i * c + ch] as f32 / 255.0 - m) / s));
        }
        Ok(())
    }
}
