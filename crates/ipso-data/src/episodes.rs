//! An episode buffer: per-step observation and action arrays cut into episodes.

use thiserror::Error;

/// Errors raised when an episode buffer is inconsistent.
#[derive(Debug, Error)]
pub enum EpisodeError {
    /// Arrays disagree in length or shape.
    #[error("episode buffer is inconsistent: {0}")]
    Inconsistent(String),
    /// The buffer holds no steps.
    #[error("the dataset is empty (no episodes or no steps)")]
    Empty,
    /// A value is NaN or infinite.
    #[error("non-finite value in {array} at step {step}")]
    NonFinite {
        /// Which array.
        array: &'static str,
        /// Global step index.
        step: usize,
    },
}

/// Demonstrations stored step-major: `obs` is (N, obs_dim), `actions` is (N, action_dim),
/// and `episode_ends[i]` is one past the last step of episode i (as in Zarr replay buffers).
#[derive(Debug, Clone, PartialEq)]
pub struct Episodes {
    /// Observation width per step.
    pub obs_dim: usize,
    /// Action width per step.
    pub action_dim: usize,
    /// Observations, row-major (N, obs_dim).
    pub obs: Vec<f32>,
    /// Actions, row-major (N, action_dim).
    pub actions: Vec<f32>,
    /// Exclusive end index of each episode, increasing.
    pub episode_ends: Vec<usize>,
    /// For each episode, the recorded episode it comes from: itself, or for an augmented copy
    /// ([`Episodes::with_copies`]) the episode it was made from, so a validation split can
    /// hold out a demonstration together with its copies.
    pub origin: Vec<usize>,
    /// How many of the last episodes are training-only additions
    /// ([`Episodes::with_training_only`], e.g. a policy's own successful rollouts): never held
    /// out for validation, so the validation loss still scores recorded demonstrations only.
    pub training_only: usize,
}

impl Episodes {
    /// Build and validate a buffer.
    pub fn new(
        obs_dim: usize,
        action_dim: usize,
        obs: Vec<f32>,
        actions: Vec<f32>,
        episode_ends: Vec<usize>,
    ) -> Result<Self, EpisodeError> {
        let origin = (0..episode_ends.len()).collect();
        let e = Self {
            obs_dim,
            action_dim,
            obs,
            actions,
            episode_ends,
            origin,
            training_only: 0,
        };
        e.validate()?;
        Ok(e)
    }

    /// Number of steps over all episodes.
    pub fn len(&self) -> usize {
        self.episode_ends.last().copied().unwrap_or(0)
    }

    /// True when the buffer has no steps.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of episodes.
    pub fn num_episodes(&self) -> usize {
        self.episode_ends.len()
    }

    /// Step range `[start, end)` of episode `i`.
    pub fn episode_range(&self, i: usize) -> std::ops::Range<usize> {
        let start = if i == 0 { 0 } else { self.episode_ends[i - 1] };
        start..self.episode_ends[i]
    }

    /// This buffer followed by `copies`, whose episode i is an augmented copy of this
    /// buffer's episode i (same widths, same number of episodes; lengths may differ).
    pub fn with_copies(self, copies: Episodes) -> Result<Self, EpisodeError> {
        copies.validate()?;
        if self.training_only > 0 || copies.training_only > 0 {
            return Err(EpisodeError::Inconsistent(
                "add augmented copies before training-only episodes".into(),
            ));
        }
        if copies.obs_dim != self.obs_dim
            || copies.action_dim != self.action_dim
            || copies.num_episodes() != self.num_episodes()
        {
            return Err(EpisodeError::Inconsistent(format!(
                "copies of {} episodes (obs {}, action {}) for {} episodes (obs {}, action {})",
                copies.num_episodes(),
                copies.obs_dim,
                copies.action_dim,
                self.num_episodes(),
                self.obs_dim,
                self.action_dim
            )));
        }
        let origins = self.origin.clone();
        self.append(copies, origins)
    }

