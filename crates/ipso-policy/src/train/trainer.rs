//! The training loop: seeded batches of noised windows, the noise-prediction MSE, AdamW,
//! EMA, validation loss, resumable checkpoints.
//!
//! Gradients come from the hand-written backward pass of [`FastUnet`] (`backend = "fast"`) or
//! from burn autodiff (`"burn"`); either way the raw parameters live in one flat list in burn's
//! visit order, which AdamW and the EMA update.
//!
//! Every random draw of step k comes from a generator seeded with (seed, k), so a run resumed
//! from a checkpoint at step k continues exactly as an uninterrupted run would.

use super::config::{BACKEND_FAST, TrainConfig};
use super::image::{ImageTrain, encoder_config};
use super::optimizer::OptimState;
use super::params::{param_values, set_params, update_params};
use crate::error::{PolicyError, Result, check_finite};
use crate::fast::FastUnet;
use crate::image::ImageObs;
use crate::policy::{DiffusionPolicy, PolicyMeta};
use crate::schedule::{NoiseSchedule, randn};
use crate::unet::{ConditionalUnet1d, reset_parameters};
use crate::vision::{ImageNorm, RgbEncoder};
use burn::tensor::{Device, Tensor, TensorData};
use ipso_data::episodes::Episodes;
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_data::windows::{WindowDataset, split_by_origin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// A batch ready for the network.
pub(super) struct Batch {
    pub(super) noisy: Vec<f32>,
    pub(super) noise: Vec<f32>,
    pub(super) timesteps: Vec<f32>,
    pub(super) cond: Vec<f32>,
}

/// A training run in progress.
pub struct Trainer<'a> {
    pub(super) cfg: TrainConfig,
    pub(super) meta: PolicyMeta,
    schedule: NoiseSchedule,
    pub(super) train: WindowDataset<'a>,
    pub(super) val: Option<(WindowDataset<'a>, Vec<usize>)>,
    /// The burn module: current weights with the burn backend, a shape template with the
    /// fast one.
    pub(super) model: ConditionalUnet1d,
    /// Current raw (non-EMA) parameters, burn visit order and layout.
    pub(super) params: Vec<Vec<f32>>,
    pub(super) state: OptimState,
    device: Device,
    /// The frames and encoder settings of an image run (its parameters follow the U-Net's).
    pub(super) image: Option<ImageTrain<'a>>,
}

impl<'a> Trainer<'a> {
    /// Set up a fresh run on `episodes`; `provenance` is stored in the saved policy.
    pub fn new(
        cfg: TrainConfig,
        episodes: &'a Episodes,
        provenance: serde_json::Value,
    ) -> Result<Self> {
        if cfg.image.is_some() {
            return Err(PolicyError::Config(
                "train.image is set: an image policy needs the frames (Trainer::new_image)".into(),
            ));
        }
        Self::build(cfg, episodes, None, provenance)
    }

    /// Set up a fresh image-policy run: `episodes` observe the state (PushT: the agent
    /// position), `frames` (N, H, W, C) 8-bit hold one frame per step of `episodes`, `hwc` =
    /// [H, W, C]; `cfg.image` sizes the encoder.
    pub fn new_image(
        cfg: TrainConfig,
        episodes: &'a Episodes,
        frames: &'a [u8],
        hwc: [usize; 3],
        provenance: serde_json::Value,
    ) -> Result<Self> {
        let Some(net) = &cfg.image else {
            return Err(PolicyError::Config("an image run needs train.image".into()));
        };
        if cfg.backend != BACKEND_FAST {
            return Err(PolicyError::Config(
                "an image run needs backend = \"fast\"".into(),
            ));
        }
        if frames.len() != episodes.len() * hwc.iter().product::<usize>() {
            return Err(PolicyError::Shape(format!(
                "{} frame bytes for {} steps of {hwc:?} frames",
                frames.len(),
                episodes.len()
            )));
        }
        let encoder = encoder_config(net, hwc);
        let norm = ImageNorm::fit_hwc_u8(frames, hwc[2])?;
        let obs = ImageObs { encoder, norm };
        obs.validate()?;
        Self::build(cfg, episodes, Some((obs, frames)), provenance)
    }

    fn build(
        cfg: TrainConfig,
        episodes: &'a Episodes,
        image: Option<(ImageObs, &'a [u8])>,
        provenance: serde_json::Value,
    ) -> Result<Self> {
        cfg.validate().map_err(PolicyError::Config)?;
        episodes.validate()?;
        let unet_cfg = cfg.unet(episodes.obs_dim, episodes.action_dim);
        unet_cfg.validate().map_err(PolicyError::Config)?;
        let schedule = NoiseSchedule::new(cfg.schedule.clone()).map_err(PolicyError::Config)?;
        let spec = cfg.window_spec();
        let (train_ids, val_ids) = split_by_origin(episodes, cfg.val_fraction, cfg.seed);
        let train = WindowDataset::new(episodes, &train_ids, spec)?;
        let val = if val_ids.is_empty() {
            None
        } else {
            let ds = WindowDataset::new(episodes, &val_ids, spec)?;
            let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0005_eed0_f7a1);
            let n = ds.len().min(cfg.val_windows.max(1));
            let picks = (0..n).map(|_| rng.random_range(0..ds.len())).collect();
            Some((ds, picks))
        };
        let obs_normalizer = MinMaxNormalizer::fit(&episodes.obs, episodes.obs_dim)
            .map_err(|e| PolicyError::Config(format!("observations: {e}")))?;
        let action_normalizer = MinMaxNormalizer::fit(&episodes.actions, episodes.action_dim)
            .map_err(|e| PolicyError::Config(format!("actions: {e}")))?;
        let meta = PolicyMeta {
            unet: unet_cfg.clone(),
            schedule: cfg.schedule.clone(),
            obs_dim: episodes.obs_dim,
            obs_steps: cfg.obs_steps,
            action_steps: cfg.action_steps,
            obs_normalizer,
            obs_features: cfg.obs_features,
            action_normalizer,
            train_step: 0,
            provenance,
        };
        meta.validate_with(image.as_ref().map(|i| &i.0))?;
        let device = Device::flex().autodiff();
        let mut model = reset_parameters(ConditionalUnet1d::new(&unet_cfg, &device), cfg.seed);
        let mut warm_encoder = None;
        if let Some(dir) = &cfg.init_from {
            let want = image.as_ref().filter(|_| cfg.init_encoder).map(|i| &i.0);
            let warm = super::warm_start::warm_start(Path::new(dir), &meta, want)?;
            model = set_params(model, &warm.unet);
            warm_encoder = warm.encoder;
        }
        let mut params = param_values(&model);
        let n_unet = params.len();
        let image = match image {
            None => None,
            Some((mut obs, frames)) => {
                if let Some((saved, values)) = warm_encoder {
                    obs.norm = saved.norm;
                    params.extend(values);
                } else {
                    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x0e4c_0de5);
                    let enc = RgbEncoder::random(&obs.encoder, &mut rng)?;
                    params.extend_from_slice(enc.trained_values());
                }
                Some(ImageTrain {
                    obs,
                    frames,
                    n_unet,
                })
            }
        };
        let state = OptimState::new(&params);
        Ok(Self {
            cfg,
            meta,
            schedule,
            train,
            val,
            model,
            params,
            state,
            device,
            image,
        })
    }

    /// Completed optimisation steps.
    pub fn step(&self) -> usize {
        self.state.step
    }

    /// The run's settings.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }

    /// Number of training windows.
    pub fn num_train_windows(&self) -> usize {
        self.train.len()
    }

    /// Current raw (non-EMA) parameters in visit order.
    pub fn raw_params(&self) -> Vec<Vec<f32>> {
        self.params.clone()
    }

    fn fast_backend(&self) -> bool {
        self.cfg.backend == BACKEND_FAST
    }

    /// A batch of the windows `picks`; `obs_noise` > 0 jitters the observations (drawn last,
    /// so a run without it draws exactly what it always did).
    pub(super) fn make_batch(
        &self,
        ds: &WindowDataset<'_>,
        picks: &[usize],
        obs_noise: f64,
        rng: &mut ChaCha8Rng,
    ) -> Batch {
        let (mut cond, mut actions) = (Vec::new(), Vec::new());
        for &i in picks {
            ds.push_window(i, &mut cond, &mut actions);
        }
        let noise = randn(rng, actions.len());
        let t: Vec<usize> = picks
            .iter()
            .map(|_| rng.random_range(0..self.schedule.num_train_steps()))
            .collect();
        if obs_noise > 0.0 {
            let jitter = randn(rng, cond.len());
            for (c, n) in cond.iter_mut().zip(jitter) {
                *c += (obs_noise * n as f64) as f32;
            }
        }
        self.meta
            .obs_normalizer
            .tiled(self.cfg.obs_steps)
            .normalize(&mut cond);
        let cond = self.meta.obs_features.encode(&cond, self.meta.obs_dim);
        self.meta.action_normalizer.normalize(&mut actions);
        let noisy = self.schedule.add_noise(&actions, &noise, &t);
        Batch {
            noisy,
            noise,
            timesteps: t.iter().map(|&v| v as f32).collect(),
            cond,
        }
    }

    pub(super) fn check_batch(b: &Batch) -> Result<()> {
        for (what, v) in [
            ("training batch (actions)", &b.noisy),
            ("training batch (observations)", &b.cond),
        ] {
            check_finite(what, v)?;
        }
        Ok(())
    }

    fn loss(&self, model: &ConditionalUnet1d, b: &Batch) -> Result<Tensor<1>> {
        Self::check_batch(b)?;
        let n = b.timesteps.len();
        let (h, a) = (self.meta.unet.horizon, self.meta.unet.action_dim);
        let x = Tensor::<3>::from_data(TensorData::new(b.noisy.clone(), [n, h, a]), &self.device);
        let eps = Tensor::<3>::from_data(TensorData::new(b.noise.clone(), [n, h, a]), &self.device);
        let c = Tensor::<2>::from_data(
            TensorData::new(b.cond.clone(), [n, self.meta.unet.cond_dim]),
            &self.device,
        );
        let diff = model.forward(x, &b.timesteps, c) - eps;
        Ok((diff.clone() * diff).mean())
    }

    /// Mean squared noise-prediction error of `net` on `b` (the fast forward pass).
    pub(super) fn fast_loss(net: &FastUnet, b: &Batch) -> Result<f32> {
        Self::check_batch(b)?;
        let pred = net.forward(&b.noisy, &b.timesteps, &b.cond)?;
        let sum: f64 = pred
            .iter()
            .zip(&b.noise)
            .map(|(&p, &e)| ((p - e) as f64).powi(2))
            .sum();
        Ok((sum / pred.len().max(1) as f64) as f32)
    }

    /// One optimisation step; returns the batch loss.
    pub fn train_step(&mut self) -> Result<f32> {
        let step = self.state.step;
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed);
        rng.set_stream(step as u64 + 1);
        let picks: Vec<usize> = (0..self.cfg.batch_size)
            .map(|_| rng.random_range(0..self.train.len()))
            .collect();
        if self.image.is_some() {
            return self.image_train_step(&picks, &mut rng);
        }
        let batch = self.make_batch(&self.train, &picks, self.cfg.obs_noise, &mut rng);
        let lr = self.cfg.optim.lr_at(step, self.cfg.steps);
        let decay = self.cfg.optim.ema_decay(step);
        let optim = self.cfg.optim.clone();
        let non_finite =
            |value: f32| PolicyError::NonFinite(format!("training loss at step {step} ({value})"));
        if self.fast_backend() {
            Self::check_batch(&batch)?;
            let net = FastUnet::from_param_values(&self.meta.unet, &self.params)?;
            let (value, grads) =
                net.loss_and_grads(&batch.noisy, &batch.timesteps, &batch.cond, &batch.noise)?;
            if !value.is_finite() {
                return Err(non_finite(value));
            }
            self.state
                .step_all(&optim, lr, decay, &mut self.params, &grads);
            return Ok(value);
        }
        let loss = self.loss(&self.model, &batch)?;
        let value: f32 = loss.to_data().try_to_vec::<f32>().expect("f32 loss")[0];
        if !value.is_finite() {
            return Err(non_finite(value));
        }
        let grads = loss.backward();
        let (state, params) = (&mut self.state, &mut self.params);
        self.model = update_params(self.model.clone(), &grads, |i, p, g| {
            state.adamw(&optim, i, lr, p, g);
            state.ema_update(i, decay, p);
            params[i].copy_from_slice(p);
        });
        self.state.step += 1;
        Ok(value)
    }

    /// Mean noise-prediction loss of the EMA weights on the fixed validation windows.
    pub fn val_loss(&self) -> Option<f32> {
        if self.image.is_some() {
            return self.image_val_loss();
        }
        let (ds, picks) = self.val.as_ref()?;
        let fast = self.fast_backend();
        let net = match fast {
            true => Some(FastUnet::from_param_values(&self.meta.unet, &self.state.ema).ok()?),
            false => None,
        };
        let model = (!fast).then(|| set_params(self.model.clone(), &self.state.ema));
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed);
        let (mut total, mut count) = (0.0f64, 0usize);
        for chunk in picks.chunks(self.cfg.batch_size.max(1)) {
            let b = self.make_batch(ds, chunk, 0.0, &mut rng);
            let v = match (&net, &model) {
                (Some(net), _) => Self::fast_loss(net, &b).ok()? as f64,
                (None, Some(model)) => {
                    let l = self.loss(model, &b).ok()?;
                    l.to_data().try_to_vec::<f32>().ok()?[0] as f64
                }
                (None, None) => return None,
            };
            total += v * chunk.len() as f64;
            count += chunk.len();
        }
        Some((total / count.max(1) as f64) as f32)
    }

    /// The policy with the EMA weights, on the inference device.
    pub fn ema_policy(&self) -> Result<DiffusionPolicy> {
        let device = Device::flex();
        let n = self
            .image
            .as_ref()
            .map_or(self.state.ema.len(), |i| i.n_unet);
        let unet = set_params(
            ConditionalUnet1d::new(&self.meta.unet, &device),
            &self.state.ema[..n],
        );
        let mut meta = self.meta.clone();
        meta.train_step = self.state.step;
        match &self.image {
            None => DiffusionPolicy::new(meta, unet, device),
            Some(img) => {
                let enc = img.encoder(&self.state.ema[n..])?;
                DiffusionPolicy::new_image(meta, unet, img.obs.clone(), enc, device)
            }
        }
    }
}
