//! Running one PushT trial in receding horizon: the controller decides a chunk from the last
//! To observations of the policy's input ([`PolicyInput`]: keypoints, or the agent and a
//! rendered frame), the chunk is executed step by step, until success (coverage > 0.95), an
//! obstacle contact, or the step limit (300).
//!
//! The planning state handed to controllers (and through them to dynamics models) is
//! [`ipso_dynamics::pusht::planning_state`]: the last two keypoint observations and the agent's
//! velocity (px/s).

use super::observe::{InputHistory, PolicyInput};
use super::trials::PushTTrial;
use crate::maze::ReplanTime;
use crate::seeds::trial_rng;
use ipso_dynamics::pusht::data::RecordedEpisode;
use ipso_dynamics::pusht::planning_state;
use ipso_envs::Violation;
use ipso_envs::pusht::keypoints::keypoint_obs;
use ipso_envs::pusht::{Obstacle, Pose, PushT};
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::time::Instant;

/// How to run trials.
#[derive(Debug, Clone, PartialEq)]
pub struct PushTRunOptions {
    /// Observation steps To of the policy.
    pub obs_steps: usize,
    /// What the policy observes per step ([`PolicyInput::for_policy`]).
    pub input: PolicyInput,
    /// Run seed (each trial derives its own generator from it).
    pub seed: u64,
    /// Keep every step's scene for a GIF.
    pub keep_scenes: bool,
}

/// One line of a PushT results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PushTTrialRecord {
    /// Trial index.
    pub trial: usize,
    /// Method name.
    pub method: String,
    /// Reset seed.
    pub env_seed: u32,
    /// The obstacle present, if any.
    pub obstacle: Option<Obstacle>,
    /// Coverage > 0.95 reached without touching the obstacle.
    pub success: bool,
    /// `obstacle` or `timeout` when not successful.
    pub reason: Option<String>,
    /// After an obstacle contact: which bodies touched it (`agent`, `block` or `both`).
    /// Absent otherwise, and in results written before it was recorded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub contact: Option<String>,
    /// Environment steps taken.
    pub steps: usize,
    /// Controller calls.
    pub replans: usize,
    /// Controller calls in which the planner chose the actions.
    pub planner_calls: usize,
    /// Highest coverage during the trial.
    pub max_coverage: f64,
    /// Coverage at the end.
    pub final_coverage: f64,
}

/// What a GIF frame needs of a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneState {
    /// Agent position.
    pub agent: [f64; 2],
    /// Block pose.
    pub block: Pose,
    /// The action being executed.
    pub action: Option<[f64; 2]>,
}

/// What a trial leaves besides its record.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PushTTrace {
    /// Wall time of the trial, seconds.
    pub wall_s: f64,
    /// Every controller call.
    pub replans: Vec<ReplanTime>,
    /// Every step's scene (when kept), the reset state first.
    pub scenes: Vec<SceneState>,
}

/// What a PushT trial does as it runs, told to the observer of [`run_pusht_trial_observed`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PushTEvent {
    /// A controller call ended.
    Call {
        /// Call index, from 0.
        index: usize,
        /// Seconds the call took.
        wall_s: f64,
        /// True when the planner (CEM) chose the actions.
        planned: bool,
    },
    /// An environment step ended in `scene` with `coverage`; `index` counts steps from 1.
    Step {
        /// Steps taken so far.
        index: usize,
        /// The scene after the step (the executed action included).
        scene: SceneState,
        /// Coverage of the goal after the step.
        coverage: f64,
    },
}

/// Run one trial with `controller` (the trial's obstacle is placed in `env`).
pub fn run_pusht_trial(
    env: &mut PushT,
    trial: &PushTTrial,
    controller: &mut dyn Controller,
    opts: &PushTRunOptions,
) -> Result<(PushTTrialRecord, PushTTrace), PolicyError> {
    let run = run_pusht_trial_observed(env, trial, controller, opts, &mut |_| {
        ControlFlow::Continue(())
    })?;
    run.ok_or_else(|| PolicyError::Config("trial stopped without an observer".to_string()))
}

