//! `ipso bench policy`: U-Net forward (burn reference path and fast path) at several batch
//! sizes, DDIM-10 sampling at B = 1, and one training step (forward, backward, AdamW + EMA) with
//! burn autodiff and with the fast hand-written backward pass, medians over repeated runs,
//! printed and written as JSON; with `--torch-python` (or `IPSO_TORCH_PYTHON`), the PyTorch
//! baseline (`bench/torch_unet.py`) for the same config in the same run, and the fast/torch
//! ratios; with `--encoder`, the image encoder's forward beside LeRobot's (`bench_encoder`).
//! Nothing is asserted on time.

use super::bench_torch::{
    TORCH_PYTHON_ENV, TorchNumbers, omp_wait_policy, resolve_python, run_torch,
};
use anyhow::{Context, Result};
use burn::tensor::{Device, Tensor, TensorData};
use clap::Args;
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::fast::FastUnet;
use ipso_policy::policy::PolicyMeta;
use ipso_policy::schedule::{ScheduleConfig, randn};
use ipso_policy::train::{OptimConfig, OptimState, param_values, update_params};
use ipso_policy::unet::{ConditionalUnet1d, reset_parameters};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `ipso bench policy`.
#[derive(Args)]
pub struct BenchPolicyArgs {
    /// U-Net shape (TOML with the fields of `UnetConfig`), e.g. configs/bench/unet_small.toml.
    #[arg(long)]
    pub config: PathBuf,
    /// Batch sizes of the forward benchmark.
    #[arg(long, value_delimiter = ',', default_value = "1,64,256,1024", value_parser = super::at_least_one)]
    pub batches: Vec<usize>,
    /// Timed repetitions per measurement (after one warm-up).
    #[arg(long, default_value_t = 7, value_parser = super::at_least_one)]
    pub repeats: usize,
    /// Batch of the training-step benchmark.
    #[arg(long, default_value_t = 256, value_parser = super::at_least_one)]
    pub train_batch: usize,
    /// Skip the burn reference forward (slow at large batches).
    #[arg(long)]
    pub skip_reference: bool,
    /// JSON output file.
    #[arg(long, default_value = "bench/results/policy.json")]
    pub out: PathBuf,
    /// Python with torch for the PyTorch baseline (default: $IPSO_TORCH_PYTHON; else skipped).
    #[arg(long)]
    pub torch_python: Option<PathBuf>,
    /// The PyTorch baseline script.
    #[arg(long, default_value = "bench/torch_unet.py")]
    pub torch_script: PathBuf,
    /// Also time the image encoder of these sizes (TOML with the fields of `EncoderConfig`),
    /// e.g. configs/bench/encoder_resnet18.toml, beside LeRobot's in PyTorch.
    #[arg(long)]
    pub encoder: Option<PathBuf>,
    /// Frames per encoder forward (with `--encoder`).
    #[arg(long, value_delimiter = ',', default_value = "1,128", value_parser = super::at_least_one)]
    pub encoder_batches: Vec<usize>,
    /// The PyTorch encoder baseline script.
    #[arg(long, default_value = "bench/torch_encoder.py")]
    pub torch_encoder_script: PathBuf,
}

/// Median ms of `repeats` timed calls of `f` after one warm-up call.
pub(super) fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..repeats)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn policy_for(cfg: &UnetConfig) -> Result<DiffusionPolicy> {
    let device = Device::flex();
    let unet = reset_parameters(ConditionalUnet1d::new(cfg, &device), 0);
    let unit = |d: usize| MinMaxNormalizer {
        min: vec![-1.0; d],
        max: vec![1.0; d],
    };
    let meta = PolicyMeta {
        unet: cfg.clone(),
        schedule: ScheduleConfig::default(),
        obs_dim: cfg.cond_dim,
        obs_steps: 1,
        action_steps: 1,
        obs_normalizer: unit(cfg.cond_dim),
        obs_features: Default::default(),
        action_normalizer: unit(cfg.action_dim),
        train_step: 0,
        provenance: json!("random weights for benchmarking"),
    };
    Ok(DiffusionPolicy::new(meta, unet, device)?)
}

