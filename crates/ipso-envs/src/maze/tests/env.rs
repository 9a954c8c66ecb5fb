//! Behaviour tests of the maze environment: resets, dynamics, walls, obstacles, goal, limit.

use crate::maze::path::{diameter, shortest_path};
use crate::maze::*;
use crate::{Env, Violation};

fn env(layout: MazeLayout) -> MazeEnv {
    MazeEnv::new(layout, MazeParams::default()).unwrap()
}

#[test]
fn reset_is_seeded_and_draws_distinct_free_cells() {
    let mut e = env(MazeLayout::large());
    let a = e.reset(11);
    let b = e.reset(11);
    assert_eq!(a, b);
    let mut distinct = std::collections::HashSet::new();
    for seed in 0..200 {
        let o = e.reset(seed);
        assert_ne!(o.pos, o.goal);
        assert!(e.layout().is_free_point(o.pos) && e.layout().is_free_point(o.goal));
        assert_eq!(
            o.pos,
            [o.pos[0].round(), o.pos[1].round()],
            "starts at a cell centre"
        );
        distinct.insert((
            o.pos[0] as i64,
            o.pos[1] as i64,
            o.goal[0] as i64,
            o.goal[1] as i64,
        ));
    }
    assert!(
        distinct.len() > 150,
        "seeds give varied episodes: {}",
        distinct.len()
    );
}

#[test]
fn default_step_limit_is_twice_the_diameter_at_the_slowest_speed() {
    let l = MazeLayout::large();
    let d = diameter(&l);
    let e = env(l);
    assert_eq!(
        e.max_steps(),
        (2.0 * d as f64 / SLOWEST_EXPERT_SPEED).ceil() as usize
    );
    assert_eq!(d, 19, "large maze diameter (doc of MazeParams::max_steps)");
}

#[test]
fn dynamics_add_the_clipped_displacement() {
    let mut e = env(MazeLayout::large());
    e.reset_to([3.0, 1.0], [3.0, 6.0]).unwrap();
    let s = e.step(&[0.0, 0.15]);
    assert_eq!(s.obs.pos, [3.0, 1.15]);
    assert!(!s.success && s.violation.is_none());
    // 0.3 x (0.6, 0.8) has norm 0.3: clipped to 0.2 along the same direction.
    let s = e.step(&[0.18, 0.24]);
    assert!((s.obs.pos[0] - 3.12).abs() < 1e-12 && (s.obs.pos[1] - 1.31).abs() < 1e-12);
    // Non-finite actions do not move the agent.
    let s = e.step(&[f64::NAN, 0.1]);
    assert!((s.obs.pos[1] - 1.31).abs() < 1e-12);
    assert_eq!(e.steps(), 3);
    assert_eq!(e.trajectory().len(), 4);
}

#[test]
fn goal_is_reached_within_half_a_cell() {
    let mut e = env(MazeLayout::large());
    e.reset_to([3.0, 1.0], [3.0, 2.0]).unwrap();
    let mut n = 0;
    loop {
        let s = e.step(&[0.0, 0.1]);
        n += 1;
        if s.success {
            // Distance 1 - 0.1 n <= 0.5 first at n = 5 (col 1.5).
            assert!((s.obs.pos[1] - 1.5).abs() < 1e-9);
            break;
        }
        assert!(n < 5, "not yet within 0.5 after {n} steps");
    }
    assert_eq!(n, 5);
    assert!(e.is_done());
    // Further steps change nothing.
    let again = e.step(&[0.0, 0.1]);
    assert!(again.success && (again.obs.pos[1] - 1.5).abs() < 1e-9);
}

#[test]
fn wall_contact_stops_the_agent_and_reports_a_violation() {
    let mut e = env(MazeLayout::large());
    // (1,1) free, (1,0) wall: moving left from col 1.0 hits the wall edge at col 0.5.
    e.reset_to([1.0, 1.0], [3.0, 6.0]).unwrap();
    for _ in 0..2 {
        assert!(e.step(&[0.0, -0.2]).violation.is_none());
    }
    let s = e.step(&[0.0, -0.2]);
    assert_eq!(s.violation, Some(Violation::Wall));
    assert!(!s.success);
    assert!(
        (s.obs.pos[1] - 0.5).abs() < 1e-12,
        "stops at the touch point: {:?}",
        s.obs.pos
    );
    assert!(e.is_done() && !e.timed_out());
}

