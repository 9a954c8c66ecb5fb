//! [`RgbEncoder`]: the public face of the encoder — building it from parameter values, input
//! checks, the batch split into chunks over rayon threads, inference, and the recording
//! forward / backward pair used for training.

use rayon::prelude::*;

use super::crop::{CropAt, centre_crop, check_images, crop_into};
use super::grads::NetGrad;
use super::map::Dims;
use super::resnet::Net;
use super::tape::ChunkTape;
use super::{EncoderConfig, VisionError};
use crate::fast::grad_conv::GradScratch;
use crate::unet::NamedTensor;

/// Most frames one thread runs through the network at a time.
const MAX_CHUNK: usize = 64;

/// Border of the cropped input (the stem's padding).
const STEM_PAD: usize = 3;

/// LeRobot's `DiffusionRgbEncoder` (ResNet-18-shaped GroupNorm backbone, SpatialSoftmax,
/// Linear + ReLU) on the CPU: images (N, C, H, W), normalised, to features (N, 2K).
pub struct RgbEncoder {
    pub(crate) cfg: EncoderConfig,
    pub(crate) net: Net,
    /// Every tensor in `param_specs` order and torch layout, as built.
    pub(crate) values: Vec<Vec<f32>>,
}

/// What [`RgbEncoder::forward_train`] recorded for [`RgbEncoder::backward`].
pub struct EncoderTape {
    chunks: Vec<ChunkTape>,
    frames: usize,
}

impl EncoderTape {
    /// Frames recorded.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

impl RgbEncoder {
    /// The sizes this encoder was built for.
    pub fn config(&self) -> &EncoderConfig {
        &self.cfg
    }

    /// Every tensor's values in [`EncoderConfig::param_specs`] order and torch layout.
    pub fn values(&self) -> &[Vec<f32>] {
        &self.values
    }

    /// The trained tensors: [`Self::values`] without the trailing `pos_grid` buffer.
    pub fn trained_values(&self) -> &[Vec<f32>] {
        &self.values[..self.values.len() - 1]
    }

    /// Every tensor with its full name (`prefix` + spec name), e.g. for a LeRobot export with
    /// [`super::RGB_ENCODER_PREFIX`].
    pub fn named_tensors(&self, prefix: &str) -> Vec<NamedTensor> {
        self.cfg
            .param_specs()
            .into_iter()
            .zip(&self.values)
            .map(|((name, shape), data)| NamedTensor {
                name: format!("{prefix}{name}"),
                shape,
                data: data.clone(),
            })
            .collect()
    }

    /// Features (N, 2K) of the centre crops of `images` (N, C, H, W) with `shape` = [N, C, H, W]
    /// (LeRobot's eval mode).
    pub fn forward(&self, images: &[f32], shape: [usize; 4]) -> Result<Vec<f32>, VisionError> {
        let crops = vec![centre_crop(&self.cfg); shape[0]];
        self.forward_crops(images, shape, &crops)
    }

    /// Features (N, 2K) of `images` cropped at the corners `crops` (one per frame).
    pub fn forward_crops(
        &self,
        images: &[f32],
        shape: [usize; 4],
        crops: &[CropAt],
    ) -> Result<Vec<f32>, VisionError> {
        check_images(&self.cfg, images, shape, Some(crops))?;
        let n = shape[0];
        let f = self.cfg.feature_dim();
        let mut out = vec![0.0; n * f];
        let (size, split) = chunking(n);
        out.par_chunks_mut(size * f)
            .enumerate()
            .for_each(|(ci, o)| {
                let (x0, d0) = self.crop_chunk(images, ci * size, o.len() / f, crops);
                self.net.forward(&x0, d0, split, o);
            });
        Ok(out)
    }

    /// Features (N, 2K) as [`RgbEncoder::forward_crops`], recording what
    /// [`RgbEncoder::backward`] needs (training mode: crops usually from
    /// [`super::random_crops`]).
    pub fn forward_train(
        &self,
        images: &[f32],
        shape: [usize; 4],
        crops: &[CropAt],
    ) -> Result<(Vec<f32>, EncoderTape), VisionError> {
        check_images(&self.cfg, images, shape, Some(crops))?;
        let n = shape[0];
        let (size, split) = chunking(n);
        let starts: Vec<usize> = (0..n).step_by(size.max(1)).collect();
        let chunks: Vec<ChunkTape> = starts
            .par_iter()
            .map(|&lo| {
                let (x0, d0) = self.crop_chunk(images, lo, size.min(n - lo), crops);
                self.net.forward_tape(x0, d0, split)
            })
            .collect();
        let feat = chunks.iter().flat_map(|c| c.feat.iter().copied()).collect();
        Ok((feat, EncoderTape { chunks, frames: n }))
    }

    /// Every parameter's gradient (in `param_specs` order and torch layout, without the
    /// `pos_grid` buffer) of a loss whose gradient with respect to the recorded features is
    /// `dfeatures` (N, 2K).
    pub fn backward(
        &self,
        tape: &EncoderTape,
        dfeatures: &[f32],
    ) -> Result<Vec<Vec<f32>>, VisionError> {
        let f = self.cfg.feature_dim();
        if dfeatures.len() != tape.frames * f {
            return Err(VisionError::Input {
                what: "dfeatures",
                msg: format!(
                    "{} values for {} frames of {f} features",
                    dfeatures.len(),
                    tape.frames
                ),
            });
        }
        super::error::check_finite("dfeatures", dfeatures)?;
        self.net.prepare_backward();
        let split = tape.chunks.len() == 1 && rayon::current_num_threads() > 1;
        let mut offsets = Vec::with_capacity(tape.chunks.len());
        let mut lo = 0;
        for c in &tape.chunks {
            offsets.push(lo);
            lo += c.d0.n;
        }
        let parts: Vec<NetGrad> = tape
            .chunks
            .par_iter()
            .zip(&offsets)
            .map(|(c, &lo)| {
                let mut g = NetGrad::zeros(&self.net);
                let mut s = GradScratch::default();
                s.split = split;
                let df = &dfeatures[lo * f..(lo + c.d0.n) * f];
                self.net.backward_tape(c, df, &mut g, &mut s);
                g
            })
            .collect();
        let mut it = parts.into_iter();
        let mut total = it.next().unwrap_or_else(|| NetGrad::zeros(&self.net));
        for g in it {
            total.add(&g);
        }
        Ok(total.export(&self.net))
    }

    /// Frames `lo .. lo + n` cropped into a channels-last buffer with the stem's border.
    fn crop_chunk(
        &self,
        images: &[f32],
        lo: usize,
        n: usize,
        crops: &[CropAt],
    ) -> (Vec<f32>, Dims) {
        let c = &self.cfg;
        let d0 = Dims::new(n, c.crop_h, c.crop_w, c.channels, STEM_PAD);
        let mut x0 = d0.zeros();
        crop_into(c, images, lo, crops, &mut x0, d0);
        (x0, d0)
    }
}

/// Frames per chunk for a batch of `n`, and whether GEMMs split their columns (one chunk).
fn chunking(n: usize) -> (usize, bool) {
    let threads = rayon::current_num_threads().max(1);
    let size = n.div_ceil(threads).clamp(1, MAX_CHUNK);
    (size, n.div_ceil(size) == 1 && threads > 1)
}
