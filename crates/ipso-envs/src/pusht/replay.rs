//! Replaying recorded PushT actions from a recorded first state and measuring how far the
//! simulated block drifts from the recorded one.

use super::coverage::coverage;
use super::env::{PushT, PushTError};
use super::shape::Pose;

/// Per-episode replay errors (pixels, radians) and final coverages.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReplayStats {
    /// Env steps replayed (recorded states − 1).
    pub steps: usize,
    /// Largest block position error over the episode.
    pub max_pos_err: f64,
    /// Mean block position error.
    pub mean_pos_err: f64,
    /// Largest block angle error.
    pub max_angle_err: f64,
    /// Mean block angle error.
    pub mean_angle_err: f64,
    /// Coverage at the end of the simulated replay.
    pub final_coverage_sim: f64,
    /// Coverage of the recorded final state.
    pub final_coverage_rec: f64,
}

/// Absolute difference of two angles, wrapped to [0, π].
pub fn angle_error(a: f64, b: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let d = (a - b).rem_euclid(t);
    d.min(t - d)
}

/// Replay: reset to `states[0]` (angle set before position), apply `actions[t]` and compare
/// the block with `states[t + 1]`, for every recorded step. `on_step` sees each step's state.
pub fn replay(
    env: &mut PushT,
    states: &[[f64; 5]],
    actions: &[[f64; 2]],
    mut on_step: impl FnMut(&PushT),
) -> Result<ReplayStats, PushTError> {
    let goal = env.goal();
    let Some(first) = states.first() else {
        return Err(PushTError::NonFinite {
            what: "replay states (none given)",
            values: vec![],
        });
    };
    env.reset_to_state(*first)?;
    on_step(env);
    let n = states.len().min(actions.len() + 1);
    let (mut max_p, mut sum_p, mut max_a, mut sum_a) = (0.0f64, 0.0, 0.0f64, 0.0);
    for t in 1..n {
        let s = env.try_step(actions[t - 1])?.obs.state;
        on_step(env);
        let r = states[t];
        let ep = ((s[2] - r[2]).powi(2) + (s[3] - r[3]).powi(2)).sqrt();
        let ea = angle_error(s[4], r[4]);
        max_p = max_p.max(ep);
        max_a = max_a.max(ea);
        sum_p += ep;
        sum_a += ea;
    }
    let steps = n.saturating_sub(1);
    let last = states[n - 1];
    let denom = steps.max(1) as f64;
    Ok(ReplayStats {
        steps,
        max_pos_err: max_p,
        mean_pos_err: sum_p / denom,
        max_angle_err: max_a,
        mean_angle_err: sum_a / denom,
        final_coverage_sim: env.observe().coverage,
        final_coverage_rec: coverage(&Pose::new(last[2], last[3], last[4]), &goal),
    })
}

/// Median, 90th percentile and the fraction of episodes whose final coverages agree within
/// `tol`, over a set of replays: (median max error, p90 max error, fraction).
pub fn summarize(stats: &[ReplayStats], tol: f64) -> (f64, f64, f64) {
    if stats.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let mut m: Vec<f64> = stats.iter().map(|s| s.max_pos_err).collect();
    m.sort_by(f64::total_cmp);
    let q = |p: f64| {
        // Linear interpolation between order statistics (numpy's default percentile).
        let x = p * (m.len() - 1) as f64;
        let (i, f) = (x.floor() as usize, x - x.floor());
        if i + 1 < m.len() {
            m[i] * (1.0 - f) + m[i + 1] * f
        } else {
            m[i]
        }
    };
    let ok = stats
        .iter()
        .filter(|s| (s.final_coverage_sim - s.final_coverage_rec).abs() <= tol)
        .count();
    (q(0.5), q(0.9), ok as f64 / stats.len() as f64)
}
