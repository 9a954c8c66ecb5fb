//! `ipso eval pusht`: run a method on seeded PushT trials (random resets or the reference
//! seeds 100000 + i; optionally the protocol's obstacle); results as JSONL (resumable), timings
//! apart, a summary with successes and mean max coverage, GIFs of the first trials.

use super::methods::{MethodArgs, MethodSettings, Task};
use super::planning_model::PlanningModel;
use super::pusht_methods::pusht_controller;
use super::run_dir::{
    Resumed, check_same_settings, check_writable_dir, check_writable_file, file_fingerprint,
    load_any_eval_policy, policy_fingerprint, resume_run, spec_label, write_summaries,
};
use super::shard::Shard;
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_envs::pusht::Obstacle;
use ipso_envs::pusht::{ObstacleSampler, PushT, PushTParams};
use ipso_eval::maze::TrialTiming;
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, PushTScore, PushTTrialRecord, make_pusht_trials,
    recorded_episode, run_pusht_trial, write_gif,
};
use ipso_eval::realtime::{control_period_s, late_calls};
use ipso_eval::results::append_jsonl;
use ipso_policy::DiffusionPolicy;
use ipso_policy::schedule::Sampler;
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;

/// Arguments of `ipso eval pusht`.
#[derive(Args, Debug, Clone)]
pub struct EvalPushTArgs {
    /// Policy directory: a keypoint PushT policy, or an image one (its `policy.json` has an
    /// `image` key), which sees the agent position and the rendered 96 x 96 frame per step.
    #[arg(long, default_value = "models/pusht")]
    pub policy: PathBuf,
    /// Method: `policy`, `planner`, `ipso`, `phr` or `guided`.
    #[arg(long, default_value = "policy")]
    pub method: String,
    /// Planning model of planner, IPSO and PHR: `full` or `weak` (the shipped keypoint
    /// models in models/pusht_dynamics/), `oracle` (the simulator), or a model directory.
    #[arg(long, default_value = "full")]
    pub model: String,
    /// More planning models (same names as --model, comma-separated) whose predictions G
    /// also checks, as an ensemble: a sequence counts as hitting the obstacle when any model
    /// predicts it (violations and margin: the largest); the goal terms stay --model's.
    #[arg(long, value_delimiter = ',')]
    pub check_models: Vec<String>,
    /// Number of trials.
    #[arg(long, default_value_t = 60, value_parser = super::at_least_one)]
    pub trials: usize,
    /// Run seed (reset seeds, obstacles and all controller randomness derive from it).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Reset seeds: `random` (seeded by --seed) or `reference` (100000 + trial index, the
    /// Diffusion Policy evaluation seeds).
    #[arg(long, default_value = "random")]
    pub env_seeds: String,
    /// Run-time obstacles: `none` or `sampled` (one disc by the IPSO protocol).
    #[arg(long, default_value = "none")]
    pub obstacles: String,
    /// Radius of the sampled obstacle disc, px, instead of the protocol's 20 (a sensitivity
    /// check; the rest of the placement is unchanged).
    #[arg(long, value_name = "PX", allow_negative_numbers = true)]
    pub obstacle_radius: Option<f64>,
    /// Trials run at the same time (threads of one pool, which the models' own parallel work
    /// shares); results stay in trial order.
    #[arg(long, default_value_t = 2, value_parser = super::jobs_count)]
    pub jobs: usize,
    /// Write GIFs of the first --render-count trials into this directory.
    #[arg(long)]
    pub render: Option<PathBuf>,
    /// How many trials get a GIF.
    #[arg(long, default_value_t = 3)]
    pub render_count: usize,
    /// Also append every trial run (not those resumed) to this episodes file: its keypoint
    /// observations, actions and outcome, one JSON line per trial, for dynamics training
    /// (`recorded` in a dynamics config) or a policy's training on its own successes
    /// (`rollouts` in a policy config's `[data]`).
    #[arg(long)]
    pub episodes: Option<PathBuf>,
    /// Output directory (results.jsonl, timing.jsonl, summary.json, timing.json, methods.json).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run the policy's noise model on the burn reference path instead of the fast one
    /// (slower, same results to 1e-5): to time what the fast path saves.
    #[arg(long)]
    pub reference_unet: bool,
    /// Real-time check: each trial's timing line lists the calls that ran past the control
    /// period (the executed chunk's duration on the robot), and the summary counts them.
    #[arg(long)]
    pub realtime: bool,
    /// Sample the policy with this many DDIM steps instead of its own `ddim_steps` (in
    /// policy.json; the shipped PushT policy: 50).
    #[arg(long)]
    pub ddim_steps: Option<usize>,
    /// Sample the policy with `ddpm` (stochastic, every training step) or `ddim` instead of
    /// its own sampler (in policy.json; the shipped PushT policy: ddim).
    #[arg(long)]
    pub sampler: Option<String>,
    /// Start the policy's samples from noise of this standard deviation instead of its own
    /// `noise_scale` (in policy.json; 1 unless written there): the sampling temperature.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_scale: Option<f32>,
    /// Run only the trials with index ≡ K (mod N), e.g. `0/4` (one job of a job array; a
    /// table's `--merge` joins the shards).
    #[arg(long, value_name = "K/N", value_parser = super::shard::parse_shard)]
    pub shard: Option<Shard>,
    /// Method settings (PushT defaults: pixel margins and speeds).
    #[command(flatten)]
    pub settings: MethodArgs,
}

