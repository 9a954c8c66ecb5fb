//! Tests of the maze demonstration generator and its store.

use std::collections::BTreeSet;

use ipso_envs::Env;
use ipso_envs::maze::collision::{segment_hits_wall, wall_clearance};
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};

use super::*;

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-maze-demos-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn demonstrations_never_touch_walls_and_always_reach_their_goal() {
    let p = MazeDemoParams::default();
    for layout in [
        MazeLayout::large(),
        MazeLayout::medium(),
        MazeLayout::umaze(),
    ] {
        let demos = generate_maze_demos(&layout, &p, 60, 5, |_| {}).unwrap();
        let mut env = MazeEnv::new(layout.clone(), MazeParams::default()).unwrap();
        for (i, d) in demos.iter().enumerate() {
            assert_eq!(d.positions.len(), d.actions.len() + 1);
            // Independent clearance check: every sampled point keeps the margin ...
            for &x in &d.positions {
                assert!(
                    wall_clearance(&layout, x, 1.0) >= p.wall_margin,
                    "demo {i}: {x:?} near a wall"
                );
            }
            // ... and no step segment touches a wall even for a point agent.
            for w in d.positions.windows(2) {
                assert!(!segment_hits_wall(&layout, w[0], w[1], 0.0), "demo {i}");
            }
            for a in &d.actions {
                assert!(
                    a[0].hypot(a[1]) <= p.max_speed + 1e-12,
                    "demo {i}: step {a:?} too long"
                );
            }
            let last = d.positions[d.positions.len() - 1];
            assert!(
                (last[0] - d.goal[0]).hypot(last[1] - d.goal[1]) < 0.05,
                "demo {i} ends at the goal"
            );
            assert_eq!(layout.cell_of(d.positions[0]), Some(d.route[0]));
            assert_eq!(layout.cell_of(d.goal), Some(*d.route.last().unwrap()));
            // Replayed in the environment: no violation, success at the recorded step.
            env.reset_to(d.positions[0], d.goal).unwrap();
            let mut success_at = None;
            for (k, a) in d.actions.iter().enumerate() {
                let s = env.step(a);
                assert!(s.violation.is_none(), "demo {i} step {k}: {s:?}");
                if s.success {
                    success_at = Some(k + 1);
                    break;
                }
            }
            assert_eq!(success_at, Some(d.reached_at), "demo {i}");
        }
    }
}

#[test]
fn jittered_goals_and_near_wall_starts_keep_their_clearances() {
    let p = MazeDemoParams {
        start_jitter: 0.4,
        goal_jitter: 0.2,
        start_clearance: 0.05,
        ..MazeDemoParams::default()
    };
    let layout = MazeLayout::large();
    let demos = generate_maze_demos(&layout, &p, 80, 3, |_| {}).unwrap();
    let (mut off_centre_goals, mut near_wall_starts) = (0, 0);
    for (i, d) in demos.iter().enumerate() {
        let start = d.positions[0];
        let goal_cell = *d.route.last().unwrap();
        assert_eq!(layout.cell_of(d.goal), Some(goal_cell), "demo {i}");
        let c = MazeLayout::centre(goal_cell);
        let off = (d.goal[0] - c[0]).abs().max((d.goal[1] - c[1]).abs());
        assert!(
            off <= p.goal_jitter + 1e-12,
            "demo {i}: goal {off} off centre"
        );
        off_centre_goals += usize::from(off > 0.05);
        near_wall_starts += usize::from(wall_clearance(&layout, start, 1.0) < p.wall_margin);
        for &x in &d.positions {
            let near_start = (x[0] - start[0]).hypot(x[1] - start[1]) <= 1.0;
            let need = if near_start {
                p.start_clearance
            } else {
                p.wall_margin
            };
            assert!(
                wall_clearance(&layout, x, 1.0) >= need - 1e-9,
                "demo {i}: {x:?} nearer a wall than {need}"
            );
        }
        let last = d.positions[d.positions.len() - 1];
        assert!((last[0] - d.goal[0]).hypot(last[1] - d.goal[1]) < 0.05);
    }
    // The options do something: most goals leave the centre, many starts come near a wall.
    assert!(
        off_centre_goals > 40,
        "{off_centre_goals} of 80 goals off centre"
    );
    assert!(
        near_wall_starts > 10,
        "{near_wall_starts} of 80 starts near a wall"
    );
    // Out of range: a clearance above the margin, a jitter that would reach the wall.
    let bad = MazeDemoParams {
        start_clearance: 0.3,
        ..MazeDemoParams::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("start_clearance")
    );
    let bad = MazeDemoParams {
        goal_jitter: 0.3,
        ..MazeDemoParams::default()
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("goal_jitter")
    );
}