#[test]
fn diagonal_step_past_a_wall_corner_is_a_violation() {
    // Large maze: (1,3), (1,4), (2,4) free, (2,3) wall; its corner (1.5, 3.5) sticks out.
    let mut e = env(MazeLayout::large());
    assert!(e.layout().is_wall(2, 3) && e.layout().is_free((1, 3)) && e.layout().is_free((2, 4)));
    // From cell (1,3) to cell (2,4): both end points free, but the segment is inside wall
    // (2,3) for t in [0.05/0.11, 0.10/0.14].
    e.reset_to([1.45, 3.4], [3.0, 6.0]).unwrap();
    assert!(e.layout().is_free_point([1.56, 3.54]));
    let s = e.step(&[0.11, 0.14]);
    assert_eq!(s.violation, Some(Violation::Wall));
    assert!(
        (s.obs.pos[0] - 1.5).abs() < 1e-9,
        "stops where it enters: {:?}",
        s.obs.pos
    );
    // The same step from further right stays in free cells (1,4)->(2,4) and never touches.
    e.reset_to([1.4, 3.75], [3.0, 6.0]).unwrap();
    assert!(e.step(&[0.15, 0.05]).violation.is_none());
}

#[test]
fn obstacles_violate_along_the_segment_and_have_a_signed_distance() {
    let mut e = env(MazeLayout::large());
    e.reset_to([3.0, 1.0], [3.0, 6.0]).unwrap();
    e.add_obstacle((3, 2)).unwrap();
    assert_eq!(
        e.add_obstacle((0, 0)),
        Err(MazeError::ObstacleNotFree(0, 0))
    );
    assert!((e.obstacle_distance([3.0, 1.0]) - 0.5).abs() < 1e-12);
    let (d, g) = e.obstacle_distance_grad([3.0, 1.2]);
    assert!((d - 0.3).abs() < 1e-12 && g == [0.0, -1.0]);
    assert!(e.obstacles().contains_point([3.2, 2.4]));
    e.step(&[0.0, 0.2]);
    e.step(&[0.0, 0.2]);
    let s = e.step(&[0.0, 0.2]); // 1.4 -> 1.6 crosses the obstacle edge at 1.5
    assert_eq!(s.violation, Some(Violation::Obstacle));
    assert!((s.obs.pos[1] - 1.5).abs() < 1e-12);
    // A reset clears obstacles.
    e.reset(3);
    assert!(e.obstacles().is_empty());
}

#[test]
fn step_limit_ends_the_episode() {
    let p = MazeParams {
        max_steps: Some(3),
        ..MazeParams::default()
    };
    let mut e = MazeEnv::new(MazeLayout::umaze(), p).unwrap();
    e.reset_to_cells((1, 1), (3, 1)).unwrap();
    for _ in 0..3 {
        assert!(!e.is_done());
        e.step(&[0.0, 0.0]);
    }
    assert!(e.is_done() && e.timed_out());
    assert_eq!(e.step(&[0.0, 0.1]).obs.pos, [1.0, 1.0]);
}

#[test]
fn bad_params_and_points_are_errors() {
    for p in [
        MazeParams {
            max_step: 0.0,
            ..MazeParams::default()
        },
        MazeParams {
            goal_tolerance: f64::NAN,
            ..MazeParams::default()
        },
        MazeParams {
            agent_radius: 0.5,
            ..MazeParams::default()
        },
        MazeParams {
            max_steps: Some(0),
            ..MazeParams::default()
        },
    ] {
        assert!(matches!(
            MazeEnv::new(MazeLayout::umaze(), p),
            Err(MazeError::Param { .. })
        ));
    }
    let mut e = env(MazeLayout::umaze());
    assert!(matches!(
        e.reset_to([2.0, 2.0], [1.0, 1.0]),
        Err(MazeError::BadPoint { what: "start", .. })
    ));
    assert!(matches!(
        e.reset_to([1.0, 1.0], [f64::NAN, 1.0]),
        Err(MazeError::BadPoint { what: "goal", .. })
    ));
    // Inside a free cell but on the wall edge.
    assert!(e.reset_to([1.0, 0.5], [1.0, 3.0]).is_err());
}

#[test]
fn following_a_shortest_route_reaches_every_goal_without_touching_walls() {
    let l = MazeLayout::large();
    let mut e = env(l.clone());
    for seed in 0..40 {
        let o = e.reset(seed);
        let (s, g) = (l.cell_of(o.pos).unwrap(), l.cell_of(o.goal).unwrap());
        let route = shortest_path(&l, s, g).unwrap();
        let mut success = false;
        'walk: for w in route.windows(2) {
            let d = [
                (w[1].0 as f64 - w[0].0 as f64) * 0.2,
                (w[1].1 as f64 - w[0].1 as f64) * 0.2,
            ];
            for _ in 0..5 {
                let st = e.step(&d);
                assert!(st.violation.is_none(), "seed {seed}: {st:?}");
                if st.success {
                    success = true;
                    break 'walk;
                }
            }
        }
        assert!(success, "seed {seed}");
    }
}

#[test]
fn positions_from_displacements_are_cumulative_sums() {
    let p = positions_from_displacements([1.0, 2.0], &[[0.1, 0.0], [0.0, -0.2]]);
    assert_eq!(p.len(), 3);
    assert!((p[2][0] - 1.1).abs() < 1e-12 && (p[2][1] - 1.8).abs() < 1e-12);
}