    /// This buffer followed by `extra`'s episodes as training-only additions (same widths;
    /// each its own origin, never a validation episode).
    pub fn with_training_only(mut self, extra: Episodes) -> Result<Self, EpisodeError> {
        extra.validate()?;
        if extra.obs_dim != self.obs_dim || extra.action_dim != self.action_dim {
            return Err(EpisodeError::Inconsistent(format!(
                "training-only episodes of obs {} / action {} for a buffer of obs {} / action {}",
                extra.obs_dim, extra.action_dim, self.obs_dim, self.action_dim
            )));
        }
        let (first, added) = (self.num_episodes(), extra.num_episodes());
        self.training_only += added;
        self.append(extra, first..first + added)
    }

    /// This buffer followed by `other`'s steps and episodes, the appended episodes given
    /// `origins`; checked again as a whole.
    fn append(
        mut self,
        other: Episodes,
        origins: impl IntoIterator<Item = usize>,
    ) -> Result<Self, EpisodeError> {
        let offset = self.len();
        self.obs.extend(other.obs);
        self.actions.extend(other.actions);
        self.episode_ends
            .extend(other.episode_ends.iter().map(|e| e + offset));
        self.origin.extend(origins);
        self.validate()?;
        Ok(self)
    }

    /// True when episode `i` is a recorded episode rather than an augmented copy or a
    /// training-only addition.
    pub fn is_recorded(&self, i: usize) -> bool {
        self.origin[i] == i && i + self.training_only < self.num_episodes()
    }

    /// Check shapes, ordering and finiteness.
    pub fn validate(&self) -> Result<(), EpisodeError> {
        if self.episode_ends.is_empty() || self.is_empty() {
            return Err(EpisodeError::Empty);
        }
        if self.obs_dim == 0 || self.action_dim == 0 {
            return Err(EpisodeError::Inconsistent(
                "observation and action widths must be positive".into(),
            ));
        }
        if self.origin.len() != self.episode_ends.len()
            || self
                .origin
                .iter()
                .any(|&o| o >= self.episode_ends.len() || self.origin[o] != o)
        {
            return Err(EpisodeError::Inconsistent(
                "every episode's origin must be a recorded episode of the buffer".into(),
            ));
        }
        let n_ep = self.episode_ends.len();
        if self.training_only >= n_ep
            || (n_ep - self.training_only..n_ep).any(|i| self.origin[i] != i)
        {
            return Err(EpisodeError::Inconsistent(format!(
                "{} training-only episodes of {n_ep}: at least one recorded episode must come \
                 first, and each training-only episode is its own origin",
                self.training_only
            )));
        }
        let mut prev = 0;
        for (i, &end) in self.episode_ends.iter().enumerate() {
            if end <= prev {
                return Err(EpisodeError::Inconsistent(format!(
                    "episode_ends must increase strictly; episode {i} ends at {end} after {prev}"
                )));
            }
            prev = end;
        }
        let n = self.len();
        if self.obs.len() != n * self.obs_dim {
            return Err(EpisodeError::Inconsistent(format!(
                "obs has {} values, expected {n} steps x {}",
                self.obs.len(),
                self.obs_dim
            )));
        }
        if self.actions.len() != n * self.action_dim {
            return Err(EpisodeError::Inconsistent(format!(
                "actions has {} values, expected {n} steps x {}",
                self.actions.len(),
                self.action_dim
            )));
        }
        if let Some(i) = self.obs.iter().position(|v| !v.is_finite()) {
            return Err(EpisodeError::NonFinite {
                array: "obs",
                step: i / self.obs_dim,
            });
        }
        if let Some(i) = self.actions.iter().position(|v| !v.is_finite()) {
            return Err(EpisodeError::NonFinite {
                array: "actions",
                step: i / self.action_dim,
            });
        }
        Ok(())
    }
}
