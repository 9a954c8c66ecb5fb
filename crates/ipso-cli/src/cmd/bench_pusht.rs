//! `ipso bench pusht`: single-threaded PushT env steps per second, with state observations and
//! with 96 x 96 image observations (compare with `bench/gym_pusht_bench.py`).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_envs::pusht::{PushT, PushTParams};

/// Options of `ipso bench pusht`.
#[derive(Args)]
pub struct BenchPushtArgs {
    /// Env steps to time for each observation kind.
    #[arg(long, default_value_t = 30_000)]
    pub steps: usize,
    /// Steps per episode before a reset (the evaluation limit).
    #[arg(long, default_value_t = 300)]
    pub episode_len: usize,
    /// Where to write the results (JSON).
    #[arg(long, default_value = "runs/bench_pusht.json")]
    pub out: PathBuf,
}

/// A tiny deterministic generator for the benchmark's actions (xorshift64*).
struct Xorshift(u64);

impl Xorshift {
    /// A uniform f64 in [0, 1).
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Time `steps` env steps with uniformly random target positions in [0, 512]², resetting
/// every `episode_len` steps (seeds 0, 1, …); returns steps per second.
fn time_steps(with_image: bool, steps: usize, episode_len: usize) -> f64 {
    let mut env = PushT::new(PushTParams::default());
    env.set_image_obs(with_image);
    let mut rng = Xorshift(0x9e37_79b9_7f4a_7c15);
    let mut seed = 0u64;
    let mut checksum = 0.0;
    let t0 = Instant::now();
    for i in 0..steps {
        if i % episode_len == 0 {
            // Seeds below 2^32 never fail.
            env.try_reset(seed).ok();
            seed += 1;
        }
        let a = [rng.next_f64() * 512.0, rng.next_f64() * 512.0];
        if let Ok(s) = env.try_step(a) {
            checksum += s.obs.coverage;
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    std::hint::black_box(checksum);
    steps as f64 / secs
}

/// Run the PushT benchmark.
pub fn run(a: BenchPushtArgs) -> Result<()> {
    if a.steps == 0 || a.episode_len == 0 {
        bail!("--steps and --episode-len must be positive");
    }
    let state = time_steps(false, a.steps, a.episode_len);
    println!(
        "pusht state obs: {state:.0} env steps/s ({} steps)",
        a.steps
    );
    let image = time_steps(true, a.steps, a.episode_len);
    println!(
        "pusht image obs: {image:.0} env steps/s ({} steps)",
        a.steps
    );
    if let Some(dir) = a.out.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::json!({
        "steps": a.steps,
        "episode_len": a.episode_len,
        "state_steps_per_s": state,
        "image_steps_per_s": image,
        "threads": 1,
    });
    ipso_envs::atomic::write(&a.out, serde_json::to_string_pretty(&json)?)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
