//! IPSO's named extensions: what the paper's method does not use, kept apart from the reference
//! controller so it stays one short path. An extension is either a **proposal source** (more
//! sequences among CEM's initial proposals: [`variants::PolicyVariants`],
//! [`redirect::RedirectedSamples`]) or a **sample pick** (which policy draw a replan checks:
//! [`finish::FinishPick`]); the goal term `w_goal` and the replan cadence `action_steps` are
//! plain settings. Every one is off by default; [`Extensions::names`] lists those a
//! configuration turns on, which the tables print as an extension mark.

pub mod finish;
pub mod redirect;
pub mod variants;

use crate::maze::EnvCost;
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use ipso_policy::obs::{Frames, ObsHistory};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The extensions' settings (`[ipso.extensions]` in a methods file); all off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Extensions {
    /// Weight of the goal term in CEM's objective: the predicted end's distance from the task's
    /// goal (PushT: mean block-keypoint distance to the goal T, px). Uses the goal's position,
    /// which the paper's planner does not know. 0: off.
    pub w_goal: f64,
    /// Random-walk copies of each policy draw joining the proposals. 0: off.
    pub policy_variants: usize,
    /// Per-step spread of those copies' random walk (raw units).
    pub variant_std: f64,
    /// Policy draws asked for other goals (the maze goal moved around the agent) joining the
    /// proposals. 0: off.
    pub redirected_samples: usize,
    /// Distances of the moved goals from the agent (task units, cycled).
    pub redirect_distances: Vec<f64>,
    /// Replans that keep following the moved goal of a redirected draw CEM chose. 0: off.
    pub commit_replans: usize,
    /// Steps every call executes before the next replan, in place of the policy's own
    /// `action_steps`. 0: the policy's.
    pub action_steps: usize,
    /// Which policy draw a replan checks and executes when free.
    pub sample_pick: PickKind,
}

/// The sample picks a configuration can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PickKind {
    /// The first draw: the reference method.
    #[default]
    First,
    /// [`finish::FinishPick`]: a free draw predicted to finish the task, soonest first, else
    /// the free one ending nearest the goal. Uses the goal.
    Finish,
}

impl Default for Extensions {
    fn default() -> Self {
        Self {
            w_goal: 0.0,
            policy_variants: 0,
            variant_std: 0.0,
            redirected_samples: 0,
            redirect_distances: vec![2.0, 4.0],
            commit_replans: 0,
            action_steps: 0,
            sample_pick: PickKind::First,
        }
    }
}

impl Extensions {
    /// The extensions this configuration turns on, by their setting's name (empty: the paper's
    /// method).
    pub fn names(&self) -> Vec<&'static str> {
        let mut on = Vec::new();
        let mut add = |yes: bool, name| {
            if yes {
                on.push(name);
            }
        };
        add(self.w_goal > 0.0, "w_goal");
        add(self.policy_variants > 0, "policy_variants");
        add(self.redirected_samples > 0, "redirected_samples");
        add(self.commit_replans > 0, "commit_replans");
        add(self.action_steps > 0, "action_steps");
        add(self.sample_pick == PickKind::Finish, "sample_pick = finish");
        on
    }

    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        use crate::check;
        check(
            self.w_goal.is_finite() && self.w_goal >= 0.0,
            "ipso.extensions.w_goal",
            "must be finite and >= 0 (0: off)",
        )?;
        check(
            self.variant_std.is_finite()
                && self.variant_std >= 0.0
                && (self.policy_variants == 0 || self.variant_std > 0.0),
            "ipso.extensions.variant_std",
            "must be finite and >= 0, and > 0 when policy_variants > 0",
        )?;
        check(
            self.redirect_distances
                .iter()
                .all(|&d| d.is_finite() && d > 0.0)
                && (self.redirected_samples == 0 || !self.redirect_distances.is_empty()),
            "ipso.extensions.redirect_distances",
            "need finite distances > 0 (at least one when redirected_samples > 0)",
        )?;
        check(
            self.commit_replans == 0 || self.redirected_samples > 0,
            "ipso.extensions.commit_replans",
            "follows the goal of a redirected draw: needs redirected_samples > 0 (or use 0)",
        )
    }
}

/// What an extension sees at a replan.
pub struct Replan<'a> {
    /// The policy (with the controller's executed steps).
    pub policy: &'a DiffusionPolicy,
    /// Raw observation history (To · obs_dim), oldest first.
    pub obs_history: &'a [f32],
    /// The history's frames, for an image policy (see [`crate::controller::Context`]).
    pub frames: Option<Frames<'a>>,
    /// The planning state the dynamics model starts from.
    pub plan_state: &'a [f64],
    /// The policy's draws of this replan, raw (N, H, A); empty before they are drawn.
    pub draws: &'a [f32],
}

impl Replan<'_> {
    /// The policy's observation `states` (histories like [`Self::obs_history`], one after the
    /// other) with this replan's frames repeated for each history; `frames` holds the
    /// repeated frames (left empty for a keypoint policy).
    pub fn observation_of<'s>(
        &self,
        states: &'s [f32],
        frames: &'s mut Vec<f32>,
    ) -> ObsHistory<'s> {
        let Some(f) = self.frames else {
            return ObsHistory::states(states);
        };
        let histories = states.len() / self.obs_history.len().max(1);
        *frames = f.data.repeat(histories);
        ObsHistory::with_frames(
            states,
            Frames {
                chw: f.chw,
                data: frames,
            },
        )
    }
}

/// More sequences for CEM's initial proposals.
pub trait ProposalSource: Send {
    /// Raw sequences (H, A each) to add to the proposals.
    fn propose(
        &mut self,
        at: &Replan<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Vec<f32>>, PolicyError>;

    /// After CEM: the index among this source's last proposals of the one CEM returned
    /// unchanged, if any. The default ignores it.
    fn chosen(&mut self, at: &Replan<'_>, which: Option<usize>) {
        let _ = (at, which);
    }

    /// Before the policy is drawn: a raw sequence (H, A) this source asks to execute in place
    /// of the replan, which `free` says is predicted clear of the obstacle. None (the
    /// default): the replan goes on as usual.
    fn lead(
        &mut self,
        at: &Replan<'_>,
        free: &dyn Fn(&[f32]) -> bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Vec<f32>>, PolicyError> {
        let _ = (at, free, rng);
        Ok(None)
    }

    /// The goal this source is following, if any: the observation history it asks the policy
    /// with and the replans it may still follow it for. None (the default): it follows none.
    fn committed(&self) -> Option<(&[f32], usize)> {
        None
    }
}

/// Which of a replan's policy draws is checked against the obstacle (and executed when free).
pub trait SamplePick: Send + Sync {
    /// The index among `n` draws; `costs` predicts the draws' environment costs when the pick
    /// needs them.
    fn pick(&self, n: usize, costs: &mut dyn FnMut() -> Vec<EnvCost>) -> usize;

    /// Whether the pick needs a task cost that reports the goal ([`crate::TaskCost::has_goal`]).
    fn uses_goal(&self) -> bool {
        false
    }

    /// Whether the pick is always the first draw: then IPSO draws it alone, and the other
    /// draws (the next noise of the same generator, so the same sequences as one batch) only
    /// when the planner runs.
    fn first_only(&self) -> bool {
        false
    }
}

/// The reference method's pick: the first draw.
pub struct FirstDraw;

impl SamplePick for FirstDraw {
    fn pick(&self, _n: usize, _costs: &mut dyn FnMut() -> Vec<EnvCost>) -> usize {
        0
    }

    fn first_only(&self) -> bool {
        true
    }
}
