//! The settings of IPSO and of the planner baseline ([`IpsoConfig`]): the reference method's
//! weights, alignment cost, CEM and proposals, with the named extensions beside them
//! ([`crate::extensions::Extensions`], all off by default), and their checks.

use crate::alignment::AlignmentConfig;
use crate::cem::CemConfig;
use crate::extensions::Extensions;
use serde::{Deserialize, Serialize};

/// Settings of IPSO (and of the planner baseline, which ignores the alignment part). The
/// defaults are the reference method on the maze; [`IpsoConfig::pusht`] gives PushT's units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IpsoConfig {
    /// Switch threshold g on Σ G of the policy's sample (0: any predicted violation).
    pub threshold: f64,
    /// Weight of C_π.
    pub w_align: f64,
    /// Weight of G (predicted obstacle steps).
    pub w_env: f64,
    /// Weight of the smooth obstacle-margin penalty Σ relu(margin − sdf), which gives CEM a
    /// slope towards clearance where the indicator G is flat.
    pub w_margin: f64,
    /// The alignment cost C_π.
    pub alignment: AlignmentConfig,
    /// CEM.
    pub cem: CemConfig,
    /// Radial proposals.
    pub proposals: usize,
    /// Speeds of the radial proposals (raw units per step).
    pub speeds: Vec<f64>,
    /// Noise rounds applied to the proposals.
    pub noise_rounds: usize,
    /// Per-step noise of a round (raw units).
    pub noise_std: f64,
    /// Policy draws per replan: the first is checked (and executed when predicted free), all
    /// of them join CEM's proposals.
    pub policy_samples: usize,
    /// What goes beyond the reference method (all off by default).
    pub extensions: Extensions,
}

impl Default for IpsoConfig {
    fn default() -> Self {
        Self {
            threshold: 0.0,
            w_align: 1.0,
            w_env: 10.0,
            w_margin: 1.0,
            alignment: AlignmentConfig::default(),
            cem: CemConfig::default(),
            proposals: 64,
            speeds: vec![0.1, 0.15],
            noise_rounds: 3,
            noise_std: 0.03,
            policy_samples: 8,
            extensions: Extensions::default(),
        }
    }
}

impl IpsoConfig {
    /// PushT's defaults: pixel proposal speeds and noise typical of the demonstrations, and a
    /// small weight on the pixel margin penalty.
    pub fn pusht() -> Self {
        Self {
            w_margin: 0.1,
            speeds: vec![8.0, 15.0],
            noise_std: 3.0,
            ..Self::default()
        }
    }

    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        use crate::check;
        let weight = |v: f64| v.is_finite() && v >= 0.0;
        check(
            self.threshold.is_finite(),
            "ipso.threshold",
            "must be finite",
        )?;
        for (name, w) in [
            ("ipso.w_align", self.w_align),
            ("ipso.w_env", self.w_env),
            ("ipso.w_margin", self.w_margin),
        ] {
            check(weight(w), name, "must be finite and >= 0")?;
        }
        check(
            !self.speeds.is_empty() && self.speeds.iter().all(|&s| s.is_finite() && s > 0.0),
            "ipso.speeds",
            "need at least one finite speed > 0",
        )?;
        check(
            self.noise_std.is_finite() && self.noise_std >= 0.0,
            "ipso.noise_std",
            "must be finite and >= 0",
        )?;
        check(
            self.policy_samples >= 1,
            "ipso.policy_samples",
            "must be >= 1 (the sample that is checked and executed is one of them)",
        )?;
        check(
            self.proposals >= 1,
            "ipso.proposals",
            "must be >= 1 (the planner baseline starts from the radial proposals alone)",
        )?;
        self.extensions.validate()?;
        self.alignment.validate()?;
        self.cem.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_policy_samples_are_refused_by_name() {
        let zero = IpsoConfig {
            policy_samples: 0,
            ..IpsoConfig::default()
        };
        assert!(zero.validate().unwrap_err().contains("ipso.policy_samples"));
        assert!(IpsoConfig::default().validate().is_ok());
        assert!(IpsoConfig::pusht().validate().is_ok());
        assert!(IpsoConfig::default().extensions.names().is_empty());
    }
}
