//! Running one maze trial in receding horizon: the controller decides a chunk from the last
//! To observations, the chunk is executed step by step, repeat until success, violation or the
//! step limit.

use super::trials::{MazeTrial, trial_rng};
use ipso_envs::maze::{MazeEnv, Point};
use ipso_envs::{Env, Violation};
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller};
use serde::{Deserialize, Serialize};
use std::ops::ControlFlow;
use std::time::Instant;

/// How to run trials.
#[derive(Debug, Clone, PartialEq)]
pub struct MazeRunOptions {
    /// Observation steps To of the policy (history length).
    pub obs_steps: usize,
    /// Run seed (each trial derives its own generator from it).
    pub seed: u64,
    /// Keep the sampled sequences of every k-th replan for pictures (0: none).
    pub keep_samples_every: usize,
}

/// One line of the results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Trial index.
    pub trial: usize,
    /// Method name.
    pub method: String,
    /// Start cell (row, col).
    pub start: (usize, usize),
    /// Goal cell (row, col).
    pub goal: (usize, usize),
    /// Obstacle cells present during the trial.
    pub obstacles: Vec<(usize, usize)>,
    /// Goal reached without violation.
    pub success: bool,
    /// `obstacle`, `wall` or `timeout` when not successful.
    pub reason: Option<String>,
    /// Environment steps taken.
    pub steps: usize,
    /// Controller calls.
    pub replans: usize,
    /// Controller calls in which the planner chose the actions.
    pub planner_calls: usize,
    /// Whether the obstacle lies on the policy's unobstructed predicted path (set by the
    /// protocol that placed it; None without an obstacle).
    pub blocks_policy: Option<bool>,
}

/// What a trial leaves besides its record: its wall time (kept out of the record so that the
/// same seed gives byte-identical results) and what pictures need.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TrialTrace {
    /// Wall time of the trial, seconds.
    pub wall_s: f64,
    /// Executed path, start included.
    pub path: Vec<Point>,
    /// Kept sampled sequences as positions, each starting at the agent's position then.
    pub samples: Vec<Vec<Point>>,
    /// Wall time of every controller call, seconds, with whether the planner ran in it.
    pub replans: Vec<ReplanTime>,
}

/// Wall time of one controller call.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReplanTime {
    /// Seconds the call took.
    pub wall_s: f64,
    /// True when the planner (CEM) chose the actions in this call.
    pub planned: bool,
}

/// Positions of a displacement sequence's executed part onward, from `pos`.
fn sample_positions(seq: &[f32], from_step: usize, pos: Point) -> Vec<Point> {
    let mut p = pos;
    let mut out = vec![p];
    for a in seq.chunks_exact(2).skip(from_step) {
        p = [p[0] + a[0] as f64, p[1] + a[1] as f64];
        out.push(p);
    }
    out
}

/// What a trial does as it runs, reported to the observer of [`run_maze_trial_observed`].
#[derive(Debug, Clone, PartialEq)]
pub enum MazeEvent {
    /// A controller call ended: its index, wall time, whether it planned, and the position it
    /// decided from.
    Call {
        /// Call index, from 0.
        index: usize,
        /// Seconds the call took.
        wall_s: f64,
        /// True when the planner (CEM) chose the actions.
        planned: bool,
        /// The agent's position when the call began (cells).
        pos: Point,
        /// When it planned: CEM's elite sequences as positions from `pos` (lowest cost first).
        elites: Vec<Vec<Point>>,
    },
    /// An environment step ended at `pos` (cells); `index` counts steps from 1.
    Step {
        /// Steps taken so far.
        index: usize,
        /// The agent's position after the step (cells).
        pos: Point,
    },
}

/// Run one trial with `controller` in `env` (its obstacles are kept; start and goal are set
/// from the trial).
pub fn run_maze_trial(
    env: &mut MazeEnv,
    trial: &MazeTrial,
    controller: &mut dyn Controller,
    opts: &MazeRunOptions,
) -> Result<(TrialRecord, TrialTrace), PolicyError> {
    let run = run_maze_trial_observed(env, trial, controller, opts, &mut |_| {
        ControlFlow::Continue(())
    })?;
    run.ok_or_else(|| PolicyError::Config("trial stopped without an observer".to_string()))
}

