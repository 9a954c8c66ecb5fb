//! Tests of the PushT task cost: contact by the agent and the block, the swept agent check,
//! the block safety, ensemble checkers and the predicted finish.

use super::*;
use ipso_dynamics::pusht::eval::NoMotion;
use ipso_dynamics::pusht::oracle::OracleDynamics;
use ipso_dynamics::pusht::planning_state;
use ipso_envs::pusht::Pose;
use ipso_envs::pusht::keypoints::keypoint_obs;

fn cost<D>(dynamics: D, center: [f64; 2]) -> PushTObstacleCost<D> {
    PushTObstacleCost {
        dynamics,
        obstacles: vec![Obstacle {
            center,
            radius: 20.0,
        }],
        agent_radius: 15.0,
        margin: 10.0,
        goal: None,
        finish: None,
        swept: false,
        checkers: Vec::new(),
    }
}

/// Block far in the top-left corner, agent at (300, 300) at rest.
fn state() -> Vec<f64> {
    let o = keypoint_obs(&Pose::new(90.0, 60.0, 0.0), [300.0, 300.0]);
    planning_state(&o, &o, [0.0, 0.0])
}

#[test]
fn agent_through_the_obstacle_is_counted() {
    // Targets marching +10 px/step in x from the agent, through an obstacle at (400, 300).
    let seq: Vec<f32> = (1..=20)
        .flat_map(|k| [300.0 + 10.0 * k as f32, 300.0])
        .collect();
    let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 0);
    // The agent (lagging its targets) spends several steps within 35 px of x = 400.
    assert!(c[0].violations >= 3.0, "{:?}", c[0]);
    assert!(c[0].violations < 20.0, "{:?}", c[0]);
    assert!(c[0].margin > 0.0);
    // Far away (the agent goes the other way): nothing.
    let away: Vec<f32> = (1..=20)
        .flat_map(|k| [300.0 - 5.0 * k as f32, 300.0 + 5.0 * k as f32])
        .collect();
    let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &away, 20, 0);
    assert_eq!(c[0], EnvCost::default());
}

#[test]
fn goal_distance_is_the_mean_keypoint_distance_after_the_last_predicted_step() {
    use ipso_envs::pusht::keypoints::world_keypoints;
    // Nothing moves, so the last predicted step is the block at (90, 60, 0): a goal pose
    // shifted by (30, 40) without turning is 50 px away at every keypoint.
    let mut c = cost(NoMotion, [400.0, 400.0]);
    assert_eq!(c.evaluate(&state(), &[300.0; 6], 3, 0)[0].goal, 0.0);
    c.goal = Some(world_keypoints(&Pose::new(120.0, 100.0, 0.0)));
    let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
    assert!((r[0].goal - 50.0).abs() < 1e-9, "{:?}", r[0]);
    // Turned by π about its own origin, keypoint k moves by 2|k| (the local keypoints'
    // mean norm, doubled).
    c.goal = Some(world_keypoints(&Pose::new(
        90.0,
        60.0,
        std::f64::consts::PI,
    )));
    let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
    let local = ipso_envs::pusht::keypoints::LOCAL_KEYPOINTS;
    let expect = local.iter().map(|k| 2.0 * k[0].hypot(k[1])).sum::<f64>() / 9.0;
    assert!(
        (r[0].goal - expect).abs() < 1e-6,
        "{} vs {expect}",
        r[0].goal
    );
    // The oracle pushes the block: targets driving the agent from the left into the T's
    // bar (x 90..210, y 200..230 at pose (150, 200, 0)) towards +x move it, so a goal
    // 100 px along +x gets nearer than with the agent standing still.
    let push: Vec<f32> = (1..=16)
        .flat_map(|k| [75.0 + 8.0 * k as f32, 215.0])
        .collect();
    let o = keypoint_obs(&Pose::new(150.0, 200.0, 0.0), [75.0, 215.0]);
    let st = planning_state(&o, &o, [0.0, 0.0]);
    let mut c = cost(OracleDynamics::default(), [450.0, 450.0]);
    c.goal = Some(world_keypoints(&Pose::new(250.0, 200.0, 0.0)));
    let still: Vec<f32> = (1..=16).flat_map(|_| [75.0f32, 215.0]).collect();
    let both: Vec<f32> = push.iter().chain(&still).copied().collect();
    let r = c.evaluate(&st, &both, 16, 0);
    assert!((r[1].goal - 100.0).abs() < 1e-6, "{:?}", r[1]);
    assert!(r[0].goal < 90.0, "{:?}", r[0]);
}

