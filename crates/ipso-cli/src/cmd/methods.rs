//! The settings of the methods (IPSO, Planner, PHR, Guided) of a task as one TOML file or
//! named preset (`--methods FILE|PRESET`; every key optional — what it leaves out keeps the
//! task's defaults — unknown keys rejected), with `--set KEY=VALUE` overrides and flags for the
//! two knobs a sensitivity sweep varies (`--t-hat`, `--w-align`). The presets are the named
//! extensions of the paper's method (`configs/methods/*.toml`, built into the binary).

use super::overrides::{self, merge};
use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_steer::guided::GuidedConfig;
use ipso_steer::ipso::IpsoConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The named presets (`--methods NAME`): the paper-literal objective, and the extensions the
/// tables use, as shipped in `configs/methods/`.
pub const PRESETS: [(&str, &str); 7] = [
    (
        "ipso_literal",
        include_str!("../../../../configs/methods/ipso_literal.toml"),
    ),
    (
        "maze_ipso_plus",
        include_str!("../../../../configs/methods/maze_ipso_plus.toml"),
    ),
    (
        "maze_realtime",
        include_str!("../../../../configs/methods/maze_realtime.toml"),
    ),
    (
        "pusht_ipso_plus",
        include_str!("../../../../configs/methods/pusht_ipso_plus.toml"),
    ),
    (
        "pusht_ipso_plus16",
        include_str!("../../../../configs/methods/pusht_ipso_plus16.toml"),
    ),
    (
        "pusht_policy_finish",
        include_str!("../../../../configs/methods/pusht_policy_finish.toml"),
    ),
    (
        "pusht_realtime",
        include_str!("../../../../configs/methods/pusht_realtime.toml"),
    ),
];

