//! Observation features: what the U-Net's condition holds per observation step — the
//! min-max-normalised observation, optionally followed by Fourier features sin(2^k π v),
//! cos(2^k π v) of every normalised value for k = 0 … octaves − 1.
//!
//! Fourier features let a small network represent conditions that change quickly with the
//! observation (in the maze, which corridor a position is in decides the route); with
//! `fourier_octaves = 0` (the default, and LeRobot's layout) the condition is the normalised
//! observation itself.

use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// How normalised observations become condition features.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ObsFeatures {
    /// Octaves of Fourier features per value (0: none).
    pub fourier_octaves: usize,
}

impl ObsFeatures {
    /// Largest number of octaves accepted (2^15 π is already far beyond any useful scale).
    pub const MAX_OCTAVES: usize = 16;

    /// Width of one step's features for an observation of `obs_dim` values.
    pub fn width(&self, obs_dim: usize) -> usize {
        obs_dim * (1 + 2 * self.fourier_octaves)
    }

    /// Check the setting.
    pub fn validate(&self) -> Result<(), String> {
        if self.fourier_octaves > Self::MAX_OCTAVES {
            return Err(format!(
                "obs_features.fourier_octaves must be at most {}, got {}",
                Self::MAX_OCTAVES,
                self.fourier_octaves
            ));
        }
        Ok(())
    }

    /// Features of normalised observation steps: `normalized` holds whole steps of `obs_dim`
    /// values; the result holds `width(obs_dim)` values per step, in the same step order.
    pub fn encode(&self, normalized: &[f32], obs_dim: usize) -> Vec<f32> {
        if self.fourier_octaves == 0 {
            return normalized.to_vec();
        }
        let mut out = Vec::with_capacity(normalized.len() / obs_dim.max(1) * self.width(obs_dim));
        for step in normalized.chunks_exact(obs_dim) {
            out.extend_from_slice(step);
            for k in 0..self.fourier_octaves {
                let f = PI * (1u32 << k) as f32;
                out.extend(step.iter().map(|&v| (f * v).sin()));
                out.extend(step.iter().map(|&v| (f * v).cos()));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_octaves_is_the_identity_and_octaves_follow_the_layout() {
        let v = [0.5f32, -0.25, 1.0, 0.0];
        assert_eq!(ObsFeatures::default().encode(&v, 2), v);
        let f = ObsFeatures { fourier_octaves: 2 };
        assert_eq!(f.width(2), 10);
        let e = f.encode(&v, 2);
        assert_eq!(e.len(), 20);
        // Step 0 = [0.5, -0.25]: values, sin(π v), cos(π v), sin(2π v), cos(2π v).
        let want = [
            0.5,
            -0.25,
            1.0,
            -(PI / 4.0).sin(),
            0.0,
            (PI / 4.0).cos(),
            0.0,
            -1.0,
            -1.0,
            0.0,
        ];
        for (a, b) in e[..10].iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{e:?}");
        }
        assert_eq!(&e[10..12], &[1.0, 0.0]);
        assert!(f.validate().is_ok());
        assert!(
            ObsFeatures {
                fourier_octaves: 99
            }
            .validate()
            .is_err()
        );
    }
}
