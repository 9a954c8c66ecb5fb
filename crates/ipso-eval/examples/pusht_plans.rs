//! What does IPSO's planner execute on PushT? Runs IPSO (simulator oracle as its model, so model
//! error is out of the picture) on a few trials with sampled obstacles and, at every planned
//! call, compares CEM's chosen sequence with the policy's own sample it replaced: C_π (16 noise
//! draws), how far the executed targets move, and C_π of a standing-still sequence (every target
//! at the agent) for scale. It also asks, at each planned call, how well C_π at several noise
//! levels t̂ (one draw, common noise, as CEM scores) ranks fresh policy samples below IPSO's
//! radial proposals (AUC: the chance that a policy sample scores below a radial proposal).
//!
//! `cargo run --release -p ipso-eval --example pusht_plans -- [TRIALS] [SEED] [POLICY_DIR]
//! [KEY=VALUE ...]`, where the keys override IPSO's PushT settings: `w_align`, `w_margin`,
//! `margin` (px), `t_hat`, `draws` (C_π's noise draws K), `min_std`, `smooth` and `local_std`
//! (CEM), `iterations`, `population`.

use ipso_dynamics::pusht::oracle::OracleDynamics;
use ipso_envs::pusht::keypoints::world_keypoints;
use ipso_envs::pusht::{ObstacleSampler, PushT, PushTParams};
use ipso_eval::pusht::{EnvSeeds, PushTRunOptions, make_pusht_trials, run_pusht_trial};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_steer::alignment::{AlignmentConfig, alignment_cost};
use ipso_steer::controller::{Context, Controller, Decision};
use ipso_steer::cost::{ProposalSpec, TaskCost};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::pusht::PushTObstacleCost;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// IPSO with a probe on its planned calls.
struct Probe {
    inner: IpsoController<PushTObstacleCost<OracleDynamics>>,
    cost: PushTObstacleCost<OracleDynamics>,
    cfg: IpsoConfig,
    policy: Arc<DiffusionPolicy>,
    rows: Vec<[f64; 5]>,
    aucs: Vec<[f64; LEVELS.len()]>,
}

/// The noise levels whose ranking is measured.
const LEVELS: [f64; 4] = [0.01, 0.05, 0.1, 0.2];

/// Mean C_π at `level` of raw sequences under one raw observation history, `draws` draws.
fn cpi_at(
    p: &DiffusionPolicy,
    obs: &[f32],
    seqs: &[Vec<f32>],
    level: f64,
    draws: usize,
) -> Vec<f64> {
    let cond = p.normalize_obs(obs).expect("history sized by the runner");
    let mut flat: Vec<f32> = seqs.iter().flatten().copied().collect();
    p.normalize_actions(&mut flat);
    let cfg = AlignmentConfig {
        noise_level: level,
        draws,
        ..AlignmentConfig::default()
    };
    alignment_cost(p, &cond, &flat, &cfg, &mut ChaCha8Rng::seed_from_u64(7))
}

/// Mean C_π at t̂ = 0.01, 16 draws.
fn cpi(p: &DiffusionPolicy, obs: &[f32], seqs: &[Vec<f32>]) -> Vec<f64> {
    cpi_at(p, obs, seqs, 0.01, 16)
}

