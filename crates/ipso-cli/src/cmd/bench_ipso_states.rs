//! The planning states `ipso bench ipso` times: replans recorded from IPSO trials (the
//! observation history, the planning state and the obstacles of every call in which IPSO
//! planned), stored as one JSON file per task (`bench/states/maze.json`, `pusht.json`), and the
//! recorder that makes them (`ipso bench ipso --record N`).

use anyhow::{Context as _, Result, bail};
use ipso_policy::error::PolicyError;
use ipso_steer::controller::{Context, Controller, Decision};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Format of the states file.
pub const STATES_FORMAT: u32 = 1;

/// One recorded replan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordedState {
    /// Trial it came from.
    pub trial: usize,
    /// Controller call index within the trial.
    pub call: usize,
    /// Raw observation history (To · obs_dim).
    pub obs_history: Vec<f32>,
    /// The planning state.
    pub plan_state: Vec<f64>,
    /// The trial's obstacles: maze cells `[row, col]` or PushT discs `{center, radius}`.
    pub obstacles: serde_json::Value,
}

/// A states file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatesFile {
    /// [`STATES_FORMAT`].
    pub format: u32,
    /// `maze` or `pusht`.
    pub task: String,
    /// The command that recorded it.
    pub recorded_with: String,
    /// The replans.
    pub states: Vec<RecordedState>,
}

impl StatesFile {
    /// Read and check a states file for `task`.
    pub fn read(path: &Path, task: &str) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the states file {}", path.display()))?;
        let f: StatesFile = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a states file", path.display()))?;
        if f.format != STATES_FORMAT {
            bail!(
                "{}: states format {} (this build reads {STATES_FORMAT})",
                path.display(),
                f.format
            );
        }
        if f.task != task {
            bail!(
                "{} holds {} states, not {task}; record them with `ipso bench ipso --task {task} \
                 --record N --states FILE`",
                path.display(),
                f.task
            );
        }
        if f.states.is_empty() {
            bail!("{} holds no states", path.display());
        }
        Ok(f)
    }
}

/// A controller that passes every call to `inner` and keeps the context of each call in which
/// the planner ran.
pub struct Recorder<'c> {
    /// The controller recorded.
    pub inner: &'c mut dyn Controller,
    /// Trial index written with each state.
    pub trial: usize,
    /// The trial's obstacles.
    pub obstacles: serde_json::Value,
    /// Calls seen so far.
    pub calls: usize,
    /// The states kept.
    pub kept: Vec<RecordedState>,
}

impl Controller for Recorder<'_> {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let (obs, state) = (ctx.obs_history.to_vec(), ctx.plan_state.to_vec());
        let d = self.inner.decide(ctx)?;
        if d.planned {
            self.kept.push(RecordedState {
                trial: self.trial,
                call: self.calls,
                obs_history: obs,
                plan_state: state,
                obstacles: self.obstacles.clone(),
            });
        }
        self.calls += 1;
        Ok(d)
    }
}