/// The largest `--obstacle-radius`, px (a disc that large no longer fits between block and goal).
const MAX_OBSTACLE_RADIUS: f64 = 100.0;

/// Run the evaluation and print its summary.
pub fn run(a: EvalPushTArgs) -> Result<()> {
    let summary = evaluate(&a)?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

/// What an evaluation builds from its arguments before the first trial.
struct Prepared {
    seeds: EnvSeeds,
    sampler: Option<ObstacleSampler>,
    policy: Arc<DiffusionPolicy>,
    input: PolicyInput,
    settings: MethodSettings,
    model: PlanningModel,
    model_file: Option<PathBuf>,
    checkers: Vec<PlanningModel>,
    checker_files: Vec<Option<String>>,
}

/// Read and check everything the arguments name (reset seeds, obstacles, policy and its
/// sampling overrides, settings, planning models) and build the method's controller once, so
/// a bad one fails before any trial runs.
fn prepare(a: &EvalPushTArgs) -> Result<Prepared> {
    let seeds = match a.env_seeds.as_str() {
        "random" => EnvSeeds::Random,
        "reference" => EnvSeeds::Reference,
        other => bail!("--env-seeds `{other}` is not known (use `random` or `reference`)"),
    };
    let sampler = match a.obstacles.as_str() {
        "none" => None,
        "sampled" => Some(ObstacleSampler::default()),
        other => bail!("--obstacles `{other}` is not known (use `none` or `sampled`)"),
    };
    let sampler = match (sampler, a.obstacle_radius) {
        (_, Some(r)) if !(r.is_finite() && r > 0.0 && r <= MAX_OBSTACLE_RADIUS) => {
            bail!("--obstacle-radius {r}: must be in (0, {MAX_OBSTACLE_RADIUS}] px")
        }
        (None, Some(_)) => bail!("--obstacle-radius needs --obstacles sampled"),
        (Some(s), Some(radius)) => Some(ObstacleSampler { radius, ..s }),
        (s, None) => s,
    };
    let sampler_choice = a
        .sampler
        .as_deref()
        .map(|name| {
            Sampler::from_name(name).with_context(|| {
                let known: Vec<String> = Sampler::ALL
                    .iter()
                    .map(|s| format!("`{}`", s.name()))
                    .collect();
                format!(
                    "--sampler `{name}` is not known (use {})",
                    known.join(" or ")
                )
            })
        })
        .transpose()?;
    let mut policy = load_any_eval_policy(&a.policy, a.reference_unet)?;
    let input = PolicyInput::for_policy(&policy, &PushTParams::default())
        .with_context(|| format!("{} cannot run PushT", a.policy.display()))?;
    if let Some(steps) = a.ddim_steps {
        policy = Arc::new((*policy).clone().with_ddim_steps(steps)?);
    }
    if let Some(chosen) = sampler_choice {
        policy = Arc::new((*policy).clone().with_sampler(chosen));
    }
    let sampler_in_use = policy.meta.schedule.sampler;
    if a.ddim_steps.is_some() && !sampler_in_use.is_ddim() {
        bail!(
            "--ddim-steps sets the DDIM sampler's steps, but the policy samples with {}, which runs every step of the schedule",
            sampler_in_use.name()
        );
    }
    if let Some(scale) = a.noise_scale {
        policy = Arc::new((*policy).clone().with_noise_scale(scale)?);
    }
    let settings = a.settings.resolve(Task::PushT)?;
    let (model, model_file) = PlanningModel::load(&a.model)?;
    let mut checkers = Vec::new();
    let mut checker_files = Vec::new();
    for name in &a.check_models {
        let (m, file) = PlanningModel::load(name)?;
        checkers.push(m);
        checker_files.push(file.as_deref().map(file_fingerprint).transpose()?);
    }
    pusht_controller(&a.method, &policy, (&model, &checkers), &[], &settings)?;
    Ok(Prepared {
        seeds,
        sampler,
        policy,
        input,
        settings,
        model,
        model_file,
        checkers,
        checker_files,
    })
}

/// Check the arguments as [`evaluate`] would, without running a trial (the table checks all
/// its columns first).
pub fn check(a: &EvalPushTArgs) -> Result<()> {
    prepare(a).map(|_| ())
}

/// Run (or resume) the evaluation; returns the summary written to `summary.json`.
pub fn evaluate(a: &EvalPushTArgs) -> Result<serde_json::Value> {
    let Prepared {
        seeds,
        sampler,
        policy,
        input,
        settings,
        model,
        model_file,
        checkers,
        checker_files,
    } = prepare(a)?;
    let models = (&model, checkers.as_slice());
    let out = a.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/eval/pusht-{}-{}-{}-{}-s{}",
            a.method,
            spec_label(&a.model),
            a.obstacles,
            a.env_seeds,
            a.seed
        ))
    });
    let _lock = super::run_lock::lock_run_dir("--out", &out)?;
    let mut identity = json!({
        "task": "pusht",
        "method": a.method,
        "obstacles": a.obstacles,
        "env_seeds": a.env_seeds,
        "seed": a.seed,
        "policy": a.policy.display().to_string(),
        "policy_fnv1a": policy_fingerprint(&a.policy)?,
        "model": a.model,
        "model_weights_fnv1a": model_file.as_deref().map(file_fingerprint).transpose()?,
        "reference_unet": a.reference_unet,
        "policy_ddim_steps": policy.meta.schedule.ddim_steps,
        "policy_sampler": policy.meta.schedule.sampler.name(),
        "policy_noise_scale": policy.meta.schedule.noise_scale,
        "check_models": a.check_models,
        "check_models_weights_fnv1a": checker_files,
        "settings": settings.record_for(&a.method),
    });
    if let Some(shard) = a.shard {
        identity["shard"] = json!(shard.label());
    }
    if let Some(r) = a.obstacle_radius {
        identity["obstacle_radius"] = json!(r);
    }
    check_same_settings(&out, &identity)?;
    if let Some(dir) = &a.render {
        check_writable_dir("--render", dir)?;
    }
    if let Some(file) = &a.episodes {
        check_writable_file("--episodes", file)?;
    }
    let results_path = out.join("results.jsonl");
    let timing_path = out.join("timing.jsonl");
    let Resumed {
        mut done,
        mut timings,
        on_disk,
    } = resume_run::<PushTTrialRecord>(&out, a.trials)?;
    let finished: Vec<usize> = done.iter().map(|r| r.trial).collect();
    let trials = make_pusht_trials(a.trials, a.seed, seeds, sampler.as_ref())?;
    let owned = |t: usize| a.shard.is_none_or(|s| s.owns(t));
    let total = (0..a.trials).filter(|&t| owned(t)).count();
    let todo: Vec<_> = trials
        .iter()
        .filter(|t| owned(t.index) && !finished.contains(&t.index))
        .collect();
    let params = PushTParams::default();
    let period = a
        .realtime
        .then(|| control_period_s(params.dt * params.substeps as f64, policy.meta.action_steps));
    let opts = |index: usize| PushTRunOptions {
        obs_steps: policy.meta.obs_steps,
        input,
        seed: a.seed,
        keep_scenes: a.episodes.is_some() || (a.render.is_some() && index < a.render_count),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.jobs)
        .build()
        .context("cannot start the trial threads")?;
    let bar = super::progress::trials_bar(total, done.len(), &format!("pusht {}", a.method));
    for batch in todo.chunks(a.jobs) {
        let results: Vec<Result<_>> = pool.install(|| {
            batch
                .par_iter()
                .map(|trial| {
                    let mut env = PushT::new(PushTParams::default());
                    let obstacles: Vec<Obstacle> = trial.obstacle.into_iter().collect();
                    let mut ctrl =
                        pusht_controller(&a.method, &policy, models, &obstacles, &settings)?;
                    let r = run_pusht_trial(&mut env, trial, ctrl.as_mut(), &opts(trial.index))?;
                    Ok((r, env.goal()))
                })
                .collect()
        });
        for (trial, res) in batch.iter().zip(results) {
            let ((record, trace), goal) = res?;
            bar.suspend(|| {
                eprintln!(
                    "trial {:3} (reset seed {}): {} after {} steps, max coverage {:.3} ({:.1} s)",
                    trial.index,
                    trial.env_seed,
                    if record.success {
                        "success".to_string()
                    } else {
                        record.reason.clone().unwrap_or_default()
                    },
                    record.steps,
                    record.max_coverage,
                    trace.wall_s
                )
            });
            bar.inc(1);
            if let Some(file) = &a.episodes {
                append_jsonl(file, &recorded_episode(&record, &trace.scenes))?;
            }
            if let Some(dir) = &a.render
                && trial.index < a.render_count
                && !trace.scenes.is_empty()
            {
                let file = dir.join(format!("trial_{:03}.gif", trial.index));
                let obstacles: Vec<_> = trial.obstacle.into_iter().collect();
                write_gif(
                    &PushTParams::default(),
                    goal,
                    &obstacles,
                    &trace.scenes,
                    &file,
                )
                .with_context(|| format!("cannot write {}", file.display()))?;
            }
            let timing = TrialTiming {
                trial: trial.index,
                wall_s: trace.wall_s,
                late_calls: period
                    .map(|p| late_calls(&trace.replans, p))
                    .unwrap_or_default(),
                replans: trace.replans,
            };
            append_jsonl(&timing_path, &timing)?;
            append_jsonl(&results_path, &record)?;
            timings.push(timing);
            done.push(record);
        }
    }
    bar.finish_and_clear();
    done.sort_by_key(|r| r.trial);
    let score = PushTScore::of(&done, PushTParams::default().success_threshold);
    let mut summary = json!({
        "task": "pusht",
        "method": a.method,
        "obstacles": a.obstacles,
        "env_seeds": a.env_seeds,
        "seed": a.seed,
        "trials": score.trials,
        "successes": score.successes,
        "failures": {"obstacle": score.obstacle, "timeout": score.timeout},
        "mean_max_coverage": score.mean_max_coverage,
        "mean_max_reward": score.mean_max_reward,
        "mean_steps": score.mean_steps,
        "policy": a.policy.display().to_string(),
    });
    super::run_dir::note_results_on_disk(&mut summary, on_disk.len(), a.trials);
    super::run_dir::note_realtime(&mut summary, &timings, period);
    let timing = write_summaries(&out, &summary, &timings)?;
    eprintln!(
        "{}/{} successes, mean max coverage {:.3} (mean max reward {:.3}); {:.1} s of trials; results in {}",
        score.successes,
        score.trials,
        score.mean_max_coverage,
        score.mean_max_reward,
        timing.total_s,
        out.display()
    );
    Ok(summary)
}
