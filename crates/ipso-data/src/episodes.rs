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
        let e = Self {
            obs_dim,
            action_dim,
            obs,
            actions,
            episode_ends,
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
