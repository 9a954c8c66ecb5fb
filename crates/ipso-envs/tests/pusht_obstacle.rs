//! PushT obstacles: signed distances, the placement protocol, violation detection, and their
//! presence in visualisation frames but not in policy images. Also coverage by hand.

use ipso_envs::Violation;
use ipso_envs::pusht::coverage::{convex_intersection_area, coverage};
use ipso_envs::pusht::obstacle::t_signed_distance;
use ipso_envs::pusht::render::{OBSTACLE, render_image};
use ipso_envs::pusht::{
    Contact, Obstacle, ObstacleError, ObstacleSampler, Pose, PushT, PushTParams,
};

#[test]
fn convex_intersection_by_hand() {
    let a = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]];
    let b = [[1.0, 1.0], [3.0, 1.0], [3.0, 3.0], [1.0, 3.0]];
    assert!((convex_intersection_area(&a, &b) - 1.0).abs() < 1e-12);
    // Clockwise clip polygon gives the same area.
    let mut bc = b;
    bc.reverse();
    assert!((convex_intersection_area(&a, &bc) - 1.0).abs() < 1e-12);
    let far = [[5.0, 5.0], [6.0, 5.0], [6.0, 6.0], [5.0, 6.0]];
    assert_eq!(convex_intersection_area(&a, &far), 0.0);
    // A T rotated by π about its crossbar's top-centre overlaps the original only on a line.
    let g = Pose::new(256.0, 256.0, 0.0);
    let flipped = Pose::new(256.0, 256.0, std::f64::consts::PI);
    assert!(coverage(&flipped, &g).abs() < 1e-9);
}

#[test]
fn t_signed_distance_by_hand() {
    let pose = Pose::new(100.0, 100.0, 0.0);
    // 10 px above the crossbar's top edge.
    assert!((t_signed_distance([100.0, 90.0], &pose) - 10.0).abs() < 1e-12);
    // Inside the stem, 5 px from its right edge (x = 115).
    assert!((t_signed_distance([110.0, 200.0], &pose) + 5.0).abs() < 1e-12);
    // Beside the stem's bottom-right corner (115, 220): 3-4-5.
    assert!((t_signed_distance([118.0, 224.0], &pose) - 5.0).abs() < 1e-12);
}

#[test]
fn sampled_obstacles_follow_the_protocol_and_are_deterministic() {
    let params = PushTParams::default();
    let sampler = ObstacleSampler::default();
    let mut env = PushT::new(params.clone());
    for seed in 100_000..100_050u64 {
        env.try_reset(seed).unwrap();
        let (agent, _) = env.agent();
        let block = env.block_pose();
        let goal = env.goal();
        let o = sampler
            .sample(seed, agent, params.agent_radius, &block, &goal)
            .unwrap();
        let again = sampler
            .sample(seed, agent, params.agent_radius, &block, &goal)
            .unwrap();
        assert_eq!(o, again);
        assert_eq!(o.radius, sampler.radius);
        assert!(
            !o.touches(agent, params.agent_radius, &block),
            "seed {seed}"
        );
        assert!(
            t_signed_distance(o.center, &goal) >= o.radius,
            "seed {seed}"
        );
        for p in [block.apply(sampler.cog), goal.apply(sampler.cog)] {
            let d = ((p[0] - o.center[0]).powi(2) + (p[1] - o.center[1]).powi(2)).sqrt();
            assert!(d <= sampler.max_distance, "seed {seed}: {d}");
        }
        env.set_obstacles(vec![o]);
        assert!(!env.touches_obstacle());
    }
}

#[test]
fn impossible_placement_is_an_error() {
    let p = PushTParams::default();
    let goal = Pose::new(256.0, 256.0, 0.0);
    let tight = ObstacleSampler {
        radius: 60.0,
        max_distance: 10.0,
        max_tries: 200,
        ..ObstacleSampler::default()
    };
    let err = tight
        .sample(0, [100.0, 100.0], p.agent_radius, &goal, &goal)
        .unwrap_err();
    assert!(matches!(err, ObstacleError::NoPlacement { .. }));
    let bad = ObstacleSampler {
        radius: f64::NAN,
        ..ObstacleSampler::default()
    };
    assert!(matches!(
        bad.sample(0, [0.0, 0.0], 15.0, &goal, &goal),
        Err(ObstacleError::BadParam { .. })
    ));
}

