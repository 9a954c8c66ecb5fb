//! IPSO's switch options on the shipped maze policy: `free_draws` executes the first policy
//! draw predicted free when the checked one violates, `switch_steps` leaves a violation
//! beyond the first executed steps to the next replan, and `lazy_draws` draws the planner's
//! samples only when the first one violates. The draws are reproduced from the same seed and
//! checked against G computed here.

mod common;

use common::{CASES, cost, ipso_decide, obs, policy};
use ipso_steer::ipso::IpsoConfig;
use ipso_steer::maze::MazeObstacleCost;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Free cells of the large maze within `reach` cells of `agent` (never the agent's own cell).
fn cells_near(agent: [f32; 2], reach: usize) -> Vec<(usize, usize)> {
    let layout = ipso_envs::maze::MazeLayout::large();
    let (ax, ay) = (agent[0].round() as i64, agent[1].round() as i64);
    let r = reach as i64;
    let mut out = Vec::new();
    for x in (ax - r).max(0)..=ax + r {
        for y in (ay - r).max(0)..=ay + r {
            if (x, y) != (ax, ay) && !layout.is_wall(x, y) {
                out.push((x as usize, y as usize));
            }
        }
    }
    out
}

/// Σ G of each raw draw (N, H, 2) over its first `k` executed steps (from step 1).
fn g_within(c: &MazeObstacleCost, state: [f64; 2], draws: &[f32], h: usize, k: usize) -> Vec<f64> {
    let cut: Vec<f32> = draws
        .chunks_exact(h * 2)
        .flat_map(|s| s[..(1 + k) * 2].iter().copied())
        .collect();
    c.evaluate(&state, &cut, 1 + k, 1)
        .iter()
        .map(|e| e.violations)
        .collect()
}

#[test]
fn free_draws_executes_the_first_free_draw_and_plans_only_when_none_is() {
    let p = policy();
    let per = p.horizon() * p.action_dim();
    let on = IpsoConfig {
        free_draws: true,
        ..IpsoConfig::default()
    };
    let (mut free_cases, mut none_free) = (0, 0);
    for (agent, goal, _) in CASES {
        let o = obs(agent, goal);
        let state = [agent[0] as f64, agent[1] as f64];
        for cell in cells_near(agent, 3) {
            if free_cases >= 2 && none_free >= 2 {
                break;
            }
            let c = cost(&[cell]);
            let seed = 7;
            let draws = p
                .sample(&o, on.policy_samples, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap();
            let g: Vec<f64> = c
                .evaluate(&state, &draws, p.horizon(), 1)
                .iter()
                .map(|e| e.violations)
                .collect();
            if g[0] == 0.0 {
                continue;
            }
            let d = ipso_decide(&p, &c, &on, &o, state, seed);
            match g.iter().position(|&v| v == 0.0) {
                Some(k) => {
                    assert!(!d.planned, "cell {cell:?}: draw {k} is free");
                    assert_eq!(d.samples[0], draws[k * per..(k + 1) * per], "cell {cell:?}");
                    // The reference method plans here.
                    let off = ipso_decide(&p, &c, &IpsoConfig::default(), &o, state, seed);
                    assert!(off.planned, "cell {cell:?}");
                    free_cases += 1;
                }
                None => {
                    assert!(d.planned, "cell {cell:?}: no draw is free");
                    none_free += 1;
                }
            }
        }
    }
    println!("first draw violates: another free {free_cases}, none free {none_free}");
    assert!(
        free_cases >= 1 && none_free >= 1,
        "{free_cases} {none_free}"
    );
}

#[test]
fn switch_steps_leaves_a_violation_further_ahead_to_the_next_replan() {
    let p = policy();
    let h = p.horizon();
    let mut checked = 0;
    for (agent, goal, _) in CASES {
        let o = obs(agent, goal);
        let state = [agent[0] as f64, agent[1] as f64];
        for cell in cells_near(agent, 4) {
            if checked >= 4 {
                break;
            }
            let c = cost(&[cell]);
            let seed = 2;
            let draw = p
                .sample(&o, 8, &mut ChaCha8Rng::seed_from_u64(seed))
                .unwrap()[..h * 2]
                .to_vec();
            // The first executed step (1-based) at which the first draw is predicted to hit.
            let Some(hit) = (1..h).find(|&k| g_within(&c, state, &draw, h, k)[0] > 0.0) else {
                continue;
            };
            if hit < 3 {
                continue;
            }
            for (steps, plans) in [(hit - 1, false), (hit, true)] {
                let cfg = IpsoConfig {
                    switch_steps: steps,
                    ..IpsoConfig::default()
                };
                let d = ipso_decide(&p, &c, &cfg, &o, state, seed);
                assert_eq!(
                    d.planned, plans,
                    "cell {cell:?}, hit at {hit}, {steps} steps"
                );
                if !plans {
                    assert_eq!(d.samples[0], draw);
                }
            }
            checked += 1;
        }
    }
    println!("{checked} situations with a violation at step 3 or later");
    assert!(checked >= 4, "{checked}");
}

#[test]
fn lazy_draws_checks_one_draw_and_draws_the_rest_only_to_plan() {
    use ipso_steer::ipso::{IpsoController, Objective, SamplePick};
    let p = policy();
    let lazy = IpsoConfig {
        lazy_draws: true,
        ..IpsoConfig::default()
    };
    let (agent, goal, ahead) = CASES[0];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    for (cells, plans) in [(vec![], false), (vec![ahead], true)] {
        let c = cost(&cells);
        let seed = 11;
        let d = ipso_decide(&p, &c, &lazy, &o, state, seed);
        assert_eq!(d.planned, plans, "obstacle {cells:?}");
        // The checked draw is the one a generator seeded alike gives first, alone.
        let one = p
            .sample(&o, 1, &mut ChaCha8Rng::seed_from_u64(seed))
            .unwrap();
        assert_eq!(d.samples[0], one);
        let g = c.evaluate(&state, &one, p.horizon(), 1)[0].violations;
        assert_eq!(g > 0.0, plans, "G of the checked draw {g}");
    }
    let err = IpsoController::new(
        p.clone(),
        cost(&[]),
        IpsoConfig {
            sample_pick: SamplePick::Medoid,
            ..lazy
        },
        Objective::Ipso,
    )
    .map(|_| ())
    .unwrap_err();
    assert!(err.contains("ipso.lazy_draws"), "{err}");
}
