//! The obstacle protocol on the shipped maze policy: both placements give a free cell that is
//! neither start nor goal, leaves the goal reachable and lies within reach of the policy's
//! horizon, the same cell every time for a seed; the uniform draw is not always the nearest
//! cell; trials keep their start and goal unless no path cell qualifies.

use ipso_envs::maze::MazeLayout;
use ipso_envs::maze::path::reachable_avoiding;
use ipso_eval::maze::{Placement, make_trials, obstacle_trials};
use ipso_policy::DiffusionPolicy;

#[test]
fn placements_are_free_path_cells_within_the_horizon_and_seeded() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let policy = DiffusionPolicy::load(std::path::Path::new(dir)).expect("shipped maze policy");
    let layout = MazeLayout::large();
    // The largest displacement the policy can produce per step, times the predicted steps.
    let max_step = policy
        .meta
        .action_normalizer
        .min
        .iter()
        .chain(&policy.meta.action_normalizer.max)
        .fold(0.0f32, |m, v| m.max(v.abs())) as f64
        * std::f64::consts::SQRT_2;
    let reach = max_step * (policy.horizon() - policy.meta.obs_steps + 1) as f64 + 0.5;
    let n = 24;
    let plain = make_trials(&layout, n, 3);
    let mut placed = Vec::new();
    for placement in [Placement::Uniform, Placement::Nearest] {
        let trials = obstacle_trials(&layout, &policy, n, 3, placement).unwrap();
        assert_eq!(
            trials,
            obstacle_trials(&layout, &policy, n, 3, placement).unwrap()
        );
        let mut kept = 0;
        for ((t, c), p) in trials.iter().zip(&plain) {
            assert_eq!(t.index, p.index);
            kept += usize::from(t.start == p.start && t.goal == p.goal);
            assert!(layout.is_free(t.start) && layout.is_free(t.goal) && t.start != t.goal);
            assert!(layout.is_free(*c) && *c != t.start && *c != t.goal);
            assert!(
                reachable_avoiding(&layout, t.start, t.goal, &[*c]),
                "trial {}: the obstacle {c:?} cuts the goal off",
                t.index
            );
            let (s, q) = (MazeLayout::centre(t.start), MazeLayout::centre(*c));
            let d = (s[0] - q[0]).hypot(s[1] - q[1]);
            assert!(
                d <= reach,
                "trial {}: cell {c:?} is {d} cells away",
                t.index
            );
        }
        assert!(
            kept >= n / 2,
            "{placement:?}: only {kept} of {n} trials kept their cells"
        );
        placed.push(trials);
    }
    let differ = placed[0]
        .iter()
        .zip(&placed[1])
        .filter(|(u, v)| u.0 == v.0 && u.1 != v.1)
        .count();
    assert!(differ > 0, "the uniform draw never left the nearest cell");
}