fn train_step_ms(cfg: &UnetConfig, batch: usize, repeats: usize) -> f64 {
    let device = Device::flex().autodiff();
    let mut model = reset_parameters(ConditionalUnet1d::new(cfg, &device), 0);
    let mut state = OptimState::new(&param_values(&model));
    let optim = OptimConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let per = cfg.horizon * cfg.action_dim;
    let x = randn(&mut rng, batch * per);
    let eps = randn(&mut rng, batch * per);
    let c = randn(&mut rng, batch * cfg.cond_dim);
    let t: Vec<f32> = (0..batch).map(|i| (i % 100) as f32).collect();
    median_ms(repeats, || {
        let xt = Tensor::<3>::from_data(
            TensorData::new(x.clone(), [batch, cfg.horizon, cfg.action_dim]),
            &device,
        );
        let et = Tensor::<3>::from_data(
            TensorData::new(eps.clone(), [batch, cfg.horizon, cfg.action_dim]),
            &device,
        );
        let ct = Tensor::<2>::from_data(TensorData::new(c.clone(), [batch, cfg.cond_dim]), &device);
        let d = model.forward(xt, &t, ct) - et;
        let grads = (d.clone() * d).mean().backward();
        model = update_params(model.clone(), &grads, |i, p, g| {
            state.adamw(&optim, i, 1e-4, p, g);
            state.ema_update(i, 0.99, p);
        });
        state.step += 1;
    })
}

/// Median (total, of which repacking the weights) ms of one fast training step: FastUnet from
/// the current parameters, `loss_and_grads`, AdamW + EMA.
fn fast_train_step_ms(cfg: &UnetConfig, batch: usize, repeats: usize) -> Result<(f64, f64)> {
    let model = reset_parameters(ConditionalUnet1d::new(cfg, &Device::flex()), 0);
    let mut params = param_values(&model);
    let mut state = OptimState::new(&params);
    let optim = OptimConfig::default();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let per = cfg.horizon * cfg.action_dim;
    let x = randn(&mut rng, batch * per);
    let eps = randn(&mut rng, batch * per);
    let c = randn(&mut rng, batch * cfg.cond_dim);
    let t: Vec<f32> = (0..batch).map(|i| (i % 100) as f32).collect();
    let mut pack = Vec::new();
    let mut failed = None;
    let total = median_ms(repeats, || {
        let s = Instant::now();
        let net = match FastUnet::from_param_values(cfg, &params) {
            Ok(n) => n,
            Err(e) => return failed = Some(e),
        };
        pack.push(s.elapsed().as_secs_f64() * 1e3);
        let grads = match net.loss_and_grads(&x, &t, &c, &eps) {
            Ok((_, g)) => g,
            Err(e) => return failed = Some(e),
        };
        state.step_all(&optim, 1e-4, 0.99, &mut params, &grads);
    });
    if let Some(e) = failed {
        return Err(e.into());
    }
    pack.sort_by(f64::total_cmp);
    Ok((total, pack[pack.len() / 2]))
}

/// Print the side-by-side table of fast, burn and torch medians with fast/torch ratios.
fn summary(
    n: &TorchNumbers,
    params: usize,
    threads: usize,
    forward: &[serde_json::Value],
    train_batch: usize,
    fast_train: f64,
    burn_train: f64,
) {
    let same = if n.params == params {
        "same"
    } else {
        "DIFFERENT"
    };
    eprintln!(
        "torch {} ({}), {} threads, {} parameters vs ipso {params} ({same}), ipso {threads} threads",
        n.version, n.module, n.threads, n.params
    );
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |t| format!("{t:.2}"));
    eprintln!(
        "{:>14} {:>10} {:>10} {:>10} {:>10}",
        "ms", "fast", "burn", "torch", "fast/torch"
    );
    for row in forward {
        let b = row["batch"].as_u64().unwrap_or(0) as usize;
        let fast = row["fast_ms"].as_f64();
        let tt = n.forward_ms(b);
        let ratio = fast.zip(tt).map(|(f, t)| format!("{:.2}x", f / t));
        eprintln!(
            "{:>14} {:>10} {:>10} {:>10} {:>10}",
            format!("forward B={b}"),
            ms(fast),
            ms(row["burn_ms"].as_f64()),
            ms(tt),
            ratio.unwrap_or("-".into())
        );
    }
    let tt = n.train.filter(|(b, _)| *b == train_batch).map(|t| t.1);
    eprintln!(
        "{:>14} {:>10} {:>10} {:>10} {:>10}",
        format!("train B={train_batch}"),
        ms(Some(fast_train)),
        ms(Some(burn_train)),
        ms(tt),
        tt.map_or("-".into(), |t| format!("{:.2}x", fast_train / t))
    );
    eprintln!(
        "(train: fast = repack + forward + backward + AdamW + EMA; torch = forward + backward + \
         AdamW; torch ran with OMP_WAIT_POLICY={})",
        omp_wait_policy()
    );
}

