//! The check that LeRobot acts as ipso does: ipso's executed chunk from a given start noise,
//! and the IO file `shared/tools/lerobot_roundtrip.py` reads (raw observation histories under
//! their LeRobot names without `observation.`, the `noise`, ipso's raw `actions`).

use super::features::ObsLayout;
use crate::error::{PolicyError, Result};
use crate::policy::DiffusionPolicy;
use crate::schedule::{Sampler, randn};
use crate::tensors::write_tensor_file;
use crate::unet::NamedTensor;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// The executed chunks (B, Ta, A) that deterministic DDIM draws from the start noise `noise`
/// (B, H, A) for the raw observation histories `obs` (B, To · obs_dim), as LeRobot's
/// `generate_actions` cuts them (steps To − 1 … To − 2 + Ta): (normalised, raw units).
pub fn chunk_from_noise(
    policy: &DiffusionPolicy,
    obs: &[f32],
    noise: &[f32],
) -> Result<(Vec<f32>, Vec<f32>)> {
    if policy.meta.schedule.sampler != Sampler::Ddim {
        return Err(PolicyError::Config(
            "a chunk from given noise needs the deterministic DDIM sampler (DDPM draws noise at every step)".into(),
        ));
    }
    let cond = policy.normalize_obs(obs)?;
    let rows = cond.len() / policy.cond_dim();
    let (h, a) = (policy.horizon(), policy.action_dim());
    if noise.len() != rows * h * a {
        return Err(PolicyError::Shape(format!(
            "start noise has {} values, {rows} histories need {rows} x {h} x {a}",
            noise.len()
        )));
    }
    let mut x = noise.to_vec();
    let ts = policy
        .schedule
        .ddim_timesteps(policy.meta.schedule.ddim_steps);
    for (i, &t) in ts.iter().enumerate() {
        let eps = policy.predict_noise(&x, &vec![t as f32; rows], &cond);
        x = policy
            .schedule
            .ddim_step(&x, &eps, t, ts.get(i + 1).copied())
            .0;
    }
    let (start, steps) = (policy.meta.obs_steps - 1, policy.meta.action_steps);
    let chunk: Vec<f32> = x
        .chunks_exact(h * a)
        .flat_map(|seq| seq[start * a..(start + steps) * a].iter().copied())
        .collect();
    let mut raw = chunk.clone();
    policy.unnormalize_actions(&mut raw);
    Ok((chunk, raw))
}

/// Write the round-trip IO file for `policy` exported under `layout`: `batch` observation
/// histories drawn uniformly inside the normaliser's ranges and a standard-normal start noise
/// (both from `seed`), and ipso's executed chunk from them.
pub fn write_roundtrip_io(
    policy: &DiffusionPolicy,
    layout: ObsLayout,
    path: &Path,
    batch: usize,
    seed: u64,
) -> Result<()> {
    let m = &policy.meta;
    let (steps, width) = (m.obs_steps, m.obs_dim);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut obs = Vec::with_capacity(batch * steps * width);
    for _ in 0..batch * steps {
        for j in 0..width {
            let (lo, hi) = (m.obs_normalizer.min[j], m.obs_normalizer.max[j]);
            obs.push(lo + (hi - lo) * rng.random::<f32>());
        }
    }
    let noise = randn(&mut rng, batch * policy.horizon() * policy.action_dim());
    let (_, actions) = chunk_from_noise(policy, &obs, &noise)?;
    let part = |range: std::ops::Range<usize>| -> Vec<f32> {
        obs.chunks_exact(width)
            .flat_map(|step| step[range.clone()].iter().copied())
            .collect()
    };
    let tensor = |name: &str, shape: Vec<usize>, data: Vec<f32>| NamedTensor {
        name: name.to_string(),
        shape,
        data,
    };
    let mut tensors = vec![tensor(
        "state",
        vec![batch, steps, layout.state],
        part(layout.env..width),
    )];
    if layout.env > 0 {
        tensors.push(tensor(
            "environment_state",
            vec![batch, steps, layout.env],
            part(0..layout.env),
        ));
    }
    tensors.push(tensor(
        "noise",
        vec![batch, policy.horizon(), policy.action_dim()],
        noise,
    ));
    tensors.push(tensor(
        "actions",
        vec![batch, m.action_steps, policy.action_dim()],
        actions,
    ));
    write_tensor_file(path, &tensors, None)
}
