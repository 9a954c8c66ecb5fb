//! Training the keypoint model: data assembly (demonstrations minus the hold-out, plus
//! simulated pushes), standardiser fitting, seeded minibatch Adam with a cosine learning
//! rate, and per-epoch progress on stderr.

use super::OBS_DIM;
use super::adam::Adam;
use super::data::{
    SimDataConfig, Transitions, demo_transitions, holdout_split, recorded_transitions,
    sim_transitions,
};
use super::features::{FeatureKind, Standardizer, encode_input, encode_target};
use super::mlp::Mlp;
use super::model::{FORMAT, LearnedDynamics, ModelConfig};
use ipso_data::pusht::PushTDataset;
use ipso_envs::pusht::PushTParams;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Training settings (the `[train]` table of a dynamics config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsTrainConfig {
    /// Seed of the initialisation, the shuffles and the input noise.
    pub seed: u64,
    /// Input encoding.
    pub features: FeatureKind,
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Passes over the training transitions.
    pub epochs: usize,
    /// Transitions per Adam step.
    pub batch_size: usize,
    /// Initial learning rate.
    pub lr: f64,
    /// Final learning rate (cosine decay).
    pub lr_final: f64,
    /// Std of Gaussian noise (px) added to the input observations (targets follow), for
    /// robustness of autoregressive rollouts; 0 = none.
    #[serde(default)]
    pub input_noise_px: f64,
    /// Saved into the model: snap predicted keypoints onto a rigid T during rollouts.
    #[serde(default)]
    pub project_rigid: bool,
    /// Saved into the model: roll the agent out with the PD law instead of the network.
    #[serde(default)]
    pub exact_agent: bool,
    /// How many times the training demonstrations are repeated in the data.
    #[serde(default = "one")]
    pub demo_repeat: usize,
    /// Held-out fraction of demonstration episodes.
    #[serde(default = "two_percent")]
    pub holdout_fraction: f64,
    /// Minimum held-out episodes.
    #[serde(default = "four")]
    pub holdout_min: usize,
    /// Seed of the hold-out split.
    #[serde(default)]
    pub holdout_seed: u64,
    /// Simulated pushes.
    pub sim: SimDataConfig,
    /// Episodes files (`ipso eval pusht --episodes FILE`: a method's own trials) whose
    /// transitions join the data, so the model also learns the states a planner visits. Not
    /// written when empty.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub recorded: Vec<std::path::PathBuf>,
    /// How many times the recorded transitions are repeated. Not written when 1.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub recorded_repeat: usize,
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

fn one() -> usize {
    1
}
fn two_percent() -> f64 {
    0.02
}
fn four() -> usize {
    4
}

impl DynamicsTrainConfig {
    /// Check the settings, naming the first bad one.
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            (self.epochs > 0, "epochs must be positive"),
            (self.batch_size > 0, "batch_size must be positive"),
            (self.recorded_repeat > 0, "recorded_repeat must be positive"),
            (self.lr.is_finite() && self.lr > 0.0, "lr must be positive"),
            (
                self.lr_final.is_finite() && self.lr_final >= 0.0,
                "lr_final must be >= 0",
            ),
            (
                !self.hidden.is_empty() && !self.hidden.contains(&0),
                "hidden widths must be positive",
            ),
            (
                self.input_noise_px.is_finite() && self.input_noise_px >= 0.0,
                "input_noise_px must be >= 0",
            ),
            (
                (0.0..1.0).contains(&self.holdout_fraction),
                "holdout_fraction must be in [0, 1)",
            ),
            (
                self.sim.min_speed > 0.0 && self.sim.max_speed > self.sim.min_speed,
                "sim speeds need 0 < min_speed < max_speed",
            ),
        ];
        match checks.iter().find(|c| !c.0) {
            Some((_, msg)) => Err(msg.to_string()),
            None => Ok(()),
        }
    }
}

/// What a training run did.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TrainReport {
    /// Demonstration transitions used (after repetition).
    pub demo_transitions: usize,
    /// Simulated transitions used.
    pub sim_transitions: usize,
    /// Held-out demonstration episodes.
    pub held_out_episodes: Vec<usize>,
    /// Adam steps.
    pub steps: usize,
    /// Wall time of data generation, s.
    pub data_seconds: f64,
    /// Wall time of the optimisation, s.
    pub train_seconds: f64,
    /// Mean standardised training loss of the last epoch.
    pub final_train_loss: f64,
    /// Standardised loss on the held-out transitions.
    pub val_loss: f64,
    /// Mean 1-step block keypoint error on the held-out transitions, px.
    pub val_one_step_px: f64,
}

