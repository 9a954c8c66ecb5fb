//! The obstacle protocol on the shipped maze policy: both placements give a free cell that is
//! neither start nor goal and lies within reach of the policy's horizon, the same cell every
//! time for a seed; the uniform draw is not always the nearest cell.

use ipso_envs::maze::MazeLayout;
use ipso_eval::maze::{Placement, make_trials, obstacle_on_policy_path};
use ipso_policy::DiffusionPolicy;

#[test]
fn placements_are_free_path_cells_within_the_horizon_and_seeded() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let policy = DiffusionPolicy::load(std::path::Path::new(dir)).expect("shipped maze policy");
    let layout = MazeLayout::large();
    // The largest displacement the policy can produce per step, times the executed steps.
    let max_step = policy
        .meta
        .action_normalizer
        .min
        .iter()
        .chain(&policy.meta.action_normalizer.max)
        .fold(0.0f32, |m, v| m.max(v.abs())) as f64
        * std::f64::consts::SQRT_2;
    let reach = max_step * (policy.horizon() - policy.meta.obs_steps + 1) as f64 + 0.5;
    let mut differ = 0;
    for trial in make_trials(&layout, 12, 3) {
        let mut cells = Vec::new();
        for placement in [Placement::Uniform, Placement::Nearest] {
            let c = obstacle_on_policy_path(&layout, &trial, &policy, 3, placement)
                .unwrap()
                .expect("the policy's path leaves the start cell");
            let again = obstacle_on_policy_path(&layout, &trial, &policy, 3, placement).unwrap();
            assert_eq!(again, Some(c), "same seed, same cell");
            assert!(layout.is_free(c) && c != trial.start && c != trial.goal);
            let (s, p) = (MazeLayout::centre(trial.start), MazeLayout::centre(c));
            let d = (s[0] - p[0]).hypot(s[1] - p[1]);
            assert!(
                d <= reach,
                "trial {}: cell {c:?} is {d} cells away",
                trial.index
            );
            cells.push(c);
        }
        differ += usize::from(cells[0] != cells[1]);
    }
    assert!(differ > 0, "the uniform draw never left the nearest cell");
}
