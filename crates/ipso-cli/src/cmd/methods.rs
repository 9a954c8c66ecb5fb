//! The settings of the methods (IPSO, Planner, PHR, Guided) of a task as one TOML file
//! (`--methods FILE`; every key optional — what it leaves out keeps the task's defaults —
//! unknown keys rejected), with command-line overrides for the knobs a sensitivity sweep
//! varies.

use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_steer::guided::GuidedConfig;
use ipso_steer::ipso::{IpsoConfig, SamplePick};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Settings of every method of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MethodSettings {
    /// Margin of the smooth obstacle penalty shared by the planners (task units: maze cells,
    /// PushT pixels).
    pub margin: f64,
    /// Extra clearance the planners' G demands (task units): the obstacle as IPSO, PHR and the
    /// planner see it is grown by this much, a buffer against the planning model's error
    /// (maze: added to the agent radius of G's contact test; PushT: to the obstacle's radius,
    /// for G and the margin term). 0 (default): off,
    /// G is the true obstacle. Not written when 0, so earlier runs still resume.
    #[serde(skip_serializing_if = "ipso_steer::is_zero_f64")]
    pub safety: f64,
    /// PushT: G (and its margin term) also checks the agent disc along its path between
    /// predicted steps (the segment joining them), as the maze's G does and as the
    /// environment, which checks contact after every physics substep, sees it; false
    /// (default): at the predicted steps only. The maze refuses it (its G is swept already).
    /// Not written when off.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub swept_agent: bool,
    /// PushT: extra clearance G (and its margin term) demands of the predicted T only, px, on
    /// top of `safety`, capped at the block's current clearance (a block already nearer may
    /// stay, not come closer) — the agent's predicted path is exact with the shipped keypoint
    /// models (`exact_agent`), the block's is not. 0 (default): off; not written when 0. The
    /// maze refuses it (its agent is the only body).
    #[serde(skip_serializing_if = "ipso_steer::is_zero_f64")]
    pub block_safety: f64,
    /// Policy samples PHR ranks.
    pub phr_samples: usize,
    /// IPSO and the planner baseline.
    pub ipso: IpsoConfig,
    /// Classifier guidance.
    pub guided: GuidedConfig,
}

impl Default for MethodSettings {
    fn default() -> Self {
        Self::maze()
    }
}

/// Which task's defaults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// The 2-D maze (cells; actions are displacements).
    Maze,
    /// PushT (pixels; actions are agent targets).
    PushT,
}

impl MethodSettings {
    /// The maze's defaults.
    pub fn maze() -> Self {
        Self {
            margin: 0.3,
            safety: 0.0,
            swept_agent: false,
            block_safety: 0.0,
            phr_samples: 10,
            ipso: IpsoConfig::default(),
            guided: GuidedConfig::default(),
        }
    }

    /// PushT's defaults: pixel margins and proposal speeds typical of the demonstrations.
    pub fn pusht() -> Self {
        Self {
            margin: 10.0,
            safety: 0.0,
            swept_agent: false,
            block_safety: 0.0,
            phr_samples: 10,
            ipso: IpsoConfig::pusht(),
            guided: GuidedConfig {
                margin: 10.0,
                step_size: 1.0,
                ..GuidedConfig::default()
            },
        }
    }

    /// The defaults of `task`.
    pub fn of(task: Task) -> Self {
        match task {
            Task::Maze => Self::maze(),
            Task::PushT => Self::pusht(),
        }
    }
}

/// Lay the keys of `over` onto `base`, table by table.
fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

/// Command-line options choosing the method settings.
#[derive(Args, Debug, Clone, Default)]
pub struct MethodArgs {
    /// TOML file with method settings (keys `margin`, `phr_samples`, `[ipso]`, `[ipso.cem]`,
    /// `[ipso.alignment]`, `[guided]`); defaults for what it leaves out.
    #[arg(long)]
    pub methods: Option<PathBuf>,
    /// Override IPSO's noise level t̂ of the alignment cost (fraction of the training steps).
    #[arg(long, allow_negative_numbers = true)]
    pub t_hat: Option<f64>,
    /// Override IPSO's weight of the alignment cost.
    #[arg(long, allow_negative_numbers = true)]
    pub w_align: Option<f64>,
    /// Override IPSO's `w_goal` (weight of the predicted distance from the task's goal; PushT
    /// only; 0: off).
    #[arg(long, allow_negative_numbers = true)]
    pub w_goal: Option<f64>,
    /// Turn on `swept_agent` (PushT: G checks the agent along its path between predicted
    /// steps).
    #[arg(long)]
    pub swept_agent: bool,
    /// Override IPSO's `sample_pick` (which policy draw a replan checks: first, aligned,
    /// medoid, goal, goal_margin or finish).
    #[arg(long, value_parser = parse_sample_pick)]
    pub sample_pick: Option<SamplePick>,
    /// Override IPSO's `project_level` (proposals pulled towards the policy; 0: off).
    #[arg(long, allow_negative_numbers = true)]
    pub project_level: Option<f64>,
    /// Override IPSO's `project_plan_level` (the plan pulled towards the policy; 0: off).
    #[arg(long, allow_negative_numbers = true)]
    pub project_plan_level: Option<f64>,
    /// Override IPSO's `redirected_samples` (policy samples asked for other goals join the
    /// proposals; 0: off).
    #[arg(long)]
    pub redirected_samples: Option<usize>,
    /// Override IPSO's `commit_replans` (replans that follow a chosen redirected sample's
    /// target; 0: off).
    #[arg(long)]
    pub commit_replans: Option<usize>,
    /// Override IPSO's `action_steps` (steps every IPSO call executes before the next replan;
    /// 0: the policy's own).
    #[arg(long)]
    pub ipso_action_steps: Option<usize>,
    /// Override IPSO's `policy_variants` (random-walk copies of each policy sample join the
    /// proposals; 0: off).
    #[arg(long)]
    pub policy_variants: Option<usize>,
    /// Override IPSO's `variant_std` (per-step spread of those copies, raw units).
    #[arg(long, allow_negative_numbers = true)]
    pub variant_std: Option<f64>,
    /// Override IPSO's `policy_samples` (policy draws per replan: checked, picked from and
    /// proposed to CEM).
    #[arg(long)]
    pub policy_samples: Option<usize>,
}