#[test]
fn the_finish_is_the_first_predicted_step_past_the_success_coverage() {
    // The T (3600 px² bar, 120 wide, plus a 2700 px² stem, 90 tall) shifted d px along x
    // from the goal loses d·(30 + 90) px² of 6300: 2 px covers 0.962, 3 px 0.943.
    let goal = Pose::new(256.0, 256.0, 0.0);
    let at = |dx: f64| {
        let o = keypoint_obs(&Pose::new(256.0 - dx, 256.0, goal.angle), [450.0, 60.0]);
        planning_state(&o, &o, [0.0, 0.0])
    };
    // Three steps of the agent standing still, far from the block.
    const STILL: [f32; 6] = [450.0, 60.0, 450.0, 60.0, 450.0, 60.0];
    fn finish<D: DynamicsModel>(c: &PushTObstacleCost<D>, st: &[f64]) -> Option<usize> {
        c.evaluate(st, &STILL, 3, 0)[0].finish
    }
    let mut c = cost(NoMotion, [60.0, 450.0]);
    assert_eq!(finish(&c, &at(0.0)), None, "not asked");
    c.finish = Some((goal, 0.95));
    assert_eq!(finish(&c, &at(0.0)), Some(0));
    assert_eq!(finish(&c, &at(2.0)), Some(0));
    assert_eq!(finish(&c, &at(3.0)), None);
    // Sliding 1 px a step towards the goal: from 4 px off, 3 px after the first predicted
    // step, 2 px after the second; from 2 px off it is done at once.
    let mut c = cost(CREEP, [60.0, 450.0]);
    c.finish = Some((goal, 0.95));
    assert_eq!(finish(&c, &at(4.0)), Some(1));
    assert_eq!(finish(&c, &at(2.0)), Some(0));
    assert_eq!(finish(&c, &at(6.0)), None, "3 px off after the last step");
    // Two sequences at once: each has its own finish.
    let two: Vec<f32> = STILL.iter().chain(&STILL).copied().collect();
    let r = c.evaluate(&at(4.0), &two, 3, 0);
    assert_eq!((r[0].finish, r[1].finish), (Some(1), Some(1)));
}

/// A test model: nothing moves, then `.0` edits each predicted step (its index from the
/// first predicted one, the observation, the step's action).
struct Scripted(fn(usize, &mut [f64], &[f32]));

impl DynamicsModel for Scripted {
    fn state_dim(&self) -> usize {
        NoMotion.state_dim()
    }
    fn predicted_dim(&self) -> usize {
        KEYPOINT_OBS_DIM
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        NoMotion.predict(state, actions, horizon, out);
        for (k, (obs, a)) in out
            .chunks_exact_mut(KEYPOINT_OBS_DIM)
            .zip(actions.chunks_exact(2))
            .enumerate()
        {
            (self.0)(k % horizon, obs, a);
        }
    }
}

/// The agent arrives at each target at once.
const TELEPORT: Scripted = Scripted(|_, obs, a| {
    obs[18] = a[0] as f64;
    obs[19] = a[1] as f64;
});

/// The block slides 1 px along +x per step.
const CREEP: Scripted = Scripted(|k, obs, _| {
    for x in obs[..18].iter_mut().step_by(2) {
        *x += (k + 1) as f64;
    }
});

#[test]
fn a_swept_agent_touches_an_obstacle_it_passes_between_two_steps() {
    // The block far away; the agent jumps from (200, 300) over an obstacle at (250, 300)
    // to (300, 300), then to (350, 300): both predicted positions keep 15 px of clearance.
    let o = keypoint_obs(&Pose::new(90.0, 60.0, 0.0), [200.0, 300.0]);
    let st = planning_state(&o, &o, [0.0, 0.0]);
    let jumps = [300.0f32, 300.0, 350.0, 300.0];
    let mut c = cost(TELEPORT, [250.0, 300.0]);
    let at_steps = c.evaluate(&st, &jumps, 2, 0)[0];
    assert_eq!(at_steps, EnvCost::default());
    c.swept = true;
    let swept = c.evaluate(&st, &jumps, 2, 0)[0];
    // The first segment passes through the centre: clearance −35 px, margin 10 + 35.
    assert_eq!(swept.violations, 1.0);
    assert!((swept.margin - 45.0).abs() < 1e-9, "{swept:?}");
    // Without a start (predictions alone) nothing is swept.
    let mut pred = Vec::new();
    TELEPORT.predict(&st, &jumps, 2, &mut pred);
    assert_eq!(c.cost_of_predictions(&pred, 2)[0], at_steps);
    // A jump that stays clear is clear swept too.
    let aside = [200.0f32, 350.0, 300.0, 350.0];
    assert_eq!(c.evaluate(&st, &aside, 2, 0)[0].violations, 0.0);
}

