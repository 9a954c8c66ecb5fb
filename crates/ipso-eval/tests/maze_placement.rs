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

#[test]
fn horizon_placement_draws_free_cells_within_one_horizon_and_records_blocking() {
    use ipso_envs::maze::path::bfs_distances;
    use ipso_eval::maze::{HORIZON_SPEED, horizon_moves, placed_trials};
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let policy = DiffusionPolicy::load(std::path::Path::new(dir)).expect("shipped maze policy");
    // The speed is the demonstration generator's mean cruise speed.
    let demo = ipso_data::maze_demos::MazeDemoParams::default();
    assert!((HORIZON_SPEED - (demo.speed.0 + demo.speed.1) / 2.0).abs() < 1e-12);
    // 32-step sequences with 2 observation steps: 31 predicted steps × 0.14 = 4.34 → 4 moves.
    let moves = horizon_moves(&policy);
    assert_eq!(moves, 4);
    let layout = MazeLayout::large();
    let n = 40;
    let placement = Placement::Horizon { moves };
    let trials = placed_trials(&layout, &policy, n, 5, placement).unwrap();
    assert_eq!(
        trials,
        placed_trials(&layout, &policy, n, 5, placement).unwrap()
    );
    let mut blocking = 0;
    for t in &trials {
        let (s, g, c) = (t.trial.start, t.trial.goal, t.cell);
        assert!(
            layout.is_free(c) && c != s && c != g,
            "trial {}",
            t.trial.index
        );
        assert!(reachable_avoiding(&layout, s, g, &[c]));
        let d = bfs_distances(&layout, s)[c.0 * layout.cols() + c.1];
        assert!(
            d.is_some_and(|d| (1..=moves).contains(&d)),
            "{c:?} is {d:?} moves away"
        );
        blocking += usize::from(t.blocks_policy);
    }
    // Some cells lie on the policy's predicted path and most do not.
    assert!(
        blocking > 0 && blocking < n / 2,
        "{blocking} of {n} block the policy"
    );
    // The path placements always block the policy's predicted path.
    let path = placed_trials(&layout, &policy, 8, 5, Placement::Uniform).unwrap();
    assert!(path.iter().all(|t| t.blocks_policy));
}