/// Settings of every method of a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MethodSettings {
    /// Margin of the smooth obstacle penalty shared by the planners (task units: maze cells,
    /// PushT pixels).
    pub margin: f64,
    /// PushT, an extension: G (and its margin term) also checks the agent disc along its path
    /// between predicted steps, as the environment (which checks contact after every physics
    /// substep) sees it; false (default): at the predicted steps only. The maze refuses it (its
    /// G is swept already).
    pub swept_agent: bool,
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
    /// The maze's defaults; Guided's step size and guided fraction are the best of its sweep
    /// on the tuning seeds (docs/experiments.md, docs/sweeps/guided_maze_large_steps.md).
    pub fn maze() -> Self {
        Self {
            margin: 0.3,
            swept_agent: false,
            phr_samples: 10,
            ipso: IpsoConfig::default(),
            guided: GuidedConfig {
                step_size: 0.2,
                guided_fraction: 0.5,
                ..GuidedConfig::default()
            },
        }
    }

    /// PushT's defaults: pixel margins and proposal speeds typical of the demonstrations;
    /// Guided's step size and guided fraction are the best of its sweep on the tuning seeds
    /// (docs/sweeps/guided_pusht.md, guided_pusht_large_steps.md).
    pub fn pusht() -> Self {
        Self {
            margin: 10.0,
            swept_agent: false,
            phr_samples: 10,
            ipso: IpsoConfig::pusht(),
            guided: GuidedConfig {
                margin: 10.0,
                step_size: 10.0,
                guided_fraction: 0.5,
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

    /// The settings a run of `method` records in its `methods.json`: all of them, except
    /// Guided's for the other methods (only the Guided controller reads them), so a change of
    /// Guided's settings leaves the other methods' runs resumable.
    pub fn record_for(&self, method: &str) -> serde_json::Value {
        let mut v = serde_json::to_value(self).expect("method settings serialise");
        if method != "guided"
            && let Some(map) = v.as_object_mut()
        {
            map.remove("guided");
        }
        v
    }

    /// What these settings use beyond the paper's method, by setting name (empty: none).
    pub fn extensions(&self) -> Vec<&'static str> {
        let mut on = self.ipso.extensions.names();
        if self.swept_agent {
            on.push("swept_agent");
        }
        on
    }
}

/// Command-line options choosing the method settings.
#[derive(Args, Debug, Clone, Default)]
pub struct MethodArgs {
    /// Method settings: a TOML file (keys `margin`, `phr_samples`, `swept_agent`, `[ipso]`,
    /// `[ipso.cem]`, `[ipso.alignment]`, `[ipso.extensions]`, `[guided]`) or a preset name
    /// (ipso_literal, maze_ipso_plus, maze_realtime, pusht_ipso_plus, pusht_ipso_plus16,
    /// pusht_policy_finish, pusht_realtime); defaults for what it leaves out.
    #[arg(long, value_name = "FILE|PRESET")]
    pub methods: Option<String>,
    /// Override a setting by its dotted key, after the file (repeatable), e.g.
    /// `--set ipso.cem.iterations=3`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Override IPSO's noise level t̂ of the alignment cost (fraction of the training steps).
    #[arg(long, allow_negative_numbers = true)]
    pub t_hat: Option<f64>,
    /// Override IPSO's weight of the alignment cost.
    #[arg(long, allow_negative_numbers = true)]
    pub w_align: Option<f64>,
    /// A preset a table column lays over the file, before `--set` and the flags.
    #[arg(skip)]
    pub preset: Option<&'static str>,
}

/// The text and a label of `--methods`: a preset's (by name) or a file's.
fn methods_text(spec: &str) -> Result<(String, String)> {
    if let Some((_, text)) = PRESETS.iter().find(|(name, _)| *name == spec) {
        return Ok((text.to_string(), format!("the preset {spec}")));
    }
    let path = PathBuf::from(spec);
    let text = std::fs::read_to_string(&path).with_context(|| {
        let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
        format!(
            "--methods {spec}: not a preset ({}) and cannot read it as a file",
            names.join(", ")
        )
    })?;
    Ok((text, format!("{} (--methods)", path.display())))
}

impl MethodArgs {
    /// The settings: the task's defaults, the file's (or preset's) keys over them, a column's
    /// preset, the `--set` overrides, then the flags, validated.
    pub fn resolve(&self, task: Task) -> Result<MethodSettings> {
        let mut layers = Vec::new();
        if let Some(spec) = &self.methods {
            layers.push(methods_text(spec)?);
        }
        if let Some(name) = self.preset {
            layers.push(methods_text(name)?);
        }
        self.resolve_layers(task, &layers)
    }

    /// [`Self::resolve`] with the texts of `--methods` and the column's preset given, each
    /// with a label for errors (in that order; `self.methods` and `self.preset` are not read).
    pub fn resolve_layers(
        &self,
        task: Task,
        layers: &[(String, String)],
    ) -> Result<MethodSettings> {
        let mut doc =
            toml::Value::try_from(MethodSettings::of(task)).context("settings serialise")?;
        for (text, label) in layers {
            let over: toml::Value = toml::from_str(text)
                .with_context(|| format!("{label} is not a valid methods file"))?;
            merge(&mut doc, over);
            MethodSettings::deserialize(doc.clone())
                .with_context(|| format!("{label} is not a valid methods file"))?;
        }
        for s in &self.set {
            overrides::apply(&mut doc, &overrides::parse(s)?)?;
            MethodSettings::deserialize(doc.clone()).with_context(|| format!("--set {s}"))?;
        }
        let mut m = MethodSettings::deserialize(doc).context("method settings")?;
        if let Some(t) = self.t_hat {
            m.ipso.alignment.noise_level = t;
            m.ipso
                .alignment
                .validate()
                .map_err(|e| anyhow::anyhow!("--t-hat {t}: {e}"))?;
        }
        if let Some(w) = self.w_align {
            m.ipso.w_align = w;
            if !(w.is_finite() && w >= 0.0) {
                bail!("--w-align {w}: must be finite and >= 0");
            }
        }
        m.validate()?;
        if task == Task::Maze && m.swept_agent {
            bail!("swept_agent: PushT only (the maze's G checks the agent's path already)");
        }
        Ok(m)
    }
}

impl MethodSettings {
    /// Check every setting.
    pub fn validate(&self) -> Result<()> {
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            bail!("margin: must be finite and >= 0");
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
