//! The fast training path's loss and gradients against burn autodiff: every parameter tensor,
//! on random weights (GroupNorm affine included) and random batches, for a two-level network
//! and a three-level one whose every level changes width (1x1 residual convolutions). A
//! perturbed gradient must fail the same comparison.

use burn::tensor::{Device, Tensor, TensorData};
use ipso_policy::config::UnetConfig;
use ipso_policy::fast::FastUnet;
use ipso_policy::train::{param_shapes, param_values, set_params, update_params};
use ipso_policy::unet::{ConditionalUnet1d, named_tensors, reset_parameters};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn two_levels() -> UnetConfig {
    UnetConfig {
        action_dim: 2,
        horizon: 8,
        cond_dim: 3,
        down_dims: vec![8, 16],
        kernel_size: 3,
        n_groups: 4,
        step_embed_dim: 8,
    }
}

fn three_levels() -> UnetConfig {
    UnetConfig {
        action_dim: 3,
        horizon: 16,
        cond_dim: 5,
        down_dims: vec![16, 32, 64],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 16,
    }
}

struct Batch {
    x: Vec<f32>,
    t: Vec<f32>,
    cond: Vec<f32>,
    noise: Vec<f32>,
}

fn batch(cfg: &UnetConfig, n: usize, seed: u64) -> Batch {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let per = cfg.horizon * cfg.action_dim;
    let mut draw = |k: usize, s: f32| (0..k).map(|_| s * rng.random_range(-1.0f32..1.0)).collect();
    let x = draw(n * per, 2.0);
    let cond = draw(n * cfg.cond_dim, 1.0);
    let noise = draw(n * per, 1.5);
    let t = (0..n)
        .map(|i| ((i * 37 + seed as usize) % 100) as f32)
        .collect();
    Batch { x, t, cond, noise }
}

/// Seeded weights with GroupNorm γ, β moved off (1, 0).
fn weights(cfg: &UnetConfig, seed: u64) -> Vec<Vec<f32>> {
    let model = reset_parameters(ConditionalUnet1d::new(cfg, &Device::flex()), seed);
    let names = named_tensors(&model);
    let mut values = param_values(&model);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    for (v, t) in values.iter_mut().zip(&names) {
        if t.name.contains("block.1.") {
            let base = if t.name.ends_with("weight") { 1.0 } else { 0.0 };
            v.iter_mut()
                .for_each(|x| *x = base + rng.random_range(-0.4f32..0.4));
        }
    }
    values
}

/// Loss and gradients (visit order) from burn autodiff.
fn burn_grads(cfg: &UnetConfig, values: &[Vec<f32>], b: &Batch) -> (f32, Vec<Vec<f32>>) {
    let device = Device::flex().autodiff();
    let model = set_params(ConditionalUnet1d::new(cfg, &device), values);
    let n = b.t.len();
    let (h, a) = (cfg.horizon, cfg.action_dim);
    let x = Tensor::<3>::from_data(TensorData::new(b.x.clone(), [n, h, a]), &device);
    let e = Tensor::<3>::from_data(TensorData::new(b.noise.clone(), [n, h, a]), &device);
    let c = Tensor::<2>::from_data(TensorData::new(b.cond.clone(), [n, cfg.cond_dim]), &device);
    let d = model.forward(x, &b.t, c) - e;
    let loss = (d.clone() * d).mean();
    let value = loss.to_data().try_to_vec::<f32>().unwrap()[0];
    let grads = loss.backward();
    let mut out: Vec<Vec<f32>> = values.iter().map(|v| vec![f32::NAN; v.len()]).collect();
    let _ = update_params(model, &grads, |k, _p, g| out[k] = g.to_vec());
    (value, out)
}

/// How far `got` is from `want` relative to the tolerance 1e-4 · max(1, max |want|) (or, when
/// tighter, 1e-3 · max |want|): a value ≤ 1 passes. Length mismatches and NaN give infinity.
fn excess(want: &[f32], got: &[f32]) -> f64 {
    if want.len() != got.len() {
        return f64::INFINITY;
    }
    let scale = want.iter().fold(0.0f64, |m, &v| m.max(v.abs() as f64));
    let mut err = 0.0f64;
    for (&a, &b) in want.iter().zip(got) {
        let d = (a as f64 - b as f64).abs();
        if !d.is_finite() {
            return f64::INFINITY;
        }
        err = err.max(d);
    }
    let tol = (1e-4 * scale.max(1.0)).max(1e-3 * scale);
    err / tol
}

