//! Times `FastUnet` forwards on the small and large U-Net configs with random weights and prints
//! JSON (medians over repeats).
//!
//! `cargo bench -p ipso-policy --bench fast_unet -- [--configs small,large] [--batches 1,64,256]
//! [--seconds 1.5] [--train B] [--out FILE]`
//!
//! With `--train B`, also times `loss_and_grads` (the fast training step without the optimiser)
//! at batch B; `--batches ""` skips the forwards (e.g. to profile the training step alone).

use std::time::Instant;

use ipso_policy::config::UnetConfig;
use ipso_policy::fast::FastUnet;

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median seconds of `f` over repeats filling about `budget` seconds (3 to 50 repeats).
fn time(budget: f64, mut f: impl FnMut()) -> (f64, usize) {
    f();
    let t0 = Instant::now();
    f();
    let first = t0.elapsed().as_secs_f64();
    let reps = ((budget / first.max(1e-9)).ceil() as usize).clamp(3, 50);
    let times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    (median(times), reps)
}

/// `n` deterministic values in about [-1, 1]: (i · mul mod m) / (m / 2) − 1.
fn pattern(n: usize, mul: usize, m: usize) -> Vec<f32> {
    (0..n)
        .map(|i| (i * mul % m) as f32 / (m / 2) as f32 - 1.0)
        .collect()
}

/// A batch of `b` inputs: noisy sequences (b · per), conditions (b · cond_dim), timesteps.
fn inputs(b: usize, per: usize, cond_dim: usize) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    (
        pattern(b * per, 37, 101),
        pattern(b * cond_dim, 13, 29),
        (0..b).map(|i| (i % 100) as f32).collect(),
    )
}

fn main() {
    let configs = arg("--configs").unwrap_or_else(|| "small,large".into());
    let batches: Vec<usize> = arg("--batches")
        .unwrap_or_else(|| "1,64,256,1024".into())
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim()
                .parse()
                .expect("--batches: comma-separated integers")
        })
        .collect();
    let budget: f64 = arg("--seconds").map_or(1.5, |s| s.parse().expect("--seconds: a number"));
    let train: Option<usize> = arg("--train").map(|s| s.parse().expect("--train: an integer"));
    let mut rows = Vec::new();
    for name in configs.split(',') {
        let down_dims = match name {
            "small" => vec![64, 128, 256],
            "large" => vec![256, 512, 1024],
            other => panic!("unknown config {other} (small, large)"),
        };
        let cfg = UnetConfig {
            down_dims,
            step_embed_dim: 128,
            ..UnetConfig::default()
        };
        let net = FastUnet::random(&cfg, 7).expect("random weights");
        let params: usize = FastUnet::tensor_shapes(&cfg)
            .expect("shapes")
            .iter()
            .map(|(_, s)| s.iter().product::<usize>())
            .sum();
        let per = cfg.horizon * cfg.action_dim;
        if let Some(b) = train {
            let (x, cond, ts) = inputs(b, per, cfg.cond_dim);
            let eps = pattern(b * per, 11, 23);
            let (s, reps) = time(budget, || {
                std::hint::black_box(net.loss_and_grads(&x, &ts, &cond, &eps).expect("grads"));
            });
            eprintln!(
                "{name} B={b}: loss_and_grads {:.3} ms ({reps} reps)",
                s * 1e3
            );
            rows.push(format!(
                "{{\"config\":\"{name}\",\"params\":{params},\"batch\":{b},\"loss_and_grads_ms\":{:.4},\"reps\":{reps}}}",
                s * 1e3
            ));
        }
        for &b in &batches {
            let (sample, cond, ts) = inputs(b, per, cfg.cond_dim);
            let mut out = vec![0.0; b * per];
            let (distinct, reps) = time(budget, || {
                net.forward_into(&sample, &ts, &cond, &mut out)
                    .expect("forward");
            });
            let (shared, _) = time(budget, || {
                net.forward_shared_into(&sample, 50.0, &cond[..cfg.cond_dim], &mut out)
                    .expect("forward_shared");
            });
            eprintln!(
                "{name} B={b}: forward {:.3} ms, shared {:.3} ms ({reps} reps)",
                distinct * 1e3,
                shared * 1e3
            );
            rows.push(format!(
                "{{\"config\":\"{name}\",\"params\":{params},\"batch\":{b},\"forward_ms\":{:.4},\"forward_shared_ms\":{:.4},\"reps\":{reps}}}",
                distinct * 1e3,
                shared * 1e3
            ));
        }
    }
    let json = format!(
        "{{\"impl\":\"ipso FastUnet\",\"threads\":{},\"results\":[\n  {}\n]}}",
        rayon::current_num_threads(),
        rows.join(",\n  ")
    );
    println!("{json}");
    if let Some(path) = arg("--out") {
        std::fs::write(&path, format!("{json}\n")).expect("writing --out");
    }
}
