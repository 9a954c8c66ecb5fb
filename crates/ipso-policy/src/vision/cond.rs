//! The policy's global condition from observations: per observation step the state then the
//! image feature, steps in time order (LeRobot's `_prepare_global_conditioning` for one
//! camera), and the split of its gradient back into state and feature parts.

use super::VisionError;

/// Widths of one observation step's parts of the condition.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CondLayout {
    /// Observation steps To.
    pub obs_steps: usize,
    /// State values per step (PushT: 2, the agent position).
    pub state_dim: usize,
    /// Image features per step (2 · keypoints).
    pub feature_dim: usize,
}

impl CondLayout {
    /// Condition width To · (state + feature).
    pub fn cond_dim(&self) -> usize {
        self.obs_steps * (self.state_dim + self.feature_dim)
    }

    fn check(
        &self,
        what: &'static str,
        len: usize,
        batch: usize,
        per: usize,
    ) -> Result<(), VisionError> {
        let need = batch * self.obs_steps * per;
        if len != need {
            return Err(VisionError::Input {
                what,
                msg: format!(
                    "{len} values, expected {need} (batch {batch} x {} steps x {per})",
                    self.obs_steps
                ),
            });
        }
        Ok(())
    }

    /// (B, To · (S + F)) from `states` (B, To, S) and `features` (B · To, F), frames in the
    /// order (batch 0 step 0, batch 0 step 1, …).
    pub fn compose(
        &self,
        states: &[f32],
        features: &[f32],
        batch: usize,
    ) -> Result<Vec<f32>, VisionError> {
        let (s, f) = (self.state_dim, self.feature_dim);
        self.check("states", states.len(), batch, s)?;
        self.check("features", features.len(), batch, f)?;
        let mut out = Vec::with_capacity(batch * self.cond_dim());
        for i in 0..batch * self.obs_steps {
            out.extend_from_slice(&states[i * s..(i + 1) * s]);
            out.extend_from_slice(&features[i * f..(i + 1) * f]);
        }
        Ok(out)
    }

    /// Split ∂L/∂cond (B, To · (S + F)) into ∂L/∂states (B, To, S) and ∂L/∂features (B · To, F).
    pub fn split(&self, dcond: &[f32], batch: usize) -> Result<(Vec<f32>, Vec<f32>), VisionError> {
        let (s, f) = (self.state_dim, self.feature_dim);
        self.check("dcond", dcond.len(), batch, s + f)?;
        let mut ds = Vec::with_capacity(batch * self.obs_steps * s);
        let mut df = Vec::with_capacity(batch * self.obs_steps * f);
        for i in 0..batch * self.obs_steps {
            let step = &dcond[i * (s + f)..(i + 1) * (s + f)];
            ds.extend_from_slice(&step[..s]);
            df.extend_from_slice(&step[s..]);
        }
        Ok((ds, df))
    }
}
