//! Inputs and targets of the learned keypoint model, and their per-dimension normalisers.
//!
//! The network sees `(obs_{t-1}, obs_t, action_t)` in one of three encodings
//! ([`FeatureKind`]) and predicts the change `obs_{t+1} − obs_t` (20; in the block frame for
//! [`FeatureKind::BlockFrame`]). Both are standardised per dimension (mean 0, std 1) with
//! statistics fitted on the training transitions.

use super::OBS_DIM;
use ipso_envs::pusht::keypoints::pose_from_obs;
use serde::{Deserialize, Serialize};

/// Width of the network input of the world-frame encodings.
pub const INPUT_DIM: usize = 42;
/// Width of the network input of the block-frame encoding.
pub const BLOCK_FRAME_DIM: usize = 30;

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
    /// Rotated into the frame of the block fitted to obs_t (origin at its body origin):
    /// `[agent (2), agent motion (2), action − agent (2), keypoint motions (18), block
    /// origin x, y, cos θ, sin θ, agent x, y (world, 6)]`; targets rotated likewise.
    BlockFrame,
}

impl FeatureKind {
    /// Width of the encoded input.
    pub fn input_dim(self) -> usize {
        match self {
            FeatureKind::BlockFrame => BLOCK_FRAME_DIM,
            _ => INPUT_DIM,
        }
    }
}

/// The block frame of an observation: (cos θ, sin θ, origin).
fn block_frame(cur: &[f64]) -> (f64, f64, [f64; 2]) {
    let (pose, _) = pose_from_obs(cur);
    let (s, c) = pose.angle.sin_cos();
    (c, s, [pose.x, pose.y])
}

/// Express world displacement pairs of `delta` (20) in the model's frame, in place.
pub fn encode_target(kind: FeatureKind, cur: &[f64], delta: &mut [f64]) {
    if kind == FeatureKind::BlockFrame {
        let (c, s, _) = block_frame(cur);
        for p in delta.chunks_exact_mut(2) {
            let (x, y) = (p[0], p[1]);
            p[0] = c * x + s * y;
            p[1] = -s * x + c * y;
        }
    }
}

/// Undo [`encode_target`]: model-frame displacement pairs back to the world, in place.
pub fn decode_target(kind: FeatureKind, cur: &[f64], delta: &mut [f64]) {
    if kind == FeatureKind::BlockFrame {
        let (c, s, _) = block_frame(cur);
        for p in delta.chunks_exact_mut(2) {
            let (x, y) = (p[0], p[1]);
            p[0] = c * x - s * y;
            p[1] = s * x + c * y;
        }
    }
}

/// Encode one transition's input into `out` (`kind.input_dim()`).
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
        FeatureKind::BlockFrame => {
            let (c, s, o) = block_frame(cur);
            let rot = |x: f64, y: f64| [(c * x + s * y) as f32, (-s * x + c * y) as f32];
            let pairs = [
                rot(ax - o[0], ay - o[1]),
                rot(ax - prev[18], ay - prev[19]),
                rot(action[0] - ax, action[1] - ay),
            ];
            for (k, p) in pairs.iter().enumerate() {
                out[2 * k] = p[0];
                out[2 * k + 1] = p[1];
            }
            for i in 0..9 {
                let p = rot(cur[2 * i] - prev[2 * i], cur[2 * i + 1] - prev[2 * i + 1]);
                out[6 + 2 * i] = p[0];
                out[7 + 2 * i] = p[1];
            }
            let world = [o[0], o[1], c, s, ax, ay];
            for (k, v) in world.iter().enumerate() {
                out[24 + k] = *v as f32;
            }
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

    #[test]
    fn block_frame_is_rotation_invariant_and_targets_round_trip() {
        use ipso_envs::pusht::Pose;
        use ipso_envs::pusht::keypoints::keypoint_obs;
        // The same scene about the block origin, rotated by 1 rad: the frame-local parts agree.
        let scene = |rot: f64| {
            let turn = |p: [f64; 2]| {
                let (s, c) = rot.sin_cos();
                let (x, y) = (p[0] - 200.0, p[1] - 200.0);
                [200.0 + c * x - s * y, 200.0 + s * x + c * y]
            };
            let prev = keypoint_obs(&Pose::new(200.0, 200.0, 0.3 + rot), turn([150.0, 140.0]));
            let cur = keypoint_obs(&Pose::new(200.0, 200.0, 0.32 + rot), turn([155.0, 141.0]));
            let mut out = [0f32; BLOCK_FRAME_DIM];
            encode_input(
                FeatureKind::BlockFrame,
                &prev,
                &cur,
                turn([170.0, 150.0]),
                &mut out,
            );
            (out, cur)
        };
        let (a, cur) = scene(0.0);
        let (b, _) = scene(1.0);
        for k in 0..24 {
            assert!(
                (a[k] - b[k]).abs() < 1e-3,
                "feature {k}: {} vs {}",
                a[k],
                b[k]
            );
        }
        assert!((a[26] - b[26]).abs() > 0.1, "the world angle differs");
        let mut d: Vec<f64> = (0..20).map(|i| i as f64 - 7.0).collect();
        let orig = d.clone();
        encode_target(FeatureKind::BlockFrame, &cur, &mut d);
        assert!((d[0] - orig[0]).abs() > 1e-3);
        decode_target(FeatureKind::BlockFrame, &cur, &mut d);
        for (x, y) in d.iter().zip(&orig) {
            assert!((x - y).abs() < 1e-9);
        }
    }
}
