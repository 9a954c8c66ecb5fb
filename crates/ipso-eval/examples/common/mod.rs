//! What the PushT examples share: reading a methods file's IPSO settings, picking a trial,
//! the task cost and running a trial with its scenes kept.

use ipso_steer::ipso::IpsoConfig;

/// PushT's IPSO defaults with the `[ipso]` table of a methods file (as `ipso eval --methods`
/// reads it) laid over them, and the file's top-level `swept_agent` (default false).
pub fn ipso_settings(path: &str) -> Result<(IpsoConfig, bool), Box<dyn std::error::Error>> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let file: toml::Table = toml::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    let swept = file
        .get("swept_agent")
        .and_then(toml::Value::as_bool)
        .unwrap_or(false);
    let mut merged = serde_json::to_value(IpsoConfig::pusht())?;
    if let Some(table) = file.get("ipso") {
        let over = serde_json::to_value(table)?;
        let (Some(m), Some(o)) = (merged.as_object_mut(), over.as_object()) else {
            return Err(format!("{path}: [ipso] must be a table of IPSO settings").into());
        };
        m.extend(o.clone());
    }
    let cfg = serde_json::from_value(merged).map_err(|e| format!("{path}: {e}"))?;
    Ok((cfg, swept))
}

/// Trial `index` of run `seed` with its sampled obstacle (random resets, the IPSO protocol).
pub fn obstacle_trial(
    index: usize,
    seed: u64,
) -> Result<(ipso_eval::pusht::PushTTrial, ipso_envs::pusht::Obstacle), Box<dyn std::error::Error>>
{
    let sampler = ipso_envs::pusht::ObstacleSampler::default();
    let trials = ipso_eval::pusht::make_pusht_trials(
        index + 1,
        seed,
        ipso_eval::pusht::EnvSeeds::Random,
        Some(&sampler),
    )?;
    let trial = trials[index];
    let obstacle = trial.obstacle.ok_or("the trial has no obstacle")?;
    Ok((trial, obstacle))
}

/// The PushT task cost the examples plan with: `obstacle`, the eval's 10 px margin, the goal
/// terms and the finish on; `swept` as given; no block safety, no checkers.
pub fn pusht_cost<D>(
    dynamics: D,
    obstacle: ipso_envs::pusht::Obstacle,
    swept: bool,
) -> ipso_steer::pusht::PushTObstacleCost<D> {
    let params = ipso_envs::pusht::PushTParams::default();
    ipso_steer::pusht::PushTObstacleCost {
        dynamics,
        obstacles: vec![obstacle],
        agent_radius: params.agent_radius,
        margin: 10.0,
        goal: Some(ipso_envs::pusht::keypoints::world_keypoints(&params.goal())),
        finish: Some((params.goal(), params.success_threshold)),
        swept,
        block_safety: 0.0,
        checkers: Vec::new(),
    }
}

/// Run `trial` (of run `seed`) with `ctrl` in a fresh default PushT, every scene kept, as the
/// eval runs it.
pub fn run_kept_trial(
    policy: &ipso_policy::DiffusionPolicy,
    trial: &ipso_eval::pusht::PushTTrial,
    ctrl: &mut dyn ipso_steer::controller::Controller,
    seed: u64,
) -> Result<
    (
        ipso_eval::pusht::PushTTrialRecord,
        ipso_eval::pusht::PushTTrace,
    ),
    ipso_policy::error::PolicyError,
> {
    let mut env = ipso_envs::pusht::PushT::new(ipso_envs::pusht::PushTParams::default());
    let opts = ipso_eval::pusht::PushTRunOptions {
        obs_steps: policy.meta.obs_steps,
        seed,
        keep_scenes: true,
    };
    ipso_eval::pusht::run_pusht_trial(&mut env, trial, ctrl, &opts)
}