#[test]
fn demonstrations_start_from_rest_and_end_with_a_hold() {
    let p = MazeDemoParams::default();
    let demos = generate_maze_demos(&MazeLayout::large(), &p, 30, 1, |_| {}).unwrap();
    for d in &demos {
        let speed = |a: &[f64; 2]| a[0].hypot(a[1]);
        assert!(speed(&d.actions[0]) <= p.accel.1 + 1e-12);
        let tail = &d.actions[d.len() - p.hold_steps.0..];
        assert!(
            tail.iter().all(|a| speed(a) < 0.01),
            "hold steps are near zero: {tail:?}"
        );
        let cruise = d.actions.iter().map(speed).fold(0.0, f64::max);
        assert!(
            cruise >= p.speed.0 * 0.85 || d.route.len() <= 3,
            "reaches cruise speed: {cruise}"
        );
    }
}

#[test]
fn same_seed_same_demos_and_prefixes_agree() {
    let (l, p) = (MazeLayout::large(), MazeDemoParams::default());
    let a = generate_maze_demos(&l, &p, 12, 42, |_| {}).unwrap();
    let b = generate_maze_demos(&l, &p, 12, 42, |_| {}).unwrap();
    assert_eq!(a, b);
    let prefix = generate_maze_demos(&l, &p, 5, 42, |_| {}).unwrap();
    assert_eq!(&a[..5], &prefix[..]);
    let c = generate_maze_demos(&l, &p, 12, 43, |_| {}).unwrap();
    assert_ne!(a, c);
    let mut calls = Vec::new();
    generate_maze_demos(&l, &p, 3, 0, |k| calls.push(k)).unwrap();
    assert_eq!(calls, vec![1, 2, 3]);
}

#[test]
fn one_pair_gets_varied_routes_speeds_and_paths() {
    // (7,1) -> (1,10) in the large maze has several routes within 4 extra moves.
    let (l, p) = (MazeLayout::large(), MazeDemoParams::default());
    let mut routes = BTreeSet::new();
    let mut lengths = Vec::new();
    let mut rng = episode_rng(9, 0);
    let first = generate_demo(&l, (7, 1), (1, 10), &p, &mut rng).unwrap();
    for _ in 0..40 {
        let d = generate_demo(&l, (7, 1), (1, 10), &p, &mut rng).unwrap();
        assert_ne!(d.positions, first.positions);
        routes.insert(d.route.clone());
        lengths.push(d.len());
    }
    assert!(routes.len() >= 2, "different routes: {}", routes.len());
    let (lo, hi) = (lengths.iter().min().unwrap(), lengths.iter().max().unwrap());
    assert!(
        *hi as f64 > *lo as f64 * 1.3,
        "durations vary with speed: {lo}..{hi}"
    );
}

#[test]
fn episodes_pack_position_goal_and_displacement() {
    let l = MazeLayout::umaze();
    let demos = generate_maze_demos(&l, &MazeDemoParams::default(), 4, 3, |_| {}).unwrap();
    let eps = demos_to_episodes(&demos).unwrap();
    assert_eq!((eps.obs_dim, eps.action_dim, eps.num_episodes()), (4, 2, 4));
    assert_eq!(eps.len(), demos.iter().map(MazeDemo::len).sum::<usize>());
    for (i, d) in demos.iter().enumerate() {
        let r = eps.episode_range(i);
        assert_eq!(r.len(), d.len());
        for k in r.clone() {
            let o = &eps.obs[k * 4..k * 4 + 4];
            assert_eq!([o[2], o[3]], [d.goal[0] as f32, d.goal[1] as f32]);
            if k + 1 < r.end {
                let next = &eps.obs[(k + 1) * 4..(k + 1) * 4 + 2];
                let a = &eps.actions[k * 2..k * 2 + 2];
                assert!(
                    (o[0] + a[0] - next[0]).abs() < 1e-5 && (o[1] + a[1] - next[1]).abs() < 1e-5
                );
            }
        }
    }
}