impl MethodArgs {
    /// The settings: the task's defaults, the file's keys over them, then the overrides,
    /// validated.
    pub fn resolve(&self, task: Task) -> Result<MethodSettings> {
        let mut m = MethodSettings::of(task);
        if let Some(path) = &self.methods {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read the methods file {}", path.display()))?;
            let bad = || format!("{} is not a valid methods file", path.display());
            let over: toml::Value = toml::from_str(&text).with_context(bad)?;
            let mut base = toml::Value::try_from(&m).context("settings serialise")?;
            merge(&mut base, over);
            m = base.try_into().with_context(bad)?;
        }
        if let Some(t) = self.t_hat {
            m.ipso.alignment.noise_level = t;
        }
        if let Some(w) = self.w_align {
            m.ipso.w_align = w;
        }
        if let Some(w) = self.w_goal {
            m.ipso.w_goal = w;
        }
        if self.swept_agent {
            m.swept_agent = true;
        }
        if let Some(k) = self.sample_pick {
            m.ipso.sample_pick = k;
        }
        if let Some(l) = self.project_level {
            m.ipso.project_level = l;
        }
        if let Some(l) = self.project_plan_level {
            m.ipso.project_plan_level = l;
        }
        if let Some(n) = self.redirected_samples {
            m.ipso.redirected_samples = n;
        }
        if let Some(n) = self.commit_replans {
            m.ipso.commit_replans = n;
        }
        if let Some(n) = self.ipso_action_steps {
            m.ipso.action_steps = n;
        }
        if let Some(n) = self.policy_variants {
            m.ipso.policy_variants = n;
        }
        if let Some(v) = self.variant_std {
            m.ipso.variant_std = v;
        }
        if let Some(n) = self.policy_samples {
            m.ipso.policy_samples = n;
        }
        m.validate()?;
        if task == Task::Maze && m.swept_agent {
            bail!("swept_agent: PushT only (the maze's G checks the agent's path already)");
        }
        if task == Task::Maze && m.block_safety != 0.0 {
            bail!("block_safety: PushT only (the maze has no block; use `safety`)");
        }
        if task == Task::PushT
            && m.ipso.redirected_samples > 0
            && m.ipso.redirect_distances == IpsoConfig::default().redirect_distances
        {
            bail!(
                "ipso.redirect_distances: PushT shifts its observations by these distances in \
                 pixels; set them (e.g. [60.0, 120.0]), the default {:?} is in maze cells",
                m.ipso.redirect_distances
            );
        }
        Ok(m)
    }
}

/// A `sample_pick` name as a methods file spells it.
fn parse_sample_pick(s: &str) -> Result<SamplePick, String> {
    SamplePick::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(s))
        .map_err(|_| {
            format!(
                "`{s}` is not a sample pick (first, aligned, medoid, goal, goal_margin, finish)"
            )
        })
}

impl MethodSettings {
    /// Check every setting.
    pub fn validate(&self) -> Result<()> {
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            bail!("margin: must be finite and >= 0");
        }
        if !(self.safety.is_finite() && self.safety >= 0.0) {
            bail!("safety: must be finite and >= 0");
        }
        if !(self.block_safety.is_finite() && self.block_safety >= 0.0) {
            bail!("block_safety: must be finite and >= 0");
        }
        if self.phr_samples == 0 {
            bail!("phr_samples: must be >= 1");
        }
        self.ipso.validate().map_err(anyhow::Error::msg)?;
        self.guided.validate().map_err(anyhow::Error::msg)
    }
}

#[cfg(test)]
mod tests;
