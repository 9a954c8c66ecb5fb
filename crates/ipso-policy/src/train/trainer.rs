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
use super::optimizer::OptimState;
use super::params::{param_shapes, param_values, set_params, update_params};
use crate::error::{PolicyError, Result, check_finite, io_err};
use crate::fast::FastUnet;
use crate::policy::{DiffusionPolicy, PolicyMeta, save_policy_dir};
use crate::schedule::{NoiseSchedule, randn};
use crate::tensors::{ShapedData, read_tensor_file, write_tensor_file};
use crate::unet::{ConditionalUnet1d, NamedTensor, reset_parameters};
use burn::tensor::{Device, Tensor, TensorData};
use ipso_data::episodes::Episodes;
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_data::windows::{WindowDataset, split_by_origin};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Name of the optimiser-state file in a checkpoint directory.
const STATE_FILE: &str = "train_state.safetensors";
/// Name of the trainer description in a checkpoint directory.
const TRAINER_FILE: &str = "trainer.json";

/// What `trainer.json` records.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TrainerRecord {
    step: usize,
    config: TrainConfig,
}

/// A batch ready for the network.
struct Batch {
    noisy: Vec<f32>,
    noise: Vec<f32>,
    timesteps: Vec<f32>,
    cond: Vec<f32>,
}

/// A training run in progress.
pub struct Trainer<'a> {
    cfg: TrainConfig,
    meta: PolicyMeta,
    schedule: NoiseSchedule,
    train: WindowDataset<'a>,
    val: Option<(WindowDataset<'a>, Vec<usize>)>,
    /// The burn module: current weights with the burn backend, a shape template with the
    /// fast one.
    model: ConditionalUnet1d,
    /// Current raw (non-EMA) parameters, burn visit order and layout.
    params: Vec<Vec<f32>>,
    state: OptimState,
    device: Device,
}

impl<'a> Trainer<'a> {
    /// Set up a fresh run on `episodes`; `provenance` is stored in the saved policy.
    pub fn new(
        cfg: TrainConfig,
        episodes: &'a Episodes,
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
        meta.validate()?;
        let device = Device::flex().autodiff();
        let mut model = reset_parameters(ConditionalUnet1d::new(&unet_cfg, &device), cfg.seed);
        if let Some(dir) = &cfg.init_from {
            let values = super::warm_start::warm_start_params(Path::new(dir), &meta)?;
            model = set_params(model, &values);
        }
        let params = param_values(&model);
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
    fn make_batch(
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

    fn check_batch(b: &Batch) -> Result<()> {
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
    fn fast_loss(net: &FastUnet, b: &Batch) -> Result<f32> {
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
        let unet = set_params(
            ConditionalUnet1d::new(&self.meta.unet, &device),
            &self.state.ema,
        );
        let mut meta = self.meta.clone();
        meta.train_step = self.state.step;
        DiffusionPolicy::new(meta, unet, device)
    }

    /// Write a resumable checkpoint (EMA policy + raw weights + optimiser state) to `dir`,
    /// replacing any previous one atomically.
    pub fn save_checkpoint(&self, dir: &Path) -> Result<()> {
        let tmp = dir.with_extension("tmp");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io_err(&tmp))?;
        }
        let policy = self.ema_policy()?;
        save_policy_dir(&tmp, &policy.meta, &policy.unet)?;
        let shapes = param_shapes(&self.model);
        let raw = &self.params;
        let mut tensors = Vec::new();
        for (kind, values) in [
            ("param", raw),
            ("m", &self.state.m),
            ("v", &self.state.v),
            ("ema", &self.state.ema),
        ] {
            for (i, v) in values.iter().enumerate() {
                tensors.push(NamedTensor {
                    name: format!("{kind}.{i:04}"),
                    shape: shapes[i].clone(),
                    data: v.clone(),
                });
            }
        }
        write_tensor_file(&tmp.join(STATE_FILE), &tensors, None)?;
        let record = TrainerRecord {
            step: self.state.step,
            config: self.cfg.clone(),
        };
        let path = tmp.join(TRAINER_FILE);
        crate::error::write_file(
            &path,
            serde_json::to_string_pretty(&record).expect("serialises"),
        )?;
        // The old checkpoint is moved aside, not deleted, until the new one is in place: a
        // kill in between leaves one whole checkpoint ([`super::run::run_training`] restores
        // an aside one).
        let aside = super::run::aside_dir(dir);
        if dir.exists() {
            if aside.exists() {
                std::fs::remove_dir_all(&aside).map_err(io_err(&aside))?;
            }
            std::fs::rename(dir, &aside).map_err(io_err(dir))?;
        }
        std::fs::rename(&tmp, dir).map_err(io_err(dir))?;
        if aside.exists() {
            std::fs::remove_dir_all(&aside).map_err(io_err(&aside))?;
        }
        Ok(())
    }

    /// Restore weights, optimiser state and step from a checkpoint written by
    /// [`Self::save_checkpoint`] with the same config.
    pub fn load_checkpoint(&mut self, dir: &Path) -> Result<()> {
        let path = dir.join(TRAINER_FILE);
        let text = std::fs::read_to_string(&path).map_err(io_err(&path))?;
        let record: TrainerRecord =
            serde_json::from_str(&text).map_err(|e| PolicyError::Parse {
                path: path.clone(),
                msg: e.to_string(),
            })?;
        if !self.cfg.resumes(&record.config) {
            return Err(PolicyError::Config(format!(
                "{}: the checkpoint was written with another training config; resume needs the same one",
                path.display()
            )));
        }
        let tensors = read_tensor_file(&dir.join(STATE_FILE))?;
        let shapes = param_shapes(&self.model);
        let take = |kind: &str| -> Result<Vec<Vec<f32>>> {
            shapes
                .iter()
                .enumerate()
                .map(|(i, s)| {
                    let name = format!("{kind}.{i:04}");
                    let (shape, data): &ShapedData = tensors
                        .get(&name)
                        .ok_or_else(|| PolicyError::MissingTensor(name.clone()))?;
                    if shape != s {
                        return Err(PolicyError::ShapeMismatch {
                            name,
                            expected: s.clone(),
                            found: shape.clone(),
                        });
                    }
                    Ok(data.clone())
                })
                .collect()
        };
        let raw = take("param")?;
        self.state = OptimState {
            m: take("m")?,
            v: take("v")?,
            ema: take("ema")?,
            step: record.step,
        };
        self.model = set_params(self.model.clone(), &raw);
        self.params = raw;
        Ok(())
    }
}