/// Encoded (noisy) inputs and targets of the transitions `idx`.
fn batch(
    tr: &Transitions,
    idx: &[usize],
    kind: FeatureKind,
    noise: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<f32>, Vec<f32>) {
    let dim = kind.input_dim();
    let mut x = vec![0f32; idx.len() * dim];
    let mut y = vec![0f32; idx.len() * OBS_DIM];
    let mut prev = [0f64; OBS_DIM];
    let mut cur = [0f64; OBS_DIM];
    for (j, &i) in idx.iter().enumerate() {
        let o = i * OBS_DIM;
        for d in 0..OBS_DIM {
            prev[d] = tr.prev[o + d] as f64;
            cur[d] = tr.cur[o + d] as f64;
        }
        if noise > 0.0 {
            for d in 0..OBS_DIM {
                prev[d] += noise * rng.sample::<f64, _>(StandardNormal);
                cur[d] += noise * rng.sample::<f64, _>(StandardNormal);
            }
        }
        let a = [tr.action[2 * i] as f64, tr.action[2 * i + 1] as f64];
        encode_input(kind, &prev, &cur, a, &mut x[j * dim..(j + 1) * dim]);
        let mut delta = [0f64; OBS_DIM];
        for d in 0..OBS_DIM {
            delta[d] = tr.next[o + d] as f64 - cur[d];
        }
        // Rotation preserves lengths, so pixel errors in the model frame are world errors.
        encode_target(kind, &cur, &mut delta);
        for d in 0..OBS_DIM {
            y[j * OBS_DIM + d] = delta[d] as f32;
        }
    }
    (x, y)
}

/// Standardised loss and mean 1-step block keypoint error (px) of `model` on `tr`.
pub fn evaluate_one_step(model: &LearnedDynamics, tr: &Transitions) -> (f64, f64) {
    let all: Vec<usize> = (0..tr.len()).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let (mut loss, mut px, mut n) = (0.0, 0.0, 0usize);
    for idx in all.chunks(4096) {
        let (mut x, mut y) = batch(tr, idx, model.config.features, 0.0, &mut rng);
        model.input_norm.apply(&mut x);
        let raw_y = y.clone();
        model.output_norm.apply(&mut y);
        let (l, _) = model.mlp.loss_and_grad(&x, &y);
        loss += l * idx.len() as f64;
        let mut pred = model.mlp.forward(&x);
        model.output_norm.invert(&mut pred);
        for (p, t) in pred.chunks_exact(OBS_DIM).zip(raw_y.chunks_exact(OBS_DIM)) {
            let e: f64 = (0..9)
                .map(|k| {
                    ((p[2 * k] - t[2 * k]).powi(2) + (p[2 * k + 1] - t[2 * k + 1]).powi(2)).sqrt()
                        as f64
                })
                .sum();
            px += e / 9.0;
        }
        n += idx.len();
    }
    (loss / n.max(1) as f64, px / n.max(1) as f64)
}