#[test]
fn skips_the_steps_before_from() {
    // Steps 0..10 sit on the obstacle in the sequence but are already executed; the rest
    // stay at the (distant) agent position.
    let mut seq: Vec<f32> = (0..10).flat_map(|_| [400.0, 300.0]).collect();
    seq.extend((0..10).flat_map(|_| [300.0f32, 300.0]));
    let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 10);
    assert_eq!(c[0].violations, 0.0);
    let c = cost(OracleDynamics::default(), [400.0, 300.0]).evaluate(&state(), &seq, 20, 0);
    assert!(c[0].violations > 0.0);
}

#[test]
fn block_overlapping_the_obstacle_is_counted() {
    // Nothing moves; the T's stem (x 75..105, y 90..180 at pose (90, 60, 0)) overlaps a
    // disc centred 10 px right of it, while the agent is far away.
    let c = cost(NoMotion, [115.0, 150.0]);
    let r = c.evaluate(&state(), &[300.0, 300.0, 300.0, 300.0, 300.0, 300.0], 3, 0);
    assert_eq!(r[0].violations, 3.0);
    // The same obstacle 40 px from the stem: clear, but inside the margin? 40 − 20 = 20 > 10.
    let c = cost(NoMotion, [145.0, 150.0]);
    let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
    assert_eq!(r[0], EnvCost::default());
    // 28 px from the stem: clear by 8 px, so only the margin term (2 px per step).
    let c = cost(NoMotion, [133.0, 150.0]);
    let r = c.evaluate(&state(), &[300.0; 6], 3, 0);
    assert_eq!(r[0].violations, 0.0);
    assert!((r[0].margin - 6.0).abs() < 1e-9, "{:?}", r[0]);
}

#[test]
fn a_checker_that_predicts_contact_blocks_the_sequence() {
    // The stem 2 px from the disc: resting (the main model) it stays free; creeping 1, 2,
    // 3 px towards it (the checker) it is at 1, 0 and −1 px, touching at the third step.
    let still = Scripted(|_, _, _| {});
    let mut c = cost(still, [127.0, 150.0]);
    c.goal = Some(ipso_envs::pusht::keypoints::world_keypoints(&Pose::new(
        90.0, 60.0, 0.0,
    )));
    let alone = c.evaluate(&state(), &[300.0; 6], 3, 0);
    assert_eq!(alone[0].violations, 0.0);
    assert!((alone[0].margin - 24.0).abs() < 1e-9, "{:?}", alone[0]);
    c.checkers = vec![CREEP];
    let both = c.evaluate(&state(), &[300.0; 6], 3, 0);
    assert_eq!(both[0].violations, 1.0);
    // The checker's margin (9 + 10 + 11) is the larger; the goal distance is still the
    // main model's (the block where it is: 0, not the checker's 3 px).
    assert!((both[0].margin - 30.0).abs() < 1e-9, "{:?}", both[0]);
    assert!(both[0].goal.abs() < 1e-9, "{:?}", both[0]);
}

#[test]
fn a_rotated_block_fitted_from_noisy_keypoints_is_still_seen() {
    let pose = Pose::new(250.0, 250.0, 1.0);
    let mut o = keypoint_obs(&pose, [450.0, 450.0]);
    for (i, v) in o.iter_mut().take(18).enumerate() {
        *v += if i % 2 == 0 { 0.7 } else { -0.6 };
    }
    // The centre of gravity of the block lies inside the T: an obstacle there touches.
    let cog = pose.apply([0.0, 45.0]);
    let c = cost(NoMotion, cog);
    let r = c.cost_of_predictions(&o, 1);
    assert_eq!(r[0].violations, 1.0);
}
