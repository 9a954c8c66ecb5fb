//! Extensions `redirected_samples` and `commit_replans`: policy draws asked for other goals
//! (the task's goal moved to points around the agent, [`Retarget`]) join CEM's proposals, so
//! plausible sequences along other routes are among them; when CEM picks one of those
//! unchanged, the following replans may keep asking the policy for that moved goal while it
//! is predicted free, so a detour is followed through instead of turning back.

use super::{ProposalSource, Replan};
use ipso_policy::error::PolicyError;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

/// A task whose observation names a goal that the policy can be asked for elsewhere.
pub trait Retarget: Send + Sync {
    /// `count` raw observation histories like `obs_history` (To · obs_dim each, one after the
    /// other) whose goal is moved to a point at one of `distances` (cycled) from the agent in
    /// `plan_state`, directions spread over the circle from a random offset.
    fn retargeted(
        &self,
        obs_history: &[f32],
        plan_state: &[f64],
        count: usize,
        distances: &[f64],
        rng: &mut ChaCha8Rng,
    ) -> Vec<f32>;

    /// `obs_history` asking for the goal of `moved` (one history of [`Retarget::retargeted`]),
    /// or None once the agent in `plan_state` has reached that goal.
    fn keep_goal(&self, obs_history: &[f32], plan_state: &[f64], moved: &[f32])
    -> Option<Vec<f32>>;
}

/// One policy draw for each of `count` moved goals per replan, and the committed moved goal.
pub struct RedirectedSamples {
    /// The task's goal mover.
    pub retarget: Arc<dyn Retarget>,
    /// Moved goals (draws) per replan.
    pub count: usize,
    /// Their distances from the agent (task units, cycled).
    pub distances: Vec<f64>,
    /// Replans that follow a chosen moved goal (0: never followed).
    pub commit_replans: usize,
    /// The histories behind the last proposals, one after the other.
    last: Vec<f32>,
    /// The followed history and how many more replans may follow it.
    committed: Option<(Vec<f32>, usize)>,
}

impl RedirectedSamples {
    /// A source of `count` redirected draws per replan at `distances`, a chosen one followed
    /// for `commit_replans` replans.
    pub fn new(
        retarget: Arc<dyn Retarget>,
        count: usize,
        distances: Vec<f64>,
        commit_replans: usize,
    ) -> Self {
        Self {
            retarget,
            count,
            distances,
            commit_replans,
            last: Vec::new(),
            committed: None,
        }
    }
}

impl ProposalSource for RedirectedSamples {
    fn propose(
        &mut self,
        at: &Replan<'_>,
        rng: &mut ChaCha8Rng,
    ) -> Result<Vec<Vec<f32>>, PolicyError> {
        let obs = self.retarget.retargeted(
            at.obs_history,
            at.plan_state,
            self.count,
            &self.distances,
            rng,
        );
        self.last = obs;
        if self.last.is_empty() {
            return Ok(Vec::new());
        }
        let p = at.policy;
        let mut frames = Vec::new();
        let seqs = p.sample_obs(&at.observation_of(&self.last, &mut frames), 1, rng)?;
        Ok(seqs
            .chunks_exact(p.horizon() * p.action_dim())
            .map(<[f32]>::to_vec)
            .collect())
    }

    fn chosen(&mut self, at: &Replan<'_>, which: Option<usize>) {
        let len = at.obs_history.len();
        self.committed = which
            .filter(|_| self.commit_replans > 0)
            .and_then(|k| self.last.chunks_exact(len).nth(k))
            .map(|o| (o.to_vec(), self.commit_replans));
    }

    fn lead(
        &mut self,
        at: &Replan<'_>,
        free: &dyn Fn(&[f32]) -> bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Option<Vec<f32>>, PolicyError> {
        let Some((moved, left)) = self.committed.take() else {
            return Ok(None);
        };
        let Some(obs) = self
            .retarget
            .keep_goal(at.obs_history, at.plan_state, &moved)
            .filter(|_| left > 0)
        else {
            return Ok(None);
        };
        let p = at.policy;
        let mut frames = Vec::new();
        let seqs = p.sample_obs(&at.observation_of(&obs, &mut frames), 1, rng)?;
        let seq = seqs[..p.horizon() * p.action_dim()].to_vec();
        if !free(&seq) {
            return Ok(None);
        }
        self.committed = Some((moved, left - 1));
        Ok(Some(seq))
    }

    fn committed(&self) -> Option<(&[f32], usize)> {
        self.committed.as_ref().map(|(o, n)| (o.as_slice(), *n))
    }
}
