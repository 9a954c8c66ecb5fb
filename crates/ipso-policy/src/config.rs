//! Network configuration of the conditional U-Net1D, saved next to the weights.

use serde::{Deserialize, Serialize};

/// Shape of the conditional 1-D U-Net (see `shared/spec/diffusion-policy.md`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnetConfig {
    /// Action width A (channels of the denoised sequence).
    pub action_dim: usize,
    /// Sequence length T (the prediction horizon); must be divisible by 2^(levels-1).
    pub horizon: usize,
    /// Width of the global condition (normalised observations of To steps, flattened).
    pub cond_dim: usize,
    /// Channel widths of the down stages, e.g. [64, 128, 256].
    pub down_dims: Vec<usize>,
    /// Kernel size of the residual blocks' convolutions.
    pub kernel_size: usize,
    /// GroupNorm groups.
    pub n_groups: usize,
    /// Width d of the sinusoidal diffusion-step embedding.
    pub step_embed_dim: usize,
}

impl Default for UnetConfig {
    fn default() -> Self {
        Self {
            action_dim: 2,
            horizon: 16,
            cond_dim: 40,
            down_dims: vec![64, 128, 256],
            kernel_size: 5,
            n_groups: 8,
            step_embed_dim: 128,
        }
    }
}

impl UnetConfig {
    /// Width of the FiLM condition: step embedding + global condition.
    pub fn film_dim(&self) -> usize {
        self.step_embed_dim + self.cond_dim
    }

    /// Check that the sizes describe a buildable network.
    pub fn validate(&self) -> Result<(), String> {
        if self.action_dim == 0 || self.horizon == 0 || self.down_dims.is_empty() {
            return Err("action_dim, horizon and down_dims must be non-empty/positive".into());
        }
        let levels = self.down_dims.len() as u32;
        if !self.horizon.is_multiple_of(2usize.pow(levels - 1)) {
            return Err(format!(
                "horizon {} must be divisible by 2^{} for {} down stages",
                self.horizon,
                levels - 1,
                levels
            ));
        }
        if self.kernel_size.is_multiple_of(2) {
            return Err(format!("kernel_size {} must be odd", self.kernel_size));
        }
        if self.step_embed_dim < 4 || !self.step_embed_dim.is_multiple_of(2) {
            return Err(format!(
                "step_embed_dim {} must be even and >= 4",
                self.step_embed_dim
            ));
        }
        for &d in &self.down_dims {
            if d == 0 {
                return Err(format!(
                    "down_dims {:?}: a channel width of 0 builds no network",
                    self.down_dims
                ));
            }
            if self.n_groups == 0 || !d.is_multiple_of(self.n_groups) {
                return Err(format!(
                    "channel width {d} is not divisible by n_groups {}",
                    self.n_groups
                ));
            }
        }
        Ok(())
    }
}
