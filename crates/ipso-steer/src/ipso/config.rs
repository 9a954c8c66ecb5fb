//! The settings of IPSO and of the planner baseline ([`IpsoConfig`]): costs' weights, the
//! alignment cost, CEM, the proposals and the optional extras, with their checks.

use crate::alignment::AlignmentConfig;
use crate::cem::CemConfig;
use serde::{Deserialize, Serialize};

/// Settings of IPSO (and of the planner baseline, which ignores the alignment part).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IpsoConfig {
    /// Switch threshold g on Σ G of the policy's sample (0: any predicted violation).
    pub threshold: f64,
    /// Weight of C_π.
    pub w_align: f64,
    /// Weight of G (predicted obstacle steps).
    pub w_env: f64,
    /// Weight of the smooth obstacle-margin penalty.
    pub w_margin: f64,
    /// Weight of the task's goal distance after the sequence ([`crate::EnvCost::goal`];
    /// PushT: mean block-keypoint distance to the goal T, px), a cost term beyond the
    /// reference objective, so plans also make progress; the planner baseline ignores it.
    /// 0 (default): off. Not written when off.
    #[serde(skip_serializing_if = "crate::is_zero_f64")]
    pub w_goal: f64,
    /// The alignment cost.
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
    /// Policy samples added to the proposals.
    pub policy_samples: usize,
    /// Perturbed copies of each policy sample added to the proposals: the sample with a
    /// smooth random-walk offset from its first executed step on (`variant_std` per step, raw
    /// units), so CEM can start from detours that keep the policy's intent. 0 (default): off.
    /// Not written when off.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub policy_variants: usize,
    /// Per-step spread of the random walk of `policy_variants` (raw units). Not written when
    /// `policy_variants` is off.
    #[serde(skip_serializing_if = "crate::is_zero_f64")]
    pub variant_std: f64,
    /// Policy samples asked for other targets (the task's redirected observations, e.g. the
    /// maze goal moved around the agent) added to the proposals: plausible sequences that take
    /// other routes. 0 (default): off, the proposals of the reference method. Not written
    /// when off, so records of runs made before the option existed still match.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub redirected_samples: usize,
    /// Distances of the redirected targets from the agent (task units, cycled). Not written
    /// when left at the default.
    #[serde(skip_serializing_if = "is_default_redirect")]
    pub redirect_distances: Vec<f64>,
    /// When the previous call planned too, add its plan shifted by the executed steps (the
    /// last action repeated at the end) to the proposals, so a detour can be continued.
    /// false (default): off, every replan starts afresh. Not written when off.
    #[serde(skip_serializing_if = "crate::is_false")]
    pub warm_start: bool,
    /// When CEM's best sequence is a redirected sample, keep asking the policy for that
    /// sample's target at up to this many following replans (while the agent has not reached
    /// it and the sample is predicted free of the obstacle), so a detour is followed through
    /// instead of turning back. 0 (default): off. Not written when off.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub commit_replans: usize,
    /// Which of the policy's samples a replan considers (checked against the obstacle and
    /// executed when free): the first (default, the reference method), the one the policy
    /// itself finds most typical, or the free one predicted to end nearest the task's goal.
    /// Not written when `first`.
    #[serde(skip_serializing_if = "SamplePick::is_first")]
    pub sample_pick: SamplePick,
    /// When the checked draw is predicted to violate, execute the first of the other policy
    /// draws predicted free (as PHR would, but only among free ones), and plan only when none
    /// is: the policy keeps control wherever one of its own draws avoids the obstacle. false
    /// (default): off, the reference method plans whenever the checked draw violates. Not
    /// written when off.
    #[serde(skip_serializing_if = "crate::is_false")]
    pub free_draws: bool,
    /// Draw one policy sample per replan, and the other `policy_samples − 1` (which serve CEM
    /// and `free_draws`) only when that one is predicted to violate: the same method for a
    /// fraction of the policy time of the calls that do not plan, but other draws than the
    /// default's, so results differ. Needs `sample_pick = "first"`. false (default): all
    /// draws at every replan. Not written when off.
    #[serde(skip_serializing_if = "crate::is_false")]
    pub lazy_draws: bool,
    /// The switch (and `free_draws`) counts predicted violations only within the first this
    /// many executed steps of a draw, leaving a violation further ahead to the next replan,
    /// when the policy may already turn away from it. 0 (default): the whole horizon. Not
    /// written when 0.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub switch_steps: usize,
    /// Steps of every call executed before the next replan (the policy's own draws, committed
    /// follows and plans alike), in place of the policy's `action_steps`: fewer replan more
    /// often, so IPSO reacts sooner to where a detour has left the agent. 0 (default): the
    /// policy's `action_steps`. Not written when 0.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub action_steps: usize,
    /// Steps of a planned sequence executed before the next replan, at most the policy's
    /// `action_steps` (or `action_steps` above): fewer hand control back to the policy sooner
    /// after a detour. 0 (default): all of them, as for its own samples. Not written when 0.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub plan_steps: usize,
    /// Pull the radial proposals towards the policy before scoring them: noise each to this
    /// level (a fraction of the training steps) and denoise it with the policy
    /// (SDEdit-style). 0 (default): off, the proposals of the reference method.
    pub project_level: f64,
    /// Pull CEM's best sequence towards the policy the same way before it is executed, and
    /// keep the pulled one unless it is predicted to hit the obstacle more often. 0 (default):
    /// off.
    pub project_plan_level: f64,
}