/// The chance that a score of `low` is below one of `high` (ties count half).
fn auc(low: &[f64], high: &[f64]) -> f64 {
    let mut wins = 0.0;
    for &a in low {
        for &b in high {
            wins += if a < b {
                1.0
            } else if a == b {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (low.len() * high.len()).max(1) as f64
}

/// Distance from `agent` to the last executed target of `seq`.
fn reach(p: &DiffusionPolicy, seq: &[f32], agent: [f32; 2]) -> f64 {
    let i = (p.meta.obs_steps - 1 + p.meta.action_steps - 1) * 2;
    ((seq[i] - agent[0]) as f64).hypot((seq[i + 1] - agent[1]) as f64)
}

impl Controller for Probe {
    fn name(&self) -> &str {
        "ipso-probe"
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let obs = ctx.obs_history.to_vec();
        let state = ctx.plan_state.to_vec();
        let d = self.inner.decide(ctx)?;
        if d.planned {
            let p = &self.policy;
            let n = obs.len();
            let agent = [obs[n - 2], obs[n - 1]];
            let still: Vec<f32> = (0..p.horizon()).flat_map(|_| agent).collect();
            let c = cpi(
                p,
                &obs,
                &[d.samples[0].clone(), d.samples[1].clone(), still],
            );
            let row = [
                c[0],
                c[1],
                c[2],
                reach(p, &d.samples[0], agent),
                reach(p, &d.samples[1], agent),
            ];
            println!(
                "  planned: C_pi policy {:.3} chosen {:.3} still {:.3}; reach policy {:.1} px chosen {:.1} px",
                row[0], row[1], row[2], row[3], row[4]
            );
            self.rows.push(row);
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let own: Vec<Vec<f32>> = p
                .sample(&obs, 8, &mut rng)?
                .chunks_exact(p.horizon() * 2)
                .map(<[f32]>::to_vec)
                .collect();
            let spec = ProposalSpec {
                count: self.cfg.proposals,
                speeds: &self.cfg.speeds,
                noise_rounds: self.cfg.noise_rounds,
                noise_std: self.cfg.noise_std,
                from: p.meta.obs_steps - 1,
            };
            let radial = self
                .cost
                .radial_proposals(&state, &spec, p.horizon(), &mut rng);
            let mut both = own.clone();
            both.extend(radial);
            let mut a = [0.0; LEVELS.len()];
            for (k, &level) in LEVELS.iter().enumerate() {
                let c = cpi_at(p, &obs, &both, level, 1);
                a[k] = auc(&c[..own.len()], &c[own.len()..]);
            }
            println!("  AUC policy < radial at t̂ {LEVELS:?}: {a:.2?}");
            self.aucs.push(a);
        }
        Ok(d)
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).map_or(Ok(6), |s| s.parse())?;
    let seed: u64 = args.get(2).map_or(Ok(5), |s| s.parse())?;
    let dir = args.get(3).map_or("models/pusht", String::as_str);
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(dir))?);
    let params = PushTParams::default();
    let mut cfg = IpsoConfig::pusht();
    let mut margin = 10.0;
    for kv in args.iter().skip(4) {
        let (key, value) = kv
            .split_once('=')
            .ok_or_else(|| format!("expected KEY=VALUE, got {kv:?}"))?;
        let v: f64 = value.parse()?;
        // Counts must be whole numbers: "2.5" is refused rather than truncated.
        let count = || {
            value
                .parse::<usize>()
                .map_err(|e| format!("{key} needs a whole number, got {value:?}: {e}"))
        };
        match key {
            "w_align" => cfg.w_align = v,
            "w_margin" => cfg.w_margin = v,
            "margin" => margin = v,
            "t_hat" => cfg.alignment.noise_level = v,
            "draws" => cfg.alignment.draws = count()?,
            "min_std" => cfg.cem.min_std = v,
            "smooth" => cfg.cem.smooth = count()?,
            "local_std" => cfg.cem.local_std = v,
            "iterations" => cfg.cem.iterations = count()?,
            "population" => cfg.cem.population = count()?,
            _ => return Err(format!("unknown key {key:?}").into()),
        }
    }
    println!("settings: margin {margin} px, {cfg:?}");
    let sampler = ObstacleSampler::default();
    let (mut all, mut aucs) = (Vec::new(), Vec::new());
    for trial in make_pusht_trials(trials, seed, EnvSeeds::Random, Some(&sampler))? {
        let cost = PushTObstacleCost {
            dynamics: OracleDynamics::default(),
            obstacles: trial.obstacle.into_iter().collect(),
            agent_radius: params.agent_radius,
            margin,
            goal: Some(world_keypoints(&params.goal())),
            finish: Some((params.goal(), params.success_threshold)),
            swept: false,
            block_safety: 0.0,
            checkers: Vec::new(),
        };
        let inner =
            IpsoController::new(policy.clone(), cost.clone(), cfg.clone(), Objective::Ipso)?;
        let mut probe = Probe {
            inner,
            cost,
            cfg: cfg.clone(),
            policy: policy.clone(),
            rows: Vec::new(),
            aucs: Vec::new(),
        };
        let mut env = PushT::new(params.clone());
        let opts = PushTRunOptions {
            obs_steps: policy.meta.obs_steps,
            seed,
            keep_scenes: false,
        };
        println!("trial {}", trial.index);
        let (rec, _) = run_pusht_trial(&mut env, &trial, &mut probe, &opts)?;
        println!(
            "trial {}: success {} reason {:?} steps {} planned {} max coverage {:.3}",
            rec.trial, rec.success, rec.reason, rec.steps, rec.planner_calls, rec.max_coverage
        );
        all.extend(probe.rows);
        aucs.extend(probe.aucs);
    }
    let n = all.len().max(1) as f64;
    let mean = |k: usize| all.iter().map(|r| r[k]).sum::<f64>() / n;
    println!(
        "{} planned calls: mean C_pi policy {:.3} chosen {:.3} still {:.3}; mean reach policy {:.1} px chosen {:.1} px",
        all.len(),
        mean(0),
        mean(1),
        mean(2),
        mean(3),
        mean(4)
    );
    let m = aucs.len().max(1) as f64;
    for (k, level) in LEVELS.iter().enumerate() {
        let mean = aucs.iter().map(|r| r[k]).sum::<f64>() / m;
        println!("t̂ {level}: mean AUC (policy samples below radial proposals) {mean:.3}");
    }
    Ok(())
}
