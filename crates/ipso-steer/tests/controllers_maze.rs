//! The controllers' decision rules on the shipped maze policy: IPSO switches to the planner
//! exactly when the policy's sample is predicted to hit the obstacle; PHR executes the sample of
//! lowest predicted G; guidance moves samples away from the obstacle. IPSO's maze extensions
//! are tested in `controllers_maze_options.rs`.

mod common;

use common::{CASES, cost, decide_at, ipso_decide, obs, policy};
use ipso_steer::controller::executed_slice;
use ipso_steer::guided::{GuidedConfig, GuidedController};
use ipso_steer::ipso::IpsoConfig;
use ipso_steer::phr::{PhrController, argmin_first};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[test]
fn the_cases_block_free_cells() {
    let layout = ipso_envs::maze::MazeLayout::large();
    for (agent, goal, ahead) in CASES {
        let cell = |p: [f32; 2]| (p[0] as usize, p[1] as usize);
        assert!(layout.is_free(ahead) && layout.is_free(cell(agent)) && layout.is_free(cell(goal)));
    }
}

#[test]
fn ipso_switches_exactly_when_the_policy_sample_is_predicted_to_collide() {
    let plain = IpsoConfig {
        cem: ipso_steer::cem::CemConfig {
            population: 32,
            elites: 8,
            iterations: 2,
            ..Default::default()
        },
        proposals: 16,
        ..Default::default()
    };
    switch_rule_holds(&plain);
}

fn switch_rule_holds(cfg: &IpsoConfig) {
    let p = policy();
    let (mut planned, mut direct) = (0, 0);
    for (agent, goal, ahead) in CASES {
        for cells in [vec![], vec![ahead]] {
            for seed in 0..3u64 {
                let c = cost(&cells);
                let o = obs(agent, goal);
                let state = [agent[0] as f64, agent[1] as f64];
                // What the controller will draw first: its policy samples.
                let mut probe = ChaCha8Rng::seed_from_u64(seed);
                let seqs = p.sample(&o, cfg.policy_samples, &mut probe).unwrap();
                let first = &seqs[..p.horizon() * p.action_dim()];
                let g = c.evaluate(&state, first, p.horizon(), 1)[0].violations;
                let d = ipso_decide(&p, &c, cfg, &o, state, seed);
                assert_eq!(
                    d.planned,
                    g > 0.0,
                    "agent {agent:?} cells {cells:?} seed {seed}: G = {g}"
                );
                if d.planned {
                    planned += 1;
                    let chosen = d.samples.last().unwrap();
                    let g_plan = c.evaluate(&state, chosen, p.horizon(), 1)[0].violations;
                    assert!(
                        g_plan < g,
                        "the plan ({g_plan}) avoids what the sample hit ({g})"
                    );
                } else {
                    direct += 1;
                    assert_eq!(d.actions, executed_slice(&p, first));
                }
            }
        }
    }
    assert!(
        planned >= 3 && direct >= 12,
        "both branches exercised: {planned} / {direct}"
    );
}

#[test]
fn phr_executes_the_sample_of_lowest_predicted_cost() {
    let p = policy();
    let per = p.horizon() * p.action_dim();
    let mut differing = 0;
    for (agent, goal, ahead) in CASES {
        for seed in 0..3u64 {
            let c = cost(&[ahead]);
            let o = obs(agent, goal);
            let state = [agent[0] as f64, agent[1] as f64];
            let mut probe = ChaCha8Rng::seed_from_u64(seed);
            let seqs = p.sample(&o, 10, &mut probe).unwrap();
            let g: Vec<f64> = c
                .evaluate(&state, &seqs, p.horizon(), 1)
                .iter()
                .map(|e| e.violations)
                .collect();
            let k = argmin_first(&g);
            differing += usize::from(g.iter().any(|&v| v != g[0]));
            let mut ctrl = PhrController::new(p.clone(), c, 10);
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let d = decide_at(&mut ctrl, &o, &state, &mut rng);
            assert_eq!(d.actions, executed_slice(&p, &seqs[k * per..(k + 1) * per]));
            assert!(g.iter().all(|&v| v >= g[k]));
        }
    }
    assert!(
        differing >= 2,
        "some cases have samples of different cost ({differing})"
    );
}

#[test]
fn guidance_moves_samples_away_from_the_obstacle() {
    let p = policy();
    let (mut guided_g, mut plain_g, mut guided_m, mut plain_m) = (0.0, 0.0, 0.0, 0.0);
    for (agent, goal, ahead) in CASES {
        let c = cost(&[ahead]);
        let o = obs(agent, goal);
        let state = [agent[0] as f64, agent[1] as f64];
        for seed in 0..4u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let plain = p.sample(&o, 1, &mut rng).unwrap();
            let mut ctrl =
                GuidedController::new(p.clone(), c.obstacles.clone(), GuidedConfig::default());
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let d = decide_at(&mut ctrl, &o, &state, &mut rng);
            let e_plain = c.evaluate(&state, &plain, p.horizon(), 1)[0];
            let e_guided = c.evaluate(&state, &d.samples[0], p.horizon(), 1)[0];
            plain_g += e_plain.violations;
            guided_g += e_guided.violations;
            plain_m += e_plain.margin;
            guided_m += e_guided.margin;
        }
    }
    assert!(
        plain_g > 0.0,
        "the cells are on the policy's way ({plain_g})"
    );
    assert!(
        guided_g < 0.75 * plain_g && guided_m < plain_m,
        "guided G {guided_g} vs plain {plain_g}; margin {guided_m} vs {plain_m}"
    );
}