/// [`run_pusht_trial`] with an observer told of every controller call and step as it happens;
/// the observer stops the trial by returning `Break` (then `Ok(None)`). An observer that never
/// breaks leaves the trial exactly as `run_pusht_trial` runs it.
pub fn run_pusht_trial_observed(
    env: &mut PushT,
    trial: &PushTTrial,
    controller: &mut dyn Controller,
    opts: &PushTRunOptions,
    observe: &mut dyn FnMut(PushTEvent) -> ControlFlow<()>,
) -> Result<Option<(PushTTrialRecord, PushTTrace)>, PolicyError> {
    let started = Instant::now();
    let bad = |e: ipso_envs::pusht::PushTError| PolicyError::Config(e.to_string());
    env.set_obstacles(trial.obstacle.into_iter().collect());
    let obs0 = env.try_reset(trial.env_seed as u64).map_err(bad)?;
    let mut rng = trial_rng(opts.seed ^ 0x9e57, trial.index);
    let to = opts.obs_steps.max(1);
    let mut history: Vec<Vec<f64>> = vec![obs0.keypoints.to_vec(); to.max(2)];
    let mut seen = InputHistory::new(opts.input, to, &obs0, env);
    let mut trace = PushTTrace::default();
    let scene = |env: &PushT, action| SceneState {
        agent: env.agent().0,
        block: env.block_pose(),
        action,
    };
    if opts.keep_scenes {
        trace.scenes.push(scene(env, None));
    }
    let (mut replans, mut planner_calls) = (0usize, 0usize);
    let mut max_cov = obs0.coverage;
    let mut cov = obs0.coverage;
    let mut outcome: Option<Option<Violation>> = None;
    let mut contact = None;
    while outcome.is_none() && !env.truncated() {
        let n = history.len();
        let state = planning_state(&history[n - 2], &history[n - 1], env.agent().1);
        let call = Instant::now();
        let decision = controller.decide(Context {
            obs_history: seen.states(),
            frames: seen.frames(),
            plan_state: &state,
            rng: &mut rng,
        })?;
        let wall_s = call.elapsed().as_secs_f64();
        trace.replans.push(ReplanTime {
            wall_s,
            planned: decision.planned,
        });
        let event = PushTEvent::Call {
            index: replans,
            wall_s,
            planned: decision.planned,
        };
        if observe(event).is_break() {
            return Ok(None);
        }
        replans += 1;
        planner_calls += usize::from(decision.planned);
        for a in decision.actions.chunks_exact(2) {
            let action = [a[0] as f64, a[1] as f64];
            let step = env.try_step(action).map_err(bad)?;
            cov = step.obs.coverage;
            max_cov = max_cov.max(cov);
            history.remove(0);
            history.push(step.obs.keypoints.to_vec());
            seen.push(&step.obs, env);
            if opts.keep_scenes {
                trace.scenes.push(scene(env, Some(action)));
            }
            let event = PushTEvent::Step {
                index: env.steps(),
                scene: scene(env, Some(action)),
                coverage: cov,
            };
            if observe(event).is_break() {
                return Ok(None);
            }
            if step.violation.is_some() {
                contact = env.last_contact().map(|c| c.name().to_string());
                outcome = Some(step.violation);
                break;
            }
            if step.success {
                outcome = Some(None);
                break;
            }
            if env.truncated() {
                break;
            }
        }
    }
    let (success, reason) = match outcome {
        Some(None) => (true, None),
        Some(Some(v)) => (false, Some(format!("{v:?}").to_lowercase())),
        None => (false, Some("timeout".to_string())),
    };
    let record = PushTTrialRecord {
        trial: trial.index,
        method: controller.name().to_string(),
        env_seed: trial.env_seed,
        obstacle: trial.obstacle,
        success,
        reason,
        contact,
        steps: env.steps(),
        replans,
        planner_calls,
        max_coverage: max_cov,
        final_coverage: cov,
    };
    trace.wall_s = started.elapsed().as_secs_f64();
    Ok(Some((record, trace)))
}

/// A trial as a line of an episodes file (dynamics training data, or a policy's own successful
/// rollouts for its training): the keypoint observation of every kept scene, the action each
/// scene after the first was reached by (empty without kept scenes), and the trial's outcome.
pub fn recorded_episode(record: &PushTTrialRecord, scenes: &[SceneState]) -> RecordedEpisode {
    let obs = scenes
        .iter()
        .map(|s| keypoint_obs(&s.block, s.agent).map(|v| v as f32))
        .collect();
    let actions = scenes
        .iter()
        .skip(1)
        .filter_map(|s| s.action.map(|a| [a[0] as f32, a[1] as f32]))
        .collect();
    RecordedEpisode {
        trial: record.trial,
        env_seed: record.env_seed,
        obs,
        actions,
        success: Some(record.success),
    }
}

impl crate::results::TrialLine for PushTTrialRecord {
    fn trial(&self) -> usize {
        self.trial
    }
}