/// Run the policy benchmark.
pub fn run(a: BenchPolicyArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.config)
        .with_context(|| format!("cannot read {}", a.config.display()))?;
    let cfg: UnetConfig =
        toml::from_str(&text).with_context(|| format!("invalid config {}", a.config.display()))?;
    cfg.validate().map_err(anyhow::Error::msg)?;
    let encoder = a
        .encoder
        .as_deref()
        .map(|p| super::bench_encoder::read_config(p, &a.encoder_batches))
        .transpose()?;
    super::run_dir::check_writable_file("--out", &a.out)?;
    let policy = policy_for(&cfg)?;
    let params: usize = param_values(&policy.unet).iter().map(Vec::len).sum();
    let threads = rayon::current_num_threads();
    eprintln!(
        "U-Net {:?}, {params} parameters, {threads} threads, {} repeats",
        cfg.down_dims, a.repeats
    );
    let per = cfg.horizon * cfg.action_dim;
    let mut forward = Vec::new();
    for &b in &a.batches {
        let mut rng = ChaCha8Rng::seed_from_u64(b as u64);
        let x = randn(&mut rng, b * per);
        let c = randn(&mut rng, b * cfg.cond_dim);
        let t: Vec<f32> = (0..b).map(|i| ((i * 37) % 100) as f32).collect();
        let fast = median_ms(a.repeats, || {
            std::hint::black_box(policy.predict_noise(&x, &t, &c));
        });
        let reference = (!a.skip_reference).then(|| {
            median_ms(a.repeats, || {
                std::hint::black_box(policy.predict_noise_reference(&x, &t, &c));
            })
        });
        eprintln!(
            "forward B={b:5}: fast {fast:9.2} ms   burn {}",
            reference.map_or("-".into(), |r| format!("{r:9.2} ms"))
        );
        forward.push(json!({"batch": b, "fast_ms": fast, "burn_ms": reference}));
    }
    let obs = vec![0.0f32; cfg.cond_dim];
    let ddim = median_ms(a.repeats, || {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        std::hint::black_box(policy.sample(&obs, 1, &mut rng).expect("sized input"));
    });
    eprintln!(
        "DDIM-{} sampling B=1: {ddim:.2} ms",
        policy.meta.schedule.ddim_steps
    );
    let train = train_step_ms(&cfg, a.train_batch, a.repeats.min(5));
    eprintln!(
        "training step B={}: burn {train:.1} ms (autodiff + AdamW + EMA)",
        a.train_batch
    );
    let (fast_train, pack) = fast_train_step_ms(&cfg, a.train_batch, a.repeats)?;
    eprintln!(
        "training step B={}: fast {fast_train:.1} ms (of which {pack:.1} ms packing weights), \
         burn/fast {:.2}x",
        a.train_batch,
        train / fast_train
    );
    let python = resolve_python(a.torch_python.clone());
    let encoder = match &encoder {
        None => None,
        Some(e) => Some(super::bench_encoder::run(
            e,
            &a.encoder_batches,
            a.repeats,
            threads,
            python
                .as_deref()
                .map(|python| super::bench_encoder::TorchSide {
                    python,
                    script: &a.torch_encoder_script,
                }),
        )?),
    };
    let torch = match python {
        None => {
            eprintln!("torch baseline skipped: pass --torch-python PATH or set {TORCH_PYTHON_ENV}");
            None
        }
        Some(py) => {
            eprintln!("running the PyTorch baseline ({}) ...", py.display());
            match run_torch(
                &py,
                &a.torch_script,
                &cfg,
                &a.batches,
                a.train_batch,
                threads,
            ) {
                Ok(n) => Some(n),
                Err(e) => {
                    eprintln!("torch baseline unavailable: {e}");
                    None
                }
            }
        }
    };
    if let Some(n) = &torch {
        summary(
            n,
            params,
            threads,
            &forward,
            a.train_batch,
            fast_train,
            train,
        );
    }
    let report = json!({
        "config": cfg,
        "parameters": params,
        "threads": threads,
        "repeats": a.repeats,
        "forward": forward,
        "ddim10_b1_ms": ddim,
        "train_step": {
            "batch": a.train_batch,
            "ms": train,
            "burn_ms": train,
            "fast_ms": fast_train,
            "fast_pack_ms": pack,
            "burn_over_fast": train / fast_train,
            "torch_ms": torch.as_ref().and_then(|n| n.train.map(|t| t.1)),
        },
        "torch": torch.as_ref().map(|n| json!({
            "module": n.module,
            "version": n.version,
            "threads": n.threads,
            "parameters": n.params,
            "forward": n.forward.iter().map(|(b, t)| json!({"batch": b, "ms": t})).collect::<Vec<_>>(),
            "train_step_ms": n.train.map(|t| t.1),
            "omp_wait_policy": omp_wait_policy(),
        })),
        "encoder": encoder,
    });
    ipso_envs::atomic::write(&a.out, serde_json::to_string_pretty(&report)?)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    eprintln!("written to {}", a.out.display());
    Ok(())
}