/// Train a model on the dataset's training episodes plus simulated pushes.
pub fn train(
    cfg: &DynamicsTrainConfig,
    ds: &PushTDataset,
    params: &PushTParams,
    provenance: serde_json::Value,
) -> Result<(LearnedDynamics, TrainReport), String> {
    cfg.validate()?;
    let t0 = Instant::now();
    let (train_eps, held) = holdout_split(
        ds.num_episodes(),
        cfg.holdout_fraction,
        cfg.holdout_min,
        cfg.holdout_seed,
    );
    let demos = demo_transitions(ds, &train_eps);
    let val = demo_transitions(ds, &held);
    let sim = sim_transitions(&cfg.sim, params);
    let mut data = Transitions::default();
    data.extend_repeated(&demos, cfg.demo_repeat);
    let demo_n = data.len();
    data.extend(&sim);
    let mut recorded_n = 0;
    for path in &cfg.recorded {
        let rec = recorded_transitions(path)?;
        data.extend_repeated(&rec, cfg.recorded_repeat);
        recorded_n += rec.len() * cfg.recorded_repeat;
    }
    if data.is_empty() {
        return Err(
            "no training transitions (no demonstrations, simulated or recorded episodes)".into(),
        );
    }
    let data_seconds = t0.elapsed().as_secs_f64();
    eprintln!(
        "data: {} demo transitions ({} episodes x{}), {} simulated, {} recorded, {} held-out episodes {:?} ({} transitions), {:.1}s",
        demo_n,
        train_eps.len(),
        cfg.demo_repeat,
        sim.len(),
        recorded_n,
        held.len(),
        held,
        val.len(),
        data_seconds
    );

    let all: Vec<usize> = (0..data.len()).collect();
    let mut rng0 = ChaCha8Rng::seed_from_u64(0);
    let (x_all, y_all) = batch(&data, &all, cfg.features, 0.0, &mut rng0);
    let input_norm = Standardizer::fit(&x_all, cfg.features.input_dim(), 1e-3);
    let output_norm = Standardizer::fit(&y_all, OBS_DIM, 1e-3);
    drop((x_all, y_all));

    let mut sizes = vec![cfg.features.input_dim()];
    sizes.extend(&cfg.hidden);
    sizes.push(OBS_DIM);
    let mut model = LearnedDynamics {
        config: ModelConfig {
            format: FORMAT.into(),
            features: cfg.features,
            sizes: sizes.clone(),
            holdout_seed: cfg.holdout_seed,
            holdout_fraction: cfg.holdout_fraction,
            holdout_min: cfg.holdout_min,
            project_rigid: cfg.project_rigid,
            exact_agent: cfg.exact_agent,
            provenance,
        },
        input_norm,
        output_norm,
        mlp: Mlp::new(&sizes, cfg.seed),
    };
    let mut adam = Adam::new(&model.mlp);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5EED);
    let per_epoch = data.len().div_ceil(cfg.batch_size);
    let total = per_epoch * cfg.epochs;
    eprintln!(
        "model: {:?} ({} parameters, {:?} features); {} epochs x {} steps of {}",
        sizes,
        model.mlp.num_params(),
        cfg.features,
        cfg.epochs,
        per_epoch,
        cfg.batch_size
    );
    let t1 = Instant::now();
    let mut step = 0usize;
    let mut last_loss = f64::NAN;
    let mut order = all;
    // A bar over the optimisation steps on a terminal; the per-epoch lines print above it.
    let bar = if std::io::IsTerminal::is_terminal(&std::io::stderr()) {
        let b = indicatif::ProgressBar::new(total as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} steps, ETA {eta}")
                .expect("a valid template"),
        );
        b
    } else {
        indicatif::ProgressBar::hidden()
    };
    for epoch in 0..cfg.epochs {
        order.shuffle(&mut rng);
        let mut sum = 0.0;
        for idx in order.chunks(cfg.batch_size) {
            let frac = step as f64 / total.max(1) as f64;
            let lr = cfg.lr_final
                + 0.5 * (cfg.lr - cfg.lr_final) * (1.0 + (std::f64::consts::PI * frac).cos());
            let (mut x, mut y) = batch(&data, idx, cfg.features, cfg.input_noise_px, &mut rng);
            model.input_norm.apply(&mut x);
            model.output_norm.apply(&mut y);
            let (l, g) = model.mlp.loss_and_grad(&x, &y);
            if !l.is_finite() {
                return Err(format!("training diverged at step {step} (loss {l})"));
            }
            adam.step(&mut model.mlp, &g, lr as f32);
            sum += l;
            step += 1;
            bar.inc(1);
        }
        last_loss = sum / per_epoch as f64;
        let (vl, vpx) = evaluate_one_step(&model, &val);
        bar.suspend(|| {
            eprintln!(
                "epoch {}/{}: train loss {:.5}, held-out loss {:.5}, held-out 1-step {:.3} px, {:.0}s",
                epoch + 1,
                cfg.epochs,
                last_loss,
                vl,
                vpx,
                t1.elapsed().as_secs_f64()
            )
        });
    }
    bar.finish_and_clear();
    if !model.mlp.is_finite() {
        return Err("training produced non-finite weights".into());
    }
    let (val_loss, val_px) = evaluate_one_step(&model, &val);
    let report = TrainReport {
        demo_transitions: demo_n,
        sim_transitions: sim.len(),
        held_out_episodes: held,
        steps: step,
        data_seconds,
        train_seconds: t1.elapsed().as_secs_f64(),
        final_train_loss: last_loss,
        val_loss,
        val_one_step_px: val_px,
    };
    Ok((model, report))
}