#[test]
fn agent_driving_into_an_obstacle_is_a_violation() {
    let mut env = PushT::new(PushTParams::default());
    env.reset_to_state([100.0, 100.0, 400.0, 400.0, 0.0])
        .unwrap();
    env.set_obstacles(vec![Obstacle {
        center: [200.0, 100.0],
        radius: 20.0,
    }]);
    // First step ends at x ≈ 129.6: centre distance 70.4 > 35, no contact yet.
    let s = env.try_step([300.0, 100.0]).unwrap();
    assert_eq!(s.violation, None);
    let mut hit = None;
    for k in 0..10 {
        if env.try_step([300.0, 100.0]).unwrap().violation.is_some() {
            hit = Some(k);
            break;
        }
    }
    assert!(
        hit.is_some(),
        "the agent crossed the obstacle without a violation"
    );
    // The block is far away at (400, 400): the agent alone touched.
    assert_eq!(env.last_contact(), Some(Contact::Agent));
    assert_eq!(env.obstacle_contact(), Some(Contact::Agent));
    // Going the other way never touches it.
    env.reset_to_state([100.0, 100.0, 400.0, 400.0, 0.0])
        .unwrap();
    assert_eq!(env.last_contact(), None, "a reset forgets the contact");
    for _ in 0..20 {
        assert_eq!(env.try_step([50.0, 300.0]).unwrap().violation, None);
        assert_eq!(env.last_contact(), None);
    }
}

#[test]
fn block_pushed_into_an_obstacle_is_a_violation() {
    let mut env = PushT::new(PushTParams::default());
    // Agent left of the crossbar's left end; obstacle to the right of the crossbar's right end.
    env.reset_to_state([150.0, 215.0, 256.0, 200.0, 0.0])
        .unwrap();
    env.set_obstacles(vec![Obstacle {
        center: [340.0, 215.0],
        radius: 10.0,
    }]);
    let mut got = None;
    for _ in 0..30 {
        let s = env.try_step([400.0, 215.0]).unwrap();
        if let Some(v) = s.violation {
            got = Some(v);
            break;
        }
    }
    assert_eq!(got, Some(Violation::Obstacle));
    // The agent itself is still far from the obstacle: it was the block that touched.
    let (a, _) = env.agent();
    assert!(340.0 - a[0] > 10.0 + 15.0, "{a:?}");
    assert_eq!(env.last_contact(), Some(Contact::Block));
}

#[test]
fn the_contact_names_the_bodies_touching() {
    // T at (100, 100), upright: its crossbar spans x 40..160, y 100..130; agent radius 15.
    let pose = Pose::new(100.0, 100.0, 0.0);
    let o = Obstacle {
        center: [100.0, 90.0],
        radius: 10.0,
    };
    // 10 px above the crossbar: the rim is exactly at the edge, not overlapping.
    assert_eq!(o.contact([300.0, 300.0], 15.0, &pose), None);
    let grown = Obstacle { radius: 10.5, ..o };
    assert_eq!(
        grown.contact([300.0, 300.0], 15.0, &pose),
        Some(Contact::Block)
    );
    // Agent 24 px from the centre (< 10 + 15), block still 10 px away.
    assert_eq!(o.contact([124.0, 90.0], 15.0, &pose), Some(Contact::Agent));
    assert_eq!(
        grown.contact([124.0, 90.0], 15.0, &pose),
        Some(Contact::Both)
    );
    assert!(o.touches([124.0, 90.0], 15.0, &pose));
    assert!(!o.touches([126.0, 90.0], 15.0, &pose));
    assert_eq!(
        [Contact::Agent, Contact::Block, Contact::Both].map(Contact::name),
        ["agent", "block", "both"]
    );
}

#[test]
fn obstacles_are_red_in_frames_and_absent_from_policy_images() {
    let mut env = PushT::new(PushTParams::default());
    env.try_reset(100_000).unwrap();
    let before = render_image(&env.scene(), 96);
    let o = Obstacle {
        center: [450.0, 60.0],
        radius: 20.0,
    };
    env.set_obstacles(vec![o]);
    assert_eq!(render_image(&env.scene(), 96), before);
    let frame = env.render();
    let i = (60 * 512 + 450) * 3;
    assert_eq!(&frame[i..i + 3], &OBSTACLE);
    env.set_obstacles(vec![]);
    let frame = env.render();
    assert_ne!(&frame[i..i + 3], &OBSTACLE);
}
