//! Training an image policy: the frames of each window's observation steps, normalised
//! (mean/std of the demonstrations' frames), randomly cropped (seeded per step) and encoded by
//! the [`RgbEncoder`]; the condition is [state, feature] per step; the U-Net's backward pass
//! gives ∂L/∂cond, whose feature part runs back through the encoder. The encoder's parameters
//! follow the U-Net's in the trainer's flat list, so AdamW, the EMA and checkpoints cover them.

use super::trainer::{Batch, Trainer};
use crate::error::{PolicyError, Result};
use crate::fast::FastUnet;
use crate::image::ImageObs;
use crate::vision::{CropAt, EncoderConfig, RgbEncoder, centre_crop, random_crops};
use ipso_data::windows::WindowDataset;
use rand_chacha::ChaCha8Rng;

/// The image side of a training run.
pub(super) struct ImageTrain<'a> {
    /// Encoder sizes and frame normalisation (as the saved policy records them).
    pub(super) obs: ImageObs,
    /// (N, H, W, C) 8-bit frames, one per step of the episode buffer.
    pub(super) frames: &'a [u8],
    /// Tensors of the U-Net at the front of the flat parameter list.
    pub(super) n_unet: usize,
}

impl ImageTrain<'_> {
    /// Shapes of the encoder's trained tensors (all but the `pos_grid` buffer), in order.
    pub(super) fn shapes(&self) -> Vec<Vec<usize>> {
        let mut specs = self.obs.encoder.param_specs();
        specs.pop();
        specs.into_iter().map(|(_, s)| s).collect()
    }

    /// The encoder built from its trained tensors `values` (the buffer added).
    pub(super) fn encoder(&self, values: &[Vec<f32>]) -> Result<RgbEncoder> {
        let cfg = &self.obs.encoder;
        let mut all = values.to_vec();
        let (h, w) = cfg.final_map();
        all.push(crate::vision::ops::pos_grid(h, w));
        Ok(RgbEncoder::from_values(cfg, all)?)
    }

    /// Normalised (B · To, C, H, W) frames of the windows `picks`.
    fn frames_of(&self, ds: &WindowDataset<'_>, picks: &[usize]) -> Result<Vec<f32>> {
        let e = &self.obs.encoder;
        let per = self.obs.frame_len();
        let mut out = Vec::new();
        for &i in picks {
            for g in ds.obs_indices(i) {
                let frame = &self.frames[g * per..(g + 1) * per];
                self.obs
                    .norm
                    .hwc_u8_to_chw(frame, e.image_h, e.image_w, &mut out)?;
            }
        }
        Ok(out)
    }

    fn shape(&self, frames: usize) -> [usize; 4] {
        let e = &self.obs.encoder;
        [frames, e.channels, e.image_h, e.image_w]
    }

    fn layout(&self, obs_steps: usize, state_dim: usize) -> crate::vision::CondLayout {
        crate::vision::CondLayout {
            obs_steps,
            state_dim,
            feature_dim: self.obs.encoder.feature_dim(),
        }
    }
}

/// The encoder's sizes for frames (H, W, C) and the training config's encoder settings.
pub(super) fn encoder_config(net: &super::ImageNetConfig, hwc: [usize; 3]) -> EncoderConfig {
    EncoderConfig {
        channels: hwc[2],
        image_h: hwc[0],
        image_w: hwc[1],
        crop_h: net.crop,
        crop_w: net.crop,
        widths: net.widths,
        keypoints: net.keypoints,
    }
}

impl Trainer<'_> {
    /// The image part, for an image run.
    fn image_part(&self) -> Result<&ImageTrain<'_>> {
        self.image
            .as_ref()
            .ok_or_else(|| PolicyError::Config("not an image policy run".into()))
    }

    /// One optimisation step of an image run; returns the batch loss. The batch's random
    /// draws are the keypoint run's, then one crop corner per frame.
    pub(super) fn image_train_step(
        &mut self,
        picks: &[usize],
        rng: &mut ChaCha8Rng,
    ) -> Result<f32> {
        let step = self.state.step;
        let batch = self.make_batch(&self.train, picks, self.cfg.obs_noise, rng);
        Self::check_batch(&batch)?;
        let img = self.image_part()?;
        let n = img.n_unet;
        let frames = img.frames_of(&self.train, picks)?;
        let nf = picks.len() * self.cfg.obs_steps;
        let crops = random_crops(&img.obs.encoder, nf, rng);
        let encoder = img.encoder(&self.params[n..])?;
        let (features, tape) = encoder.forward_train(&frames, img.shape(nf), &crops)?;
        let layout = img.layout(self.cfg.obs_steps, self.meta.obs_dim);
        let cond = layout.compose(&batch.cond, &features, picks.len())?;
        let net = FastUnet::from_param_values(&self.meta.unet, &self.params[..n])?;
        let (value, mut grads, dcond) =
            net.loss_grads_and_dcond(&batch.noisy, &batch.timesteps, &cond, &batch.noise)?;
        if !value.is_finite() {
            return Err(PolicyError::NonFinite(format!(
                "training loss at step {step} ({value})"
            )));
        }
        let (_, dfeatures) = layout.split(&dcond, picks.len())?;
        let mut enc_grads = encoder.backward(&tape, &dfeatures)?;
        grads.append(&mut enc_grads);
        let lr = self.cfg.optim.lr_at(step, self.cfg.steps);
        let decay = self.cfg.optim.ema_decay(step);
        let optim = self.cfg.optim.clone();
        self.state
            .step_all(&optim, lr, decay, &mut self.params, &grads);
        Ok(value)
    }

    /// Mean noise-prediction loss of parameters `params` (U-Net then encoder) on `b`, whose
    /// condition holds the normalised states only; frames centre-cropped.
    fn image_batch_loss(
        &self,
        params: &[Vec<f32>],
        ds: &WindowDataset<'_>,
        picks: &[usize],
        b: &Batch,
    ) -> Result<f32> {
        let img = self.image_part()?;
        let n = img.n_unet;
        let frames = img.frames_of(ds, picks)?;
        let nf = picks.len() * self.cfg.obs_steps;
        let crops: Vec<CropAt> = vec![centre_crop(&img.obs.encoder); nf];
        let encoder = img.encoder(&params[n..])?;
        let features = encoder.forward_crops(&frames, img.shape(nf), &crops)?;
        let layout = img.layout(self.cfg.obs_steps, self.meta.obs_dim);
        let cond = layout.compose(&b.cond, &features, picks.len())?;
        let net = FastUnet::from_param_values(&self.meta.unet, &params[..n])?;
        let full = Batch {
            noisy: b.noisy.clone(),
            noise: b.noise.clone(),
            timesteps: b.timesteps.clone(),
            cond,
        };
        Self::fast_loss(&net, &full)
    }

    /// Validation loss of the EMA weights for an image run.
    pub(super) fn image_val_loss(&self) -> Option<f32> {
        use rand::SeedableRng;
        let (ds, picks) = self.val.as_ref()?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed);
        let (mut total, mut count) = (0.0f64, 0usize);
        for chunk in picks.chunks(self.cfg.batch_size.max(1)) {
            let b = self.make_batch(ds, chunk, 0.0, &mut rng);
            let v = self.image_batch_loss(&self.state.ema, ds, chunk, &b).ok()?;
            total += v as f64 * chunk.len() as f64;
            count += chunk.len();
        }
        Some((total / count.max(1) as f64) as f32)
    }
}
