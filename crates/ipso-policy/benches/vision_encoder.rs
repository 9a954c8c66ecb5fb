//! Times the image encoder (reference size: ResNet-18 GroupNorm backbone, 84 x 84 crops of
//! 96 x 96 frames, 32 keypoints) with random weights and prints JSON (medians over repeats):
//! inference at each batch, and one training step's encoder part (recording forward +
//! backward) at `--train` frames. `cpu_ms` is the process's CPU time per repeat (with 2 free
//! cores, wall ≈ cpu / 2; more means other load shared the cores).
//!
//! `cargo bench -p ipso-policy --bench vision_encoder -- [--batches 1,128] [--train 128]
//! [--seconds 3] [--widths 64,128,256,512]`

use std::time::Instant;

use ipso_policy::vision::{EncoderConfig, RgbEncoder, random_crops};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn list(s: &str) -> Vec<usize> {
    s.split(',')
        .filter(|v| !v.is_empty())
        .map(|v| v.trim().parse().expect("a comma-separated list of sizes"))
        .collect()
}

/// CPU seconds (user + system) this process has used, from `/proc/self/stat` (Linux; NaN
/// elsewhere): on a shared machine, a figure less sensitive than wall time to other load.
fn cpu_seconds() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name start at the 3rd (state); utime and stime
    // are the 14th and 15th, in clock ticks (100 per second on Linux).
    let rest = stat.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
    match (tick(11), tick(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}

/// Median wall seconds of `f` over repeats filling about `budget` seconds (3 to 50 repeats),
/// the repeats, and the mean CPU seconds per repeat.
fn time(budget: f64, mut f: impl FnMut()) -> (f64, usize, f64) {
    let t0 = Instant::now();
    f();
    let first = t0.elapsed().as_secs_f64();
    let reps = ((budget / first.max(1e-9)).ceil() as usize).clamp(3, 50);
    let c0 = cpu_seconds();
    let mut times: Vec<f64> = (0..reps)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .collect();
    let cpu = (cpu_seconds() - c0) / reps as f64;
    times.sort_by(f64::total_cmp);
    (times[reps / 2], reps, cpu)
}

fn main() {
    let batches = list(&arg("--batches").unwrap_or_else(|| "1,128".into()));
    let train: usize = arg("--train").map_or(128, |v| v.parse().expect("--train N"));
    let budget: f64 = arg("--seconds").map_or(3.0, |v| v.parse().expect("--seconds S"));
    let mut cfg = EncoderConfig::resnet18();
    if let Some(w) = arg("--widths") {
        let w = list(&w);
        cfg.widths = [w[0], w[1], w[2], w[3]];
    }
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let enc = RgbEncoder::random(&cfg, &mut rng).expect("encoder");
    let params: usize = enc
        .values()
        .iter()
        .take(enc.values().len() - 1)
        .map(Vec::len)
        .sum();
    let per = cfg.channels * cfg.image_h * cfg.image_w;
    let most = batches.iter().copied().chain([train]).max().unwrap_or(1);
    let images: Vec<f32> = (0..most * per)
        .map(|i| (i * 7919 % 1000) as f32 / 500.0 - 1.0)
        .collect();
    let threads = rayon::current_num_threads();
    println!(
        "{{\"encoder\": \"resnet18-gn\", \"widths\": {:?}, \"crop\": [{}, {}], \"params\": {params}, \"threads\": {threads}}}",
        cfg.widths, cfg.crop_h, cfg.crop_w
    );
    for &b in &batches {
        let shape = [b, cfg.channels, cfg.image_h, cfg.image_w];
        let (s, reps, cpu) = time(budget, || {
            std::hint::black_box(enc.forward(&images[..b * per], shape).expect("forward"));
        });
        println!(
            "{{\"forward_frames\": {b}, \"ms\": {:.2}, \"cpu_ms\": {:.1}, \"frames_per_s\": {:.1}, \"reps\": {reps}}}",
            s * 1e3,
            cpu * 1e3,
            b as f64 / s
        );
    }
    if train > 0 {
        let shape = [train, cfg.channels, cfg.image_h, cfg.image_w];
        let crops = random_crops(&cfg, train, &mut rng);
        let df: Vec<f32> = (0..train * cfg.feature_dim())
            .map(|i| (i % 7) as f32 * 1e-3)
            .collect();
        let mut fwd = 0.0;
        let (s, reps, cpu) = time(budget, || {
            let t = Instant::now();
            let (_, tape) = enc
                .forward_train(&images[..train * per], shape, &crops)
                .expect("train");
            fwd = t.elapsed().as_secs_f64();
            std::hint::black_box(enc.backward(&tape, &df).expect("backward"));
        });
        println!(
            "{{\"train_frames\": {train}, \"forward_plus_backward_ms\": {:.1}, \"cpu_ms\": {:.1}, \"last_recording_forward_ms\": {:.1}, \"reps\": {reps}}}",
            s * 1e3,
            cpu * 1e3,
            fwd * 1e3
        );
    }
}
