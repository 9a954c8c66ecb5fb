//! The maze's analytic model: s' = s + clip(a), the displacement clipped to the environment's
//! largest step, exactly as `MazeEnv::step` moves the agent.

use super::DynamicsModel;

/// Point-agent dynamics of the maze (positions in cells, (row, col)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MazeDynamics {
    /// Largest displacement per step, cells (the environment's `max_step`).
    pub max_step: f64,
}

impl MazeDynamics {
    /// Clip a displacement to the largest step length.
    pub fn clip(&self, a: [f64; 2]) -> [f64; 2] {
        let n = (a[0] * a[0] + a[1] * a[1]).sqrt();
        if n > self.max_step && n > 0.0 {
            let s = self.max_step / n;
            [a[0] * s, a[1] * s]
        } else {
            a
        }
    }
}

impl DynamicsModel for MazeDynamics {
    fn state_dim(&self) -> usize {
        2
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        for seq in actions.chunks_exact(horizon * 2) {
            let (mut r, mut c) = (state[0], state[1]);
            for a in seq.chunks_exact(2) {
                let d = self.clip([a[0] as f64, a[1] as f64]);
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
