//! How close do the human PushT demonstrations get to the goal? For each of the 206
//! demonstrations: the coverage of its recorded states (largest and last) and the coverage after
//! its last action, replayed in the port (the state after it is not recorded). Success needs
//! coverage above 0.95, so this bounds what imitation alone shows the policy.
//!
//! `IPSO_DATA_DIR=… cargo run --release -p ipso-eval --example pusht_demo_coverage`

use ipso_data::pusht::{PushTDataset, store_path};
use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::replay::replay;
use ipso_envs::pusht::{Pose, PushT, PushTParams};

/// The 10th, 50th and 90th percentiles and the largest value.
fn percentiles(mut v: Vec<f64>) -> String {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    format!(
        "p10 {:.3}, median {:.3}, p90 {:.3}, max {:.3}",
        v[n / 10],
        v[n / 2],
        v[n * 9 / 10],
        v[n - 1]
    )
}

/// The percentiles of a set of coverages and how many pass the success coverage.
fn quantiles(v: Vec<f64>) -> String {
    let passed = v.iter().filter(|&&c| c > 0.95).count();
    let n = v.len();
    format!("{}; above 0.95: {passed} of {n}", percentiles(v))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let ds = PushTDataset::load(&store_path(None)?, false)?;
    let params = PushTParams::default();
    let goal = params.goal();
    // The agent's centre stays this far inside the wall lines (5 and 506 px).
    let inset = params.wall_radius + params.agent_radius;
    let wall_ends = params.walls.iter().flatten().copied();
    let (lo, hi) = (
        wall_ends.clone().fold(f64::INFINITY, f64::min) + inset,
        wall_ends.fold(f64::NEG_INFINITY, f64::max) - inset,
    );
    let mut env = PushT::new(params);
    let (mut largest, mut last, mut after) = (Vec::new(), Vec::new(), Vec::new());
    let (mut dx, mut dy) = (0.0, 0.0);
    for i in 0..ds.num_episodes() {
        let states = ds.episode_states(i)?;
        let cov: Vec<f64> = states
            .iter()
            .map(|s| coverage(&Pose::new(s[2], s[3], s[4]), &goal))
            .collect();
        largest.push(cov.iter().copied().fold(0.0, f64::max));
        last.push(*cov.last().ok_or("an empty demonstration")?);
        let s = states[states.len() - 1];
        dx += s[2] - goal.x;
        dy += s[3] - goal.y;
        let actions = ds.episode_actions(i)?;
        replay(&mut env, &states, &actions, |_| {})?;
        env.try_step(*actions.last().ok_or("no actions")?)?;
        after.push(coverage(&env.block_pose(), &goal));
    }
    let n = ds.num_episodes() as f64;
    println!("{} demonstrations", ds.num_episodes());
    println!(
        "largest coverage of the recorded states: {}",
        quantiles(largest)
    );
    println!(
        "coverage of the last recorded state:     {}",
        quantiles(last)
    );
    println!(
        "coverage after the last action (port):   {}",
        quantiles(after)
    );
    println!(
        "mean offset of the last block position from the goal: ({:.2}, {:.2}) px",
        dx / n,
        dy / n
    );
    // The rigid motions that lay each demonstration's last pose on the goal (data option
    // `align_to_goal`), and how many moved agent positions leave the walled square.
    let motions = ds.goal_alignments(&goal)?;
    let turns = motions
        .iter()
        .map(|m| m.turn().abs().to_degrees())
        .collect();
    let shifts = motions.iter().map(|m| m.shift()).collect();
    let aligned = ds.goal_aligned_keypoint_episodes(&goal)?;
    let outside = aligned
        .obs
        .chunks_exact(20)
        .filter(|o| {
            [o[18], o[19]]
                .iter()
                .any(|&v| (v as f64) < lo || (v as f64) > hi)
        })
        .count();
    println!("goal alignment turn (degrees): {}", percentiles(turns));
    println!("goal alignment shift (px):     {}", percentiles(shifts));
    println!(
        "aligned agent positions outside [{lo}, {hi}]: {outside} of {} steps",
        ds.len()
    );
    Ok(())
}
