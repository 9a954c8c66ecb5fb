//! PushT against the reference fixture (`fixtures/pusht_reference.json`, made with gym-pusht):
//! exact seeded resets, keypoints, coverage, the PD law, agent trajectories, 96 x 96 renders,
//! and a report of the scripted pushes' block errors.

use std::path::PathBuf;

use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::render::{Scene, render_image};
use ipso_envs::pusht::{Pose, PushT, PushTParams, ResetDraws};
use serde_json::Value;

/// Folder of the copied fixtures.
fn fixtures() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures")
}

/// The reference fixture.
fn reference() -> Value {
    let text = std::fs::read_to_string(fixtures().join("pusht_reference.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// A JSON array of numbers as f64s.
fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// Smallest signed difference of two angles.
fn angle_diff(a: f64, b: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let d = (a - b).rem_euclid(t);
    if d > t / 2.0 { d - t } else { d }
}

#[test]
fn seeded_resets_match_the_reference_exactly() {
    let r = reference();
    let mut env = PushT::new(PushTParams::default());
    for case in r["cases"].as_array().unwrap() {
        let seed = case["seed"].as_u64().unwrap();
        let draws = ResetDraws::from_seed(seed as u32).as_array();
        let want = nums(&case["draws"]);
        for (a, b) in draws.iter().zip(&want) {
            assert!(
                (a - b).abs() <= 1e-12,
                "seed {seed}: draws {draws:?} vs {want:?}"
            );
        }
        let obs = env.try_reset(seed).unwrap();
        let want = nums(&case["reset_state"]);
        for i in 0..5 {
            let d = if i == 4 {
                angle_diff(obs.state[i], want[i])
            } else {
                obs.state[i] - want[i]
            };
            assert!(
                d.abs() <= 1e-9,
                "seed {seed}: state {:?} vs {want:?}",
                obs.state
            );
        }
        let want = nums(&case["reset_keypoint_obs"]);
        for (a, b) in obs.keypoints.iter().zip(&want) {
            assert!((a - b).abs() <= 1e-6, "seed {seed}: keypoints {a} vs {b}");
        }
        let want = case["reset_coverage"].as_f64().unwrap();
        assert!(
            (obs.coverage - want).abs() <= 1e-9,
            "seed {seed}: coverage {} vs {want}",
            obs.coverage
        );
    }
}

#[test]
fn out_of_range_seed_is_an_error() {
    let mut env = PushT::new(PushTParams::default());
    assert!(env.try_reset(1 << 32).is_err());
    assert!(env.try_step([f64::NAN, 1.0]).is_err());
}

#[test]
fn coverage_at_the_goal_pose_is_one() {
    let r = reference();
    let p = PushTParams::default();
    let goal = p.goal();
    let want = r["coverage_at_goal"].as_f64().unwrap();
    assert!((coverage(&goal, &goal) - want).abs() < 1e-12);
    // Hand-computed: shifting the block 10 px along the goal's crossbar axis leaves
    // (120 − 10)·30 + (30 − 10)·90 = 3300 + 1800 of 6300 px² overlapping (the crossbar and the
    // other T's stem only share a boundary).
    let (c, s) = (goal.angle.cos(), goal.angle.sin());
    let moved = Pose::new(goal.x + 10.0 * c, goal.y + 10.0 * s, goal.angle);
    let cov = coverage(&moved, &goal);
    assert!((cov - (3300.0 + 1800.0) / 6300.0).abs() < 1e-9, "{cov}");
}

#[test]
fn pd_law_matches_the_spec_check() {
    let mut env = PushT::new(PushTParams::default());
    // Block far away so nothing touches the agent.
    env.reset_to_state([100.0, 100.0, 400.0, 300.0, 0.0])
        .unwrap();
    let step = env.try_step([200.0, 100.0]).unwrap();
    let (p, v) = env.agent();
    assert!((p[0] - 129.56717859).abs() < 1e-6, "{p:?}");
    assert!((v[0] - 374.14765583).abs() < 1e-6, "{v:?}");
    assert!((p[1] - 100.0).abs() < 1e-12 && v[1].abs() < 1e-12);
    assert_eq!(step.obs.state[0], p[0]);
}

#[test]
fn scripted_agent_trajectories_match_and_block_errors_are_reported() {
    let r = reference();
    let mut env = PushT::new(PushTParams::default());
    let mut within = 0;
    let cases = r["cases"].as_array().unwrap();
    println!("scripted pushes (40 steps): per-case max block error");
    for case in cases {
        let seed = case["seed"].as_u64().unwrap();
        env.try_reset(seed).unwrap();
        let mut max_pos: f64 = 0.0;
        let mut max_ang: f64 = 0.0;
        for (a, s) in case["actions"]
            .as_array()
            .unwrap()
            .iter()
            .zip(case["states"].as_array().unwrap())
        {
            let a = nums(a);
            let s = nums(s);
            let st = env.try_step([a[0], a[1]]).unwrap().obs.state;
            // The agent is kinematic: its trajectory is exact whatever the block does.
            assert!(
                (st[0] - s[0]).abs() < 1e-6 && (st[1] - s[1]).abs() < 1e-6,
                "seed {seed}"
            );
            max_pos = max_pos.max(((st[2] - s[2]).powi(2) + (st[3] - s[3]).powi(2)).sqrt());
            max_ang = max_ang.max(angle_diff(st[4], s[4]).abs());
        }
        if max_pos <= 2.0 {
            within += 1;
        }
        println!("  seed {seed:>6}: max block error {max_pos:8.3} px, {max_ang:.4} rad");
    }
    println!("{within} of {} cases within 2 px", cases.len());
}

/// Mean absolute error (0–255) between our 96 x 96 render of each case's final recorded state
/// (the state the reference rendered) and its PNG.
#[test]
fn renders_match_the_reference_pngs() {
    let r = reference();
    let params = PushTParams::default();
    let goal = params.goal();
    let mut worst: f64 = 0.0;
    for case in r["cases"].as_array().unwrap() {
        let seed = case["seed"].as_u64().unwrap();
        let last = nums(case["states"].as_array().unwrap().last().unwrap());
        let scene = Scene {
            params: &params,
            agent: [last[0], last[1]],
            block: Pose::new(last[2], last[3], last[4]),
            goal,
            obstacles: &[],
            action: None,
        };
        let ours = render_image(&scene, 96);
        let file = case["image_96"].as_str().unwrap();
        let png = image::open(fixtures().join(file)).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), (96, 96));
        let theirs = png.into_raw();
        let mae = ours
            .iter()
            .zip(&theirs)
            .map(|(a, b)| (*a as f64 - *b as f64).abs())
            .sum::<f64>()
            / ours.len() as f64;
        println!("render seed {seed:>6}: MAE {mae:.3}");
        worst = worst.max(mae);
    }
    assert!(worst <= 3.0, "worst render MAE {worst}");
}

#[test]
fn same_seed_and_actions_give_the_same_episode_through_the_env_trait() {
    use ipso_envs::Env;
    let run = || {
        let mut env = PushT::new(PushTParams::default());
        let mut out = vec![env.reset(100_003).state];
        for k in 0..60 {
            // Sweep the agent through the block's neighbourhood so contacts happen.
            let t = k as f64 * 0.2;
            let s = env.step(&[256.0 + 150.0 * t.cos(), 256.0 + 150.0 * t.sin()]);
            out.push(s.obs.state);
        }
        out
    };
    let (a, b) = (run(), run());
    assert_eq!(a, b);
    // The block did move (the sweep pushed it), so the comparison covered contacts.
    assert!((a[0][2] - a[60][2]).abs() + (a[0][3] - a[60][3]).abs() > 1.0);
}
