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
    #[arg(long)]
    pub t_hat: Option<f64>,
    /// Override IPSO's weight of the alignment cost.
    #[arg(long)]
    pub w_align: Option<f64>,
    /// Override IPSO's `w_goal` (weight of the predicted distance from the task's goal; PushT
    /// only; 0: off).
    #[arg(long)]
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
    #[arg(long)]
    pub project_level: Option<f64>,
    /// Override IPSO's `project_plan_level` (the plan pulled towards the policy; 0: off).
    #[arg(long)]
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
    #[arg(long)]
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
mod tests {
    use super::*;

    #[test]
    fn files_and_overrides_resolve_and_bad_values_are_named() {
        let dir = std::env::temp_dir().join(format!("ipso-methods-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.toml");
        std::fs::write(
            &good,
            "phr_samples = 4\nsafety = 5.0\n[ipso]\nw_align = 20.0\nsample_pick = \"medoid\"\nfree_draws = true\nswitch_steps = 6\n[ipso.cem]\niterations = 3\nlocal_std = 0.02\n",
        )
        .unwrap();
        let args = MethodArgs {
            methods: Some(good),
            t_hat: Some(0.05),
            project_level: Some(0.4),
            redirected_samples: Some(16),
            commit_replans: Some(3),
            ipso_action_steps: Some(4),
            w_goal: Some(0.01),
            sample_pick: Some(parse_sample_pick("goal").unwrap()),
            policy_samples: Some(16),
            ..Default::default()
        };
        let m = args.resolve(Task::Maze).unwrap();
        assert_eq!((m.phr_samples, m.safety), (4, 5.0));
        assert_eq!(m.ipso.sample_pick, SamplePick::Goal, "the override wins");
        assert!(
            parse_sample_pick("best")
                .unwrap_err()
                .contains("first, aligned")
        );
        assert_eq!((m.ipso.free_draws, m.ipso.switch_steps), (true, 6));
        assert_eq!(m.ipso.w_align, 20.0);
        assert_eq!((m.ipso.cem.iterations, m.ipso.cem.local_std), (3, 0.02));
        assert_eq!(m.ipso.cem.population, 256, "unset keys keep their defaults");
        assert_eq!(m.ipso.alignment.noise_level, 0.05);
        assert_eq!(
            (m.ipso.project_level, m.ipso.project_plan_level),
            (0.4, 0.0)
        );
        assert_eq!((m.ipso.redirected_samples, m.ipso.commit_replans), (16, 3));
        assert_eq!(m.ipso.action_steps, 4);
        assert_eq!(m.ipso.w_goal, 0.01);
        assert_eq!(m.ipso.policy_samples, 16, "default 8");
        // PushT's redirects need distances in pixels, not the maze's default cells.
        let cells = MethodArgs {
            redirected_samples: Some(8),
            ..Default::default()
        };
        let err = cells.resolve(Task::PushT).unwrap_err().to_string();
        assert!(err.contains("ipso.redirect_distances"), "{err}");
        assert!(cells.resolve(Task::Maze).is_ok());
        // The swept agent check is PushT's: the maze's G is swept already.
        let swept = dir.join("swept.toml");
        std::fs::write(&swept, "swept_agent = true\n").unwrap();
        let swept = MethodArgs {
            methods: Some(swept),
            ..Default::default()
        };
        assert!(swept.resolve(Task::PushT).unwrap().swept_agent);
        let err = swept.resolve(Task::Maze).unwrap_err().to_string();
        assert!(err.contains("swept_agent"), "{err}");
        // So is the block safety; a negative one is refused.
        for (text, task, want) in [
            ("block_safety = 4.0\n", Task::PushT, None),
            ("block_safety = 4.0\n", Task::Maze, Some("PushT only")),
            ("block_safety = -1.0\n", Task::PushT, Some(">= 0")),
        ] {
            let f = dir.join("block.toml");
            std::fs::write(&f, text).unwrap();
            let got = MethodArgs {
                methods: Some(f),
                ..Default::default()
            }
            .resolve(task);
            match want {
                None => assert_eq!(got.unwrap().block_safety, 4.0),
                Some(w) => {
                    let err = got.unwrap_err().to_string();
                    assert!(err.contains("block_safety") && err.contains(w), "{err}");
                }
            }
        }
        // Another task keeps its own defaults under the same file.
        let p = MethodArgs {
            methods: args.methods.clone(),
            ..Default::default()
        }
        .resolve(Task::PushT)
        .unwrap();
        assert_eq!((p.margin, p.ipso.w_align), (10.0, 20.0));
        assert_eq!(p.ipso.sample_pick, SamplePick::Medoid, "the file's pick");
        assert_eq!(p.ipso.speeds, [8.0, 15.0]);
        for (text, needle) in [
            ("[ipso]\nw_algin = 1.0\n", "w_algin"),
            ("[ipso.cem]\nelites = 0\n", "cem.elites"),
            ("[ipso.cem]\nlocal_std = -0.1\n", "cem.local_std"),
            ("[ipso.alignment]\nnoise_level = 2.0\n", "noise_level"),
            ("[ipso]\nproject_level = 1.5\n", "ipso.project_level"),
            ("safety = -1.0\n", "safety"),
            ("[ipso]\npolicy_variants = 4\n", "ipso.variant_std"),
            ("[ipso]\nsample_pick = \"best\"\n", "sample_pick"),
            (
                "[ipso]\nproject_plan_level = -0.1\n",
                "ipso.project_plan_level",
            ),
            (
                "[ipso]\nredirect_distances = [0.0]\n",
                "ipso.redirect_distances",
            ),
        ] {
            let p = dir.join("bad.toml");
            std::fs::write(&p, text).unwrap();
            let err = MethodArgs {
                methods: Some(p),
                ..Default::default()
            }
            .resolve(Task::Maze)
            .unwrap_err();
            assert!(format!("{err:#}").contains(needle), "{err:#}");
        }
        let err = MethodArgs {
            t_hat: Some(0.0),
            ..Default::default()
        }
        .resolve(Task::Maze)
        .unwrap_err();
        assert!(format!("{err:#}").contains("noise_level"), "{err:#}");
    }

    #[test]
    fn options_left_off_are_not_written() {
        // Records of runs made before these options existed must still match.
        let text = toml::to_string(&MethodSettings::pusht()).unwrap();
        for key in [
            "safety",
            "sample_pick",
            "free_draws",
            "switch_steps",
            "lazy_draws",
        ] {
            assert!(!text.contains(key), "{key} in {text}");
        }
        let on = MethodSettings {
            safety: 5.0,
            ..MethodSettings::pusht()
        };
        assert!(toml::to_string(&on).unwrap().contains("safety = 5.0"));
    }
}