#[test]
fn zarr_store_round_trips_with_info() {
    let l = MazeLayout::medium();
    let p = MazeDemoParams::default();
    let eps = generate_maze_episodes(&l, &p, 6, 11).unwrap();
    let dir = tmp("roundtrip");
    save_maze_demos(&dir, &eps).unwrap();
    let info = MazeDemoInfo {
        layout_name: "medium".into(),
        layout: l.to_text(),
        seed: 11,
        episodes: 6,
        steps: eps.len(),
        params: p.clone(),
    };
    write_demo_info(&dir, &info).unwrap();
    assert_eq!(load_maze_demos(&dir).unwrap(), eps);
    assert_eq!(read_demo_info(&dir).unwrap(), Some(info));
    // Overwriting with a smaller dataset replaces it whole.
    let small = generate_maze_episodes(&l, &p, 2, 12).unwrap();
    save_maze_demos(&dir, &small).unwrap();
    assert_eq!(load_maze_demos(&dir).unwrap(), small);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_stores_and_settings_are_clear_errors() {
    let missing = tmp("missing");
    assert!(matches!(load_maze_demos(&missing), Err(DemoError::Zarr(_))));
    assert_eq!(read_demo_info(&missing).unwrap(), None);
    // Episode ends that do not cover the steps.
    let dir = tmp("bad");
    let eps =
        generate_maze_episodes(&MazeLayout::umaze(), &MazeDemoParams::default(), 2, 0).unwrap();
    save_maze_demos(&dir, &eps).unwrap();
    crate::zarr::write_i64(&dir, "meta/episode_ends", &[3], &[1]).unwrap();
    let e = load_maze_demos(&dir).unwrap_err();
    assert!(
        matches!(e, DemoError::BadStore { .. }) && e.to_string().contains("step count"),
        "{e}"
    );
    crate::zarr::write_f32(&dir, "data/goal", &[0.0; 3], &[3]).unwrap();
    assert!(
        load_maze_demos(&dir)
            .unwrap_err()
            .to_string()
            .contains("data/goal")
    );
    std::fs::remove_dir_all(&dir).unwrap();
    for bad in [
        MazeDemoParams {
            speed: (0.2, 0.1),
            ..Default::default()
        },
        MazeDemoParams {
            max_speed: 0.1,
            ..Default::default()
        },
        MazeDemoParams {
            lateral: 0.45,
            ..Default::default()
        },
        MazeDemoParams {
            hold_steps: (5, 2),
            ..Default::default()
        },
        MazeDemoParams {
            wall_margin: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(
            matches!(bad.validate(), Err(DemoError::Param { .. })),
            "{bad:?}"
        );
    }
    let l = MazeLayout::umaze();
    assert!(matches!(
        generate_maze_demos(&l, &MazeDemoParams::default(), 0, 0, |_| {}),
        Err(DemoError::NoEpisodes)
    ));
    let mut rng = episode_rng(0, 0);
    assert!(matches!(
        generate_demo(&l, (2, 2), (1, 1), &MazeDemoParams::default(), &mut rng),
        Err(DemoError::NoRoute(..))
    ));
}

#[test]
fn demo_figure_draws_each_demo() {
    let l = MazeLayout::large();
    let demos = generate_maze_demos(&l, &MazeDemoParams::default(), 6, 2, |_| {}).unwrap();
    let img = demo_figure(&l, &demos).render().unwrap();
    assert_eq!(img.dimensions(), (12 * 40, 9 * 40));
    if let Ok(out) = std::env::var("IPSO_MAZE_DEMO_PNG") {
        demo_figure(&l, &demos).save_png(out).unwrap();
    }
    // The first demo's colour appears at its path's midpoint.
    let m = demos[0].positions[demos[0].positions.len() / 2];
    let px = img
        .get_pixel(((m[1] + 0.5) * 40.0) as u32, ((m[0] + 0.5) * 40.0) as u32)
        .0;
    assert_ne!(px, [255, 255, 255]);
}
