//! Open-loop prediction errors on recorded demonstrations: from every start of a held-out
//! episode, feed the recorded actions to a model and compare its predicted block keypoints
//! with the recorded ones after k steps (and its predicted agent position with the recorded
//! one); plus the "nothing moves" baseline model.

use super::{OBS_DIM, PLAN_STATE_DIM, agent_velocity, planning_state};
use crate::DynamicsModel;
use ipso_data::pusht::PushTDataset;
use ipso_envs::pusht::PushTParams;
use rayon::prelude::*;
use serde::Serialize;

/// The trivial model: every predicted step repeats obs_t (nothing moves).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoMotion;

impl DynamicsModel for NoMotion {
    fn state_dim(&self) -> usize {
        PLAN_STATE_DIM
    }

    fn predicted_dim(&self) -> usize {
        OBS_DIM
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        out.clear();
        for _ in 0..actions.len() / 2 {
            out.extend_from_slice(&state[OBS_DIM..2 * OBS_DIM]);
        }
        let _ = horizon;
    }
}

/// Mean and median block keypoint error (px) after each horizon, over all windows.
#[derive(Debug, Clone, Serialize)]
pub struct ErrorRow {
    /// Model name.
    pub model: String,
    /// Steps ahead.
    pub horizons: Vec<usize>,
    /// Mean over windows of the mean Euclidean error of the 9 keypoints, per horizon.
    pub mean_px: Vec<f64>,
    /// Median over windows, per horizon.
    pub median_px: Vec<f64>,
    /// Mean over windows of the agent position's error, per horizon.
    pub agent_mean_px: Vec<f64>,
    /// Windows (start steps) evaluated.
    pub windows: usize,
}

/// Mean Euclidean distance of the 9 block keypoints of two observations.
pub fn keypoint_error(a: &[f64], b: &[f64]) -> f64 {
    (0..9)
        .map(|k| ((a[2 * k] - b[2 * k]).powi(2) + (a[2 * k + 1] - b[2 * k + 1]).powi(2)).sqrt())
        .sum::<f64>()
        / 9.0
}

/// Planning state at step `t` of a recorded episode (obs, actions), velocity from the PD law.
pub fn recorded_state(
    params: &PushTParams,
    obs: &[[f64; OBS_DIM]],
    actions: &[[f64; 2]],
    t: usize,
) -> Vec<f64> {
    let prev = &obs[t.saturating_sub(1)];
    let vel = if t == 0 {
        [0.0, 0.0]
    } else {
        agent_velocity(
            params,
            [prev[18], prev[19]],
            [obs[t][18], obs[t][19]],
            actions[t - 1],
        )
    };
    planning_state(prev, &obs[t], vel)
}

/// Errors of `model` on the episodes `ids`, every start with `max(horizons)` recorded steps
/// ahead.
pub fn open_loop_errors(
    name: &str,
    model: &(dyn DynamicsModel + Sync),
    ds: &PushTDataset,
    ids: &[usize],
    horizons: &[usize],
    params: &PushTParams,
) -> ErrorRow {
    let h = horizons.iter().copied().max().unwrap_or(1);
    let mut jobs = Vec::new();
    for &i in ids {
        let r = ds.episode_range(i).expect("episode index in range");
        let obs: Vec<[f64; OBS_DIM]> = r
            .clone()
            .map(|t| ds.keypoint_obs(t).map(|v| v as f64))
            .collect();
        let act: Vec<[f64; 2]> = r
            .map(|t| [ds.action[2 * t] as f64, ds.action[2 * t + 1] as f64])
            .collect();
        for t in 0..obs.len().saturating_sub(h) {
            jobs.push((
                recorded_state(params, &obs, &act, t),
                act[t..t + h].to_vec(),
                obs[t + 1..=t + h].to_vec(),
            ));
        }
    }
    let errs: Vec<Vec<f64>> = jobs
        .par_iter()
        .map(|(state, act, truth)| {
            let seq: Vec<f32> = act
                .iter()
                .flat_map(|a| [a[0] as f32, a[1] as f32])
                .collect();
            let mut out = Vec::new();
            model.predict(state, &seq, h, &mut out);
            let at = |k: usize| &out[(k - 1) * OBS_DIM..k * OBS_DIM];
            let agent = |k: usize| {
                let (p, q) = (at(k), &truth[k - 1]);
                (p[18] - q[18]).hypot(p[19] - q[19])
            };
            let block = horizons
                .iter()
                .map(|&k| keypoint_error(at(k), &truth[k - 1]));
            block.chain(horizons.iter().map(|&k| agent(k))).collect()
        })
        .collect();
    let n = errs.len();
    let (mut mean_px, mut median_px) = (Vec::new(), Vec::new());
    let agent_mean_px = (0..horizons.len())
        .map(|j| errs.iter().map(|e| e[horizons.len() + j]).sum::<f64>() / n.max(1) as f64)
        .collect();
    for j in 0..horizons.len() {
        let mut col: Vec<f64> = errs.iter().map(|e| e[j]).collect();
        mean_px.push(col.iter().sum::<f64>() / n.max(1) as f64);
        col.sort_by(f64::total_cmp);
        median_px.push(if n == 0 {
            f64::NAN
        } else if n % 2 == 1 {
            col[n / 2]
        } else {
            0.5 * (col[n / 2 - 1] + col[n / 2])
        });
    }
    ErrorRow {
        model: name.to_string(),
        horizons: horizons.to_vec(),
        mean_px,
        median_px,
        agent_mean_px,
        windows: n,
    }
}

/// A markdown table of error rows.
pub fn markdown(rows: &[ErrorRow]) -> String {
    let Some(first) = rows.first() else {
        return String::new();
    };
    let mut s = String::from("| model |");
    for k in &first.horizons {
        s += &format!(" {k}-step mean px | {k}-step median px |");
    }
    for k in &first.horizons {
        s += &format!(" agent {k}-step mean px |");
    }
    s += " windows |\n|---|";
    for _ in &first.horizons {
        s += "---:|---:|---:|";
    }
    s += "---:|\n";
    for r in rows {
        s += &format!("| {} |", r.model);
        for (m, d) in r.mean_px.iter().zip(&r.median_px) {
            s += &format!(" {m:.2} | {d:.2} |");
        }
        for a in &r.agent_mean_px {
            s += &format!(" {a:.2} |");
        }
        s += &format!(" {} |\n", r.windows);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_motion_repeats_the_current_observation() {
        let prev = vec![1.0; 20];
        let cur: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let s = planning_state(&prev, &cur, [0.0, 0.0]);
        let mut out = Vec::new();
        NoMotion.predict(&s, &[0.0; 12], 3, &mut out);
        assert_eq!(out.len(), 2 * 3 * 20);
        assert_eq!(out[40..60], cur[..]);
        assert_eq!(keypoint_error(&out[..20], &cur), 0.0);
        let mut moved = cur.clone();
        moved[0] += 9.0;
        assert!((keypoint_error(&moved, &cur) - 1.0).abs() < 1e-12);
    }
}
