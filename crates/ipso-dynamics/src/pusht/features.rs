//! Inputs and targets of the learned keypoint model, and their per-dimension normalisers.
//!
//! The network sees `(obs_{t-1}, obs_t, action_t)` in one of two encodings ([`FeatureKind`])
//! and predicts the change `obs_{t+1} − obs_t` (20). Both are standardised per dimension
//! (mean 0, std 1) with statistics fitted on the training transitions.

use super::OBS_DIM;
use serde::{Deserialize, Serialize};

/// Width of the network input (both encodings).
pub const INPUT_DIM: usize = 42;

/// How `(obs_{t-1}, obs_t, action_t)` is encoded for the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeatureKind {
    /// `[obs_{t-1} (20), obs_t (20), action (2)]`, world pixels.
    Absolute,
    /// `[keypoints_t − agent_t (18), obs_t − obs_{t-1} (20), action − agent_t (2),
    /// agent_t (2)]`: contact geometry relative to the agent, motion as differences, and the
    /// absolute agent position (walls).
    AgentRelative,
}

/// Encode one transition's input into `out` (INPUT_DIM).
pub fn encode_input(
    kind: FeatureKind,
    prev: &[f64],
    cur: &[f64],
    action: [f64; 2],
    out: &mut [f32],
) {
    let (ax, ay) = (cur[18], cur[19]);
    match kind {
        FeatureKind::Absolute => {
            for i in 0..OBS_DIM {
                out[i] = prev[i] as f32;
                out[OBS_DIM + i] = cur[i] as f32;
            }
            out[40] = action[0] as f32;
            out[41] = action[1] as f32;
        }
        FeatureKind::AgentRelative => {
            for i in 0..9 {
                out[2 * i] = (cur[2 * i] - ax) as f32;
                out[2 * i + 1] = (cur[2 * i + 1] - ay) as f32;
            }
            for i in 0..OBS_DIM {
                out[18 + i] = (cur[i] - prev[i]) as f32;
            }
            out[38] = (action[0] - ax) as f32;
            out[39] = (action[1] - ay) as f32;
            out[40] = ax as f32;
            out[41] = ay as f32;
        }
    }
}

/// Per-dimension standardisation `(x − mean) / std`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardizer {
    /// Means.
    pub mean: Vec<f32>,
    /// Standard deviations (floored so constant dimensions do not blow up).
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Fit on rows of width `dim` (f64 accumulation); stds below `floor` become `floor`.
    pub fn fit(rows: &[f32], dim: usize, floor: f32) -> Self {
        let n = (rows.len() / dim).max(1) as f64;
        let mut sum = vec![0.0f64; dim];
        let mut sq = vec![0.0f64; dim];
        for r in rows.chunks_exact(dim) {
            for (d, v) in r.iter().enumerate() {
                sum[d] += *v as f64;
                sq[d] += (*v as f64) * (*v as f64);
            }
        }
        let mean: Vec<f64> = sum.iter().map(|s| s / n).collect();
        let std = sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n - m * m).max(0.0).sqrt() as f32).max(floor))
            .collect();
        Self {
            mean: mean.iter().map(|m| *m as f32).collect(),
            std,
        }
    }

    /// Width.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Standardise rows in place.
    pub fn apply(&self, rows: &mut [f32]) {
        let d = self.dim();
        for r in rows.chunks_exact_mut(d) {
            for ((v, m), s) in r.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }

    /// Undo [`Standardizer::apply`] on rows in place.
    pub fn invert(&self, rows: &mut [f32]) {
        let d = self.dim();
        for r in rows.chunks_exact_mut(d) {
            for ((v, m), s) in r.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }

    /// True when every statistic is finite and every std positive.
    pub fn is_valid(&self) -> bool {
        self.mean.len() == self.std.len()
            && self.mean.iter().all(|v| v.is_finite())
            && self.std.iter().all(|v| v.is_finite() && *v > 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standardizer_round_trip_and_floor() {
        let rows = vec![1.0, 5.0, 3.0, 5.0, 5.0, 5.0];
        let s = Standardizer::fit(&rows, 2, 1e-3);
        assert!((s.mean[0] - 3.0).abs() < 1e-6 && (s.mean[1] - 5.0).abs() < 1e-6);
        assert!((s.std[0] - (8.0f32 / 3.0).sqrt()).abs() < 1e-5);
        assert_eq!(s.std[1], 1e-3);
        let mut r = rows.clone();
        s.apply(&mut r);
        assert!(r[0] < 0.0 && r[1] == 0.0);
        s.invert(&mut r);
        for (a, b) in r.iter().zip(&rows) {
            assert!((a - b).abs() < 1e-5);
        }
    }

    #[test]
    fn agent_relative_encoding_is_translation_invariant_but_for_the_agent_position() {
        let prev: Vec<f64> = (0..20).map(|i| 100.0 + 3.0 * i as f64).collect();
        let cur: Vec<f64> = (0..20).map(|i| 104.0 + 3.0 * i as f64).collect();
        let shift = |v: &[f64]| -> Vec<f64> { v.iter().map(|x| x + 50.0).collect() };
        let mut a = [0f32; INPUT_DIM];
        let mut b = [0f32; INPUT_DIM];
        encode_input(
            FeatureKind::AgentRelative,
            &prev,
            &cur,
            [200.0, 210.0],
            &mut a,
        );
        encode_input(
            FeatureKind::AgentRelative,
            &shift(&prev),
            &shift(&cur),
            [250.0, 260.0],
            &mut b,
        );
        assert_eq!(a[..40], b[..40]);
        assert_eq!(b[40] - a[40], 50.0);
        assert_eq!(a[18], 4.0);
        encode_input(FeatureKind::Absolute, &prev, &cur, [200.0, 210.0], &mut a);
        assert_eq!(a[0], 100.0);
        assert_eq!(a[20], 104.0);
        assert_eq!(a[41], 210.0);
    }
}
