//! The settings of the maze methods (IPSO, Planner, PHR, Guided) as one TOML file
//! (`--methods FILE`; every key optional, unknown keys rejected), with command-line overrides
//! for the knobs a sensitivity sweep varies.

use anyhow::{Context, Result, bail};
use clap::Args;
use ipso_steer::guided::GuidedConfig;
use ipso_steer::ipso::IpsoConfig;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Settings of every maze method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MazeMethods {
    /// Margin (cells) of the smooth obstacle penalty shared by the planners.
    pub margin: f64,
    /// Policy samples PHR ranks.
    pub phr_samples: usize,
    /// IPSO and the planner baseline.
    pub ipso: IpsoConfig,
    /// Classifier guidance.
    pub guided: GuidedConfig,
}

impl Default for MazeMethods {
    fn default() -> Self {
        Self {
            margin: 0.3,
            phr_samples: 10,
            ipso: IpsoConfig::default(),
            guided: GuidedConfig::default(),
        }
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
}

impl MethodArgs {
    /// The settings: the file (or defaults), then the overrides, validated.
    pub fn resolve(&self) -> Result<MazeMethods> {
        let mut m = match &self.methods {
            Some(path) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read the methods file {}", path.display()))?;
                toml::from_str(&text)
                    .with_context(|| format!("{} is not a valid methods file", path.display()))?
            }
            None => MazeMethods::default(),
        };
        if let Some(t) = self.t_hat {
            m.ipso.alignment.noise_level = t;
        }
        if let Some(w) = self.w_align {
            m.ipso.w_align = w;
        }
        m.validate()?;
        Ok(m)
    }
}

impl MazeMethods {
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
mod tests {
    use super::*;

    #[test]
    fn files_and_overrides_resolve_and_bad_values_are_named() {
        let dir = std::env::temp_dir().join(format!("ipso-methods-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let good = dir.join("good.toml");
        std::fs::write(
            &good,
            "phr_samples = 4\n[ipso]\nw_align = 20.0\n[ipso.cem]\niterations = 3\n",
        )
        .unwrap();
        let args = MethodArgs {
            methods: Some(good),
            t_hat: Some(0.05),
            w_align: None,
        };
        let m = args.resolve().unwrap();
        assert_eq!(m.phr_samples, 4);
        assert_eq!(m.ipso.w_align, 20.0);
        assert_eq!(m.ipso.cem.iterations, 3);
        assert_eq!(m.ipso.cem.population, 256, "unset keys keep their defaults");
        assert_eq!(m.ipso.alignment.noise_level, 0.05);
        for (text, needle) in [
            ("[ipso]\nw_algin = 1.0\n", "w_algin"),
            ("[ipso.cem]\nelites = 0\n", "cem.elites"),
            ("[ipso.alignment]\nnoise_level = 2.0\n", "noise_level"),
        ] {
            let p = dir.join("bad.toml");
            std::fs::write(&p, text).unwrap();
            let err = MethodArgs {
                methods: Some(p),
                ..Default::default()
            }
            .resolve()
            .unwrap_err();
            assert!(format!("{err:#}").contains(needle), "{err:#}");
        }
        let err = MethodArgs {
            t_hat: Some(0.0),
            ..Default::default()
        }
        .resolve()
        .unwrap_err();
        assert!(format!("{err:#}").contains("noise_level"), "{err:#}");
    }
}