/// [`run_maze_trial`] with an observer told of every controller call and step as it happens;
/// the observer stops the trial by returning `Break` (then `Ok(None)`). An observer that
/// never breaks leaves the trial exactly as `run_maze_trial` runs it.
pub fn run_maze_trial_observed(
    env: &mut MazeEnv,
    trial: &MazeTrial,
    controller: &mut dyn Controller,
    opts: &MazeRunOptions,
    observe: &mut dyn FnMut(MazeEvent) -> ControlFlow<()>,
) -> Result<Option<(TrialRecord, TrialTrace)>, PolicyError> {
    let started = Instant::now();
    let obstacles = env.obstacles().cells().to_vec();
    let obs0 = env
        .reset_to_cells(trial.start, trial.goal)
        .map_err(|e| PolicyError::Config(e.to_string()))?;
    for &c in &obstacles {
        env.add_obstacle(c)
            .map_err(|e| PolicyError::Config(e.to_string()))?;
    }
    let mut rng = trial_rng(opts.seed ^ 0xa11ce, trial.index);
    let mut history: Vec<[f32; 4]> = vec![obs0.to_f32(); opts.obs_steps];
    let (mut replans, mut planner_calls) = (0usize, 0usize);
    let mut trace = TrialTrace::default();
    let mut outcome: Option<Option<Violation>> = None;
    while outcome.is_none() && env.steps() < env.max_steps() {
        let flat: Vec<f32> = history.iter().flatten().copied().collect();
        let pos = env.obs().pos;
        let call = Instant::now();
        let decision = controller.decide(Context {
            obs_history: &flat,
            frames: None,
            plan_state: &pos,
            rng: &mut rng,
        })?;
        let wall_s = call.elapsed().as_secs_f64();
        trace.replans.push(ReplanTime {
            wall_s,
            planned: decision.planned,
        });
        let event = MazeEvent::Call {
            index: replans,
            wall_s,
            planned: decision.planned,
            pos,
            elites: controller
                .elites()
                .iter()
                .map(|s| sample_positions(s, opts.obs_steps - 1, pos))
                .collect(),
        };
        if observe(event).is_break() {
            return Ok(None);
        }
        if opts.keep_samples_every > 0 && replans.is_multiple_of(opts.keep_samples_every) {
            for s in &decision.samples {
                trace
                    .samples
                    .push(sample_positions(s, opts.obs_steps - 1, pos));
            }
        }
        replans += 1;
        planner_calls += usize::from(decision.planned);
        for a in decision.actions.chunks_exact(2) {
            let step = env.step(&[a[0] as f64, a[1] as f64]);
            history.remove(0);
            history.push(step.obs.to_f32());
            let event = MazeEvent::Step {
                index: env.steps(),
                pos: env.obs().pos,
            };
            if observe(event).is_break() {
                return Ok(None);
            }
            if step.violation.is_some() {
                outcome = Some(step.violation);
                break;
            }
            if step.success {
                outcome = Some(None);
                break;
            }
            if env.steps() >= env.max_steps() {
                break;
            }
        }
    }
    trace.path = env.trajectory().to_vec();
    let (success, reason) = match outcome {
        Some(None) => (true, None),
        Some(Some(Violation::Obstacle)) => (false, Some("obstacle".to_string())),
        Some(Some(Violation::Wall)) => (false, Some("wall".to_string())),
        None => (false, Some("timeout".to_string())),
    };
    let record = TrialRecord {
        trial: trial.index,
        method: controller.name().to_string(),
        start: trial.start,
        goal: trial.goal,
        obstacles,
        success,
        reason,
        steps: env.steps(),
        replans,
        planner_calls,
        blocks_policy: None,
    };
    trace.wall_s = started.elapsed().as_secs_f64();
    Ok(Some((record, trace)))
}

/// One line of `timing.jsonl`: a trial's wall time and its controller calls.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialTiming {
    /// Trial index.
    pub trial: usize,
    /// Wall time of the whole trial, seconds.
    pub wall_s: f64,
    /// Every controller call of the trial.
    pub replans: Vec<ReplanTime>,
    /// With `--realtime`: the calls (indices into `replans`) that ran past the control period.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub late_calls: Vec<usize>,
}

/// One line of `paths.jsonl`: a trial's executed path (for pictures made after the run).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialPath {
    /// Trial index.
    pub trial: usize,
    /// Executed positions, start included.
    pub path: Vec<Point>,
}

impl crate::results::TrialLine for TrialRecord {
    fn trial(&self) -> usize {
        self.trial
    }
}

impl crate::results::TrialLine for TrialTiming {
    fn trial(&self) -> usize {
        self.trial
    }
}

impl crate::results::TrialLine for TrialPath {
    fn trial(&self) -> usize {
        self.trial
    }
}