/// How a replan picks the policy sample it checks and executes, among `policy_samples` draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SamplePick {
    /// The first draw (the reference method).
    #[default]
    First,
    /// The draw of lowest C_π: the one the policy restores best.
    Aligned,
    /// The medoid: the draw with the smallest summed distance to the others (normalised
    /// actions), a consensus of the samples.
    Medoid,
    /// Among the draws predicted free of the obstacle (all of them when none is), the one
    /// whose predicted end is nearest the task's goal ([`crate::EnvCost::goal`]): the policy's
    /// own sequences, ranked by the planning model for progress. Needs a task cost with a
    /// goal.
    Goal,
    /// As `Goal`, but the free draws ranked by `w_goal` · goal distance + `w_margin` · margin
    /// penalty, the environment terms of CEM's objective: a draw that skims the obstacle,
    /// where the planning model's error matters most, loses to one that keeps clear.
    GoalMargin,
    /// As `Goal`, but a free draw predicted to finish the task ([`crate::EnvCost::finish`])
    /// comes before every other, the soonest finish first: the success test itself, where the
    /// goal distance of the last predicted step only approaches it.
    Finish,
}

impl SamplePick {
    /// True for the default (left out of records).
    fn is_first(&self) -> bool {
        *self == SamplePick::First
    }

    /// Whether the pick ranks the draws by the task cost's goal terms (`goal`, `goal_margin`,
    /// `finish`): they need a task cost with a goal, and take one draw in a redirected frame.
    pub fn uses_goal(&self) -> bool {
        matches!(
            self,
            SamplePick::Goal | SamplePick::GoalMargin | SamplePick::Finish
        )
    }
}

/// The default distances of the redirected targets (maze cells).
fn default_redirect() -> Vec<f64> {
    vec![2.0, 4.0]
}

/// True for distances equal to the default (left out of records).
fn is_default_redirect(d: &[f64]) -> bool {
    d == default_redirect().as_slice()
}

impl Default for IpsoConfig {
    fn default() -> Self {
        Self {
            threshold: 0.0,
            w_align: 1.0,
            w_env: 10.0,
            w_margin: 1.0,
            w_goal: 0.0,
            alignment: AlignmentConfig::default(),
            cem: CemConfig::default(),
            proposals: 64,
            speeds: vec![0.1, 0.15],
            noise_rounds: 3,
            noise_std: 0.03,
            policy_samples: 8,
            policy_variants: 0,
            variant_std: 0.0,
            redirected_samples: 0,
            redirect_distances: default_redirect(),
            warm_start: false,
            commit_replans: 0,
            sample_pick: SamplePick::First,
            free_draws: false,
            lazy_draws: false,
            switch_steps: 0,
            action_steps: 0,
            plan_steps: 0,
            project_level: 0.0,
            project_plan_level: 0.0,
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
        check(
            weight(self.w_align),
            "ipso.w_align",
            "must be finite and >= 0",
        )?;
        check(weight(self.w_env), "ipso.w_env", "must be finite and >= 0")?;
        check(
            weight(self.w_margin),
            "ipso.w_margin",
            "must be finite and >= 0",
        )?;
        check(
            weight(self.w_goal),
            "ipso.w_goal",
            "must be finite and >= 0",
        )?;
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
        check(
            self.redirect_distances
                .iter()
                .all(|&d| d.is_finite() && d > 0.0)
                && (self.redirected_samples == 0 || !self.redirect_distances.is_empty()),
            "ipso.redirect_distances",
            "need finite distances > 0 (at least one when redirected_samples > 0)",
        )?;
        check(
            self.variant_std.is_finite()
                && self.variant_std >= 0.0
                && (self.policy_variants == 0 || self.variant_std > 0.0),
            "ipso.variant_std",
            "must be finite and >= 0, and > 0 when policy_variants > 0",
        )?;
        check(
            self.commit_replans == 0 || self.redirected_samples > 0,
            "ipso.commit_replans",
            "follows the target of a redirected sample: needs redirected_samples > 0 (or use 0)",
        )?;
        check(
            !self.lazy_draws || self.sample_pick == SamplePick::First,
            "ipso.lazy_draws",
            "draws one sample first, so it needs sample_pick = \"first\" (or use false)",
        )?;
        let level = |v: f64| (0.0..=1.0).contains(&v);
        check(
            level(self.project_level),
            "ipso.project_level",
            "must be in [0, 1] (0: off)",
        )?;
        check(
            level(self.project_plan_level),
            "ipso.project_plan_level",
            "must be in [0, 1] (0: off)",
        )?;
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
    }
}
