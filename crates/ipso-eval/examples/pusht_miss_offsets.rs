//! How do PushT trials miss the goal? For every trial of an episodes file (`ipso eval pusht …
//! --episodes FILE`): the last observed block pose as an offset from the goal in the goal's
//! own frame (x along the crossbar, y along the stem, pixels; angle in degrees), and the mean
//! and spread of those offsets over the successes and over the failures. A bias in the
//! failures' offsets says which correction the policy fails to make.
//!
//! `cargo run --release -p ipso-eval --example pusht_miss_offsets -- runs/ep.jsonl`

use ipso_dynamics::pusht::data::read_recorded_episodes;
use ipso_envs::pusht::PushTParams;
use ipso_envs::pusht::keypoints::pose_from_obs;
use ipso_envs::pusht::shape::wrap_angle;

/// Mean and standard deviation of each of the three offset components.
fn mean_sd(rows: &[[f64; 3]]) -> ([f64; 3], [f64; 3]) {
    let n = rows.len() as f64;
    let mean: [f64; 3] = std::array::from_fn(|k| rows.iter().map(|r| r[k]).sum::<f64>() / n);
    let sd = std::array::from_fn(|k| {
        (rows.iter().map(|r| (r[k] - mean[k]).powi(2)).sum::<f64>() / n).sqrt()
    });
    (mean, sd)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let file = std::env::args()
        .nth(1)
        .ok_or("usage: pusht_miss_offsets EPISODES.jsonl (from ipso eval pusht --episodes)")?;
    let goal = PushTParams::default().goal();
    let (s, c) = (-goal.angle).sin_cos();
    let mut by_outcome: [Vec<[f64; 3]>; 2] = [Vec::new(), Vec::new()];
    for ep in read_recorded_episodes(file.as_ref())? {
        let last = ep.obs.last().ok_or("an episode without observations")?;
        let obs: Vec<f64> = last.iter().map(|&v| v as f64).collect();
        let (pose, _) = pose_from_obs(&obs);
        let (dx, dy) = (pose.x - goal.x, pose.y - goal.y);
        let offset = [
            c * dx - s * dy,
            s * dx + c * dy,
            wrap_angle(pose.angle - goal.angle).to_degrees(),
        ];
        let success = ep
            .success
            .ok_or("episodes written before outcomes were recorded")?;
        if !success {
            println!(
                "failure, trial {:2}: offset ({:6.1}, {:6.1}) px, angle {:6.2} deg",
                ep.trial, offset[0], offset[1], offset[2]
            );
        }
        by_outcome[usize::from(success)].push(offset);
    }
    for (rows, name) in by_outcome.iter().zip(["failures", "successes"]) {
        if rows.is_empty() {
            continue;
        }
        let (m, sd) = mean_sd(rows);
        println!(
            "{name} ({}): mean offset ({:.2}, {:.2}) px, angle {:.2} deg; sd ({:.2}, {:.2}) px, {:.2} deg",
            rows.len(),
            m[0],
            m[1],
            m[2],
            sd[0],
            sd[1],
            sd[2]
        );
    }
    Ok(())
}
