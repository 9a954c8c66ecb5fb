//! Finite-difference check of the U-Net's autodiff gradients: every parameter tensor (linear,
//! convolution, transposed convolution, GroupNorm, residual 1x1) gets central differences on a
//! few entries. A deliberately wrong gradient must fail the same check.

use burn::tensor::{Device, Tensor, TensorData};
use ipso_policy::config::UnetConfig;
use ipso_policy::train::{param_values, set_params};
use ipso_policy::unet::{ConditionalUnet1d, named_tensors, reset_parameters};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn tiny() -> UnetConfig {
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

struct Problem {
    x: Vec<f32>,
    cond: Vec<f32>,
    t: Vec<f32>,
    w: Vec<f32>,
}

fn problem() -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut draw = |n: usize| {
        (0..n)
            .map(|_| rng.random_range(-1.0f32..1.0))
            .collect::<Vec<_>>()
    };
    Problem {
        x: draw(2 * 8 * 2),
        cond: draw(2 * 3),
        t: vec![3.0, 57.0],
        w: draw(2 * 8 * 2),
    }
}

/// L = Σ out ⊙ w.
fn loss(model: &ConditionalUnet1d, p: &Problem, device: &Device) -> Tensor<1> {
    let x = Tensor::<3>::from_data(TensorData::new(p.x.clone(), [2, 8, 2]), device);
    let c = Tensor::<2>::from_data(TensorData::new(p.cond.clone(), [2, 3]), device);
    let w = Tensor::<3>::from_data(TensorData::new(p.w.clone(), [2, 8, 2]), device);
    (model.forward(x, &p.t, c) * w).sum()
}

fn value(model: &ConditionalUnet1d, p: &Problem) -> f64 {
    loss(model, p, &Device::flex())
        .into_data()
        .try_to_vec::<f32>()
        .unwrap()[0] as f64
}

/// Analytic gradients of every parameter, visit order.
fn analytic(model: &ConditionalUnet1d, p: &Problem) -> Vec<Vec<f32>> {
    let device = Device::flex().autodiff();
    let values = param_values(model);
    let m = set_params(ConditionalUnet1d::new(&tiny(), &device), &values);
    let grads = loss(&m, p, &device).backward();
    let mut out: Vec<Vec<f32>> = values.iter().map(|v| vec![0.0; v.len()]).collect();
    let mut i = 0;
    let _ = ipso_policy::train::update_params(m, &grads, |k, _p, g| {
        out[k] = g.to_vec();
        i += 1;
    });
    assert_eq!(i, values.len(), "every parameter receives a gradient");
    out
}

/// Largest violation of |fd - an| <= 2e-2·max(|fd|, |an|) + 2e-3 over sampled entries.
fn check(model: &ConditionalUnet1d, p: &Problem, grads: &[Vec<f32>]) -> (f64, String) {
    let base = param_values(model);
    let names = named_tensors(model);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let h = 2e-3f32;
    let mut worst = (0.0f64, String::new());
    for (i, values) in base.iter().enumerate() {
        for _ in 0..3 {
            let j = rng.random_range(0..values.len());
            let mut plus = base.clone();
            plus[i][j] += h;
            let mut minus = base.clone();
            minus[i][j] -= h;
            let lp = value(&set_params(model.clone(), &plus), p);
            let lm = value(&set_params(model.clone(), &minus), p);
            let fd = (lp - lm) / (2.0 * h as f64);
            let an = grads[i][j] as f64;
            let excess = (fd - an).abs() - (2e-2 * fd.abs().max(an.abs()) + 2e-3);
            if excess > worst.0 {
                worst = (
                    excess,
                    format!("{}[{j}]: fd {fd} vs autodiff {an}", names[i].name),
                );
            }
        }
    }
    worst
}

#[test]
fn autodiff_gradients_match_finite_differences() {
    let model = reset_parameters(ConditionalUnet1d::new(&tiny(), &Device::flex()), 5);
    let kinds: Vec<String> = named_tensors(&model).into_iter().map(|t| t.name).collect();
    for needle in [
        "up_modules.0.2.weight",
        "residual_conv",
        "block.1.weight",
        "cond_encoder",
        "diffusion_step_encoder",
    ] {
        assert!(
            kinds.iter().any(|k| k.contains(needle)),
            "{needle} is covered"
        );
    }
    let p = problem();
    let grads = analytic(&model, &p);
    let (excess, at) = check(&model, &p, &grads);
    assert!(excess <= 0.0, "gradient mismatch at {at}");
}

#[test]
fn wrong_gradients_fail_the_check() {
    let model = reset_parameters(ConditionalUnet1d::new(&tiny(), &Device::flex()), 5);
    let p = problem();
    let mut grads = analytic(&model, &p);
    // Break only the transposed convolution's gradient by 20%.
    let idx = named_tensors(&model)
        .iter()
        .position(|t| t.name.ends_with("up_modules.0.2.weight"))
        .unwrap();
    grads[idx].iter_mut().for_each(|g| *g = *g * 1.2 + 0.05);
    let (excess, _) = check(&model, &p, &grads);
    assert!(excess > 0.0, "a 20% gradient error must be detected");
}