fn check(cfg: &UnetConfig, n: usize, seed: u64) {
    let values = weights(cfg, seed);
    let b = batch(cfg, n, seed);
    let (want_loss, want) = burn_grads(cfg, &values, &b);
    let fast = FastUnet::from_param_values(cfg, &values).unwrap();
    let (loss, got) = fast.loss_and_grads(&b.x, &b.t, &b.cond, &b.noise).unwrap();
    let names = FastUnet::tensor_shapes(cfg).unwrap();
    let model = ConditionalUnet1d::new(cfg, &Device::flex());
    let burn_names = named_tensors(&model);
    let shapes = param_shapes(&model);
    assert_eq!(got.len(), want.len(), "one gradient per parameter tensor");
    assert_eq!(names.len(), burn_names.len());
    for ((fname, _), t) in names.iter().zip(&burn_names) {
        assert_eq!(fname, &t.name, "fast tensor order is burn's visit order");
    }
    println!(
        "{:?} B={n}: loss fast {loss} vs burn {want_loss}",
        cfg.down_dims
    );
    assert!(
        ((loss - want_loss) as f64).abs() <= 1e-5 * (1.0 + want_loss.abs() as f64),
        "loss {loss} vs {want_loss}"
    );
    let mut worst = (0.0f64, String::new());
    for (i, (w, g)) in want.iter().zip(&got).enumerate() {
        assert_eq!(w.len(), shapes[i].iter().product::<usize>());
        let e = excess(w, g);
        let m = w.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let err = w
            .iter()
            .zip(g)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        if e > worst.0 {
            worst = (
                e,
                format!("{} (max |grad| {m:.3e}, max err {err:.3e})", names[i].0),
            );
        }
        assert!(
            e <= 1.0,
            "{}: error {err:.3e} exceeds tolerance (max |grad| {m:.3e}, ratio {e:.2})",
            names[i].0
        );
    }
    println!(
        "worst tensor: {} at {:.3} of the tolerance",
        worst.1, worst.0
    );
}

#[test]
fn gradients_match_burn_two_levels() {
    check(&two_levels(), 5, 1);
    check(&two_levels(), 1, 2);
}

#[test]
fn gradients_match_burn_over_several_chunks_per_thread() {
    // 1 thread: chunks of 64 + 6 in one run; 2 threads: two runs of two chunks each.
    for (threads, n) in [(1, 70), (2, 200)] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| check(&two_levels(), n, 4));
    }
}

#[test]
fn gradients_match_burn_width_change_on_every_level() {
    let cfg = three_levels();
    let names: Vec<String> = FastUnet::tensor_shapes(&cfg)
        .unwrap()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    for level in 0..3 {
        let want = format!("down_modules.{level}.0.residual_conv.weight");
        assert!(names.iter().any(|n| n.ends_with(&want)), "{want} exists");
    }
    check(&cfg, 7, 3);
}

#[test]
fn the_comparison_rejects_a_wrong_gradient() {
    let cfg = two_levels();
    let values = weights(&cfg, 1);
    let b = batch(&cfg, 3, 1);
    let (_, want) = burn_grads(&cfg, &values, &b);
    for (i, w) in want.iter().enumerate() {
        assert!(excess(w, w) == 0.0, "tensor {i} equals itself");
        let m = w.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let mut bad = w.clone();
        let j = i * 7 % bad.len();
        bad[j] += 3e-3 * m.max(1.0);
        assert!(
            excess(w, &bad) > 1.0,
            "a perturbed entry of tensor {i} is caught"
        );
        bad[j] = f32::NAN;
        assert!(excess(w, &bad) > 1.0, "NaN is caught");
        assert!(excess(w, &w[1..]) > 1.0, "a short tensor is caught");
    }
}

/// Timing of `loss_and_grads` on the small bench network at B = 256 and the maze network at
/// B = 64 (for profiling):
/// `cargo test --release -p ipso-policy --test fast_backward step_rate -- --ignored --nocapture`
/// (`STEP_RATE_ONLY=small` or `maze` to time one).
#[test]
#[ignore]
fn step_rate() {
    let small = UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim: 40,
        down_dims: vec![64, 128, 256],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 128,
    };
    let maze = UnetConfig {
        action_dim: 2,
        horizon: 32,
        cond_dim: 8,
        down_dims: vec![32, 64, 128],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 64,
    };
    let only = std::env::var("STEP_RATE_ONLY").unwrap_or_default();
    for (name, cfg, n) in [("small", small, 256), ("maze", maze, 64)] {
        if !only.is_empty() && only != name {
            continue;
        }
        let values = weights(&cfg, 0);
        let b = batch(&cfg, n, 0);
        for _ in 0..5 {
            let s = std::time::Instant::now();
            let fast = FastUnet::from_param_values(&cfg, &values).unwrap();
            let packed = s.elapsed().as_secs_f64() * 1e3;
            let r = fast.loss_and_grads(&b.x, &b.t, &b.cond, &b.noise).unwrap();
            std::hint::black_box(r);
            let total = s.elapsed().as_secs_f64() * 1e3;
            println!(
                "{:?} B={n}: step {total:.1} ms (packing {packed:.1} ms)",
                cfg.down_dims
            );
        }
    }
}
