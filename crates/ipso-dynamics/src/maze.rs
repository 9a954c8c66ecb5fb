//! The maze's analytic model: s' = s + clip(a), with the environment's own clipping
//! ([`clip_displacement`]), exactly as `MazeEnv::step` moves the agent (walls aside).

use super::DynamicsModel;
use ipso_envs::maze::clip_displacement;

/// Point-agent dynamics of the maze (positions in cells, (row, col)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MazeDynamics {
    /// Largest displacement per step, cells (the environment's `max_step`).
    pub max_step: f64,
}

impl DynamicsModel for MazeDynamics {
    fn state_dim(&self) -> usize {
        2
    }

    fn predicted_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        out.reserve(actions.len());
        for seq in actions.chunks_exact(horizon * 2) {
            let (mut r, mut c) = (state[0], state[1]);
            for a in seq.chunks_exact(2) {
                let d = clip_displacement([a[0] as f64, a[1] as f64], self.max_step);
                r += d[0];
                c += d[1];
                out.extend([r, c]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_are_cumulative_clipped_displacements() {
        let m = MazeDynamics { max_step: 0.2 };
        let mut out = Vec::new();
        // Two sequences of two steps; the second's first step is too long and gets clipped.
        m.predict(
            &[1.0, 2.0],
            &[0.1, 0.0, 0.0, 0.1, 0.6, 0.8, 0.0, 0.0],
            2,
            &mut out,
        );
        let want = [1.1, 2.0, 1.1, 2.1, 1.12, 2.16, 1.12, 2.16];
        for (a, b) in out.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
