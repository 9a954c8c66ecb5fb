//! The controllers' decision rules on the shipped maze policy: IPSO switches to the planner
//! exactly when the policy's sample is predicted to hit the obstacle; PHR executes the sample of
//! lowest predicted G; guidance moves samples away from the obstacle; redirected policy samples
//! keep IPSO's plans out of walls more often; warm start carries a plan over only after planning.

use ipso_dynamics::maze::MazeDynamics;
use ipso_envs::maze::ObstacleSet;
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Context, Controller, Decision, executed_slice};
use ipso_steer::guided::{GuidedConfig, GuidedController};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use ipso_steer::phr::{PhrController, argmin_first};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::sync::Arc;

fn policy() -> Arc<DiffusionPolicy> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    Arc::new(DiffusionPolicy::load(std::path::Path::new(dir)).expect("the shipped policy loads"))
}

fn cost(cells: &[(usize, usize)]) -> MazeObstacleCost {
    MazeObstacleCost {
        dynamics: MazeDynamics { max_step: 0.2 },
        obstacles: ObstacleSet::from_cells(cells.iter().copied()),
        agent_radius: 0.0,
        margin: 0.3,
        extent: [9.0, 12.0],
    }
}

/// An agent position, a goal, and a cell ahead of the agent.
type Case = ([f32; 2], [f32; 2], (usize, usize));

/// Situations in the large maze's corridors: the cell is free and on the only shortest route.
const CASES: [Case; 4] = [
    ([1.0, 1.0], [1.0, 4.0], (1, 2)),
    ([5.0, 4.0], [7.0, 5.0], (6, 4)),
    ([3.0, 9.0], [1.0, 10.0], (3, 10)),
    ([7.0, 1.0], [5.0, 1.0], (7, 2)),
];

#[test]
fn the_cases_block_free_cells() {
    let layout = ipso_envs::maze::MazeLayout::large();
    for (agent, goal, ahead) in CASES {
        let cell = |p: [f32; 2]| (p[0] as usize, p[1] as usize);
        assert!(layout.is_free(ahead) && layout.is_free(cell(agent)) && layout.is_free(cell(goal)));
    }
}

fn obs(agent: [f32; 2], goal: [f32; 2]) -> Vec<f32> {
    [agent, goal, agent, goal].concat()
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
    // The same rules hold with the proposals and the plan pulled towards the policy.
    let projected = IpsoConfig {
        project_level: 0.4,
        project_plan_level: 0.1,
        ..plain.clone()
    };
    for cfg in [plain, projected] {
        switch_rule_holds(&cfg);
    }
}

/// One IPSO decision from a fresh controller, its generator seeded with `seed`.
fn ipso_decide(
    p: &Arc<DiffusionPolicy>,
    c: &MazeObstacleCost,
    cfg: &IpsoConfig,
    o: &[f32],
    state: [f64; 2],
    seed: u64,
) -> Decision {
    let mut ctrl = IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::Ipso).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    ctrl.decide(Context {
        obs_history: o,
        plan_state: &state,
        rng: &mut rng,
    })
    .unwrap()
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
            let d = ctrl
                .decide(Context {
                    obs_history: &o,
                    plan_state: &state,
                    rng: &mut rng,
                })
                .unwrap();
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
            let d = ctrl
                .decide(Context {
                    obs_history: &o,
                    plan_state: &state,
                    rng: &mut rng,
                })
                .unwrap();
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

/// Executed steps (from index 1, `steps` of them) of raw displacements `seq` from `pos` that
/// enter a wall of the large maze.
fn wall_steps(seq: &[f32], pos: [f64; 2], steps: usize) -> usize {
    let layout = ipso_envs::maze::MazeLayout::large();
    let mut p = pos;
    let mut n = 0;
    for a in seq.chunks_exact(2).skip(1).take(steps) {
        let q = [p[0] + a[0] as f64, p[1] + a[1] as f64];
        n += usize::from(ipso_envs::maze::collision::segment_hits_wall(
            &layout, p, q, 0.0,
        ));
        p = q;
    }
    n
}

#[test]
fn redirected_samples_give_plans_that_keep_out_of_walls() {
    // Walls are known to the policy alone. Radial proposals cross them and C_π at t̂ = 0.01
    // barely notices; policy samples asked for other goals take routes that exist.
    let p = policy();
    let plain = IpsoConfig::default();
    let redirected = IpsoConfig {
        redirected_samples: 32,
        ..plain.clone()
    };
    let mut walls = [0usize; 2];
    let mut plans = 0;
    for (agent, goal, ahead) in CASES {
        let c = cost(&[ahead]);
        let o = obs(agent, goal);
        let state = [agent[0] as f64, agent[1] as f64];
        for seed in 0..4u64 {
            for (k, cfg) in [&plain, &redirected].into_iter().enumerate() {
                let d = ipso_decide(&p, &c, cfg, &o, state, seed);
                if !d.planned {
                    continue;
                }
                plans += usize::from(k == 1);
                let plan = d.samples.last().unwrap();
                walls[k] += wall_steps(plan, state, p.meta.action_steps);
                if k == 1 {
                    let e = c.evaluate(&state, plan, p.horizon(), 1)[0];
                    assert_eq!(e.violations, 0.0, "agent {agent:?} seed {seed}");
                }
            }
        }
    }
    println!(
        "executed steps into walls: plain {} redirected {} ({plans} plans)",
        walls[0], walls[1]
    );
    assert!(plans >= 8, "the cases make IPSO plan ({plans})");
    // Measured: 37 executed steps into walls without, 16 with (15 plans).
    assert!(
        walls[1] * 2 < walls[0],
        "plain {} vs redirected {}",
        walls[0],
        walls[1]
    );
}

#[test]
fn warm_start_keeps_the_advanced_plan_only_after_planning() {
    let p = policy();
    let (agent, goal, ahead) = CASES[0];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    let cfg = IpsoConfig {
        warm_start: true,
        ..IpsoConfig::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut decide = |ctrl: &mut IpsoController<MazeObstacleCost>| {
        ctrl.decide(Context {
            obs_history: &o,
            plan_state: &state,
            rng: &mut rng,
        })
        .unwrap()
    };
    // Obstacle ahead: the call plans and the next one will start from its plan, advanced.
    let mut ctrl =
        IpsoController::new(p.clone(), cost(&[ahead]), cfg.clone(), Objective::Ipso).unwrap();
    let d = decide(&mut ctrl);
    assert!(d.planned);
    let plan = d.samples.last().unwrap();
    let ta = p.meta.action_steps;
    let warm = ctrl.warm_plan().expect("a plan to continue");
    assert_eq!(warm[..plan.len() - 2 * ta], plan[2 * ta..]);
    // No obstacle: the policy acts and nothing is carried over.
    let mut free = IpsoController::new(p.clone(), cost(&[]), cfg, Objective::Ipso).unwrap();
    assert!(!decide(&mut free).planned);
    assert!(free.warm_plan().is_none());
    // Off: never carried over.
    let mut off =
        IpsoController::new(p, cost(&[ahead]), IpsoConfig::default(), Objective::Ipso).unwrap();
    assert!(decide(&mut off).planned);
    assert!(off.warm_plan().is_none());
}

/// The maze cost without its goal redirection, as a task with no target in its observation.
struct NoTarget(MazeObstacleCost);

impl ipso_steer::TaskCost for NoTarget {
    fn evaluate(
        &self,
        plan_state: &[f64],
        raw: &[f32],
        horizon: usize,
        from: usize,
    ) -> Vec<ipso_steer::EnvCost> {
        self.0.evaluate(plan_state, raw, horizon, from)
    }

    fn radial_proposals(
        &self,
        plan_state: &[f64],
        spec: &ipso_steer::ProposalSpec<'_>,
        horizon: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f32>> {
        self.0.radial_proposals(plan_state, spec, horizon, rng)
    }
}

#[test]
fn building_ipso_refuses_settings_the_task_cannot_serve() {
    let p = policy();
    let redirected = IpsoConfig {
        redirected_samples: 4,
        ..IpsoConfig::default()
    };
    let build = |c: NoTarget, cfg: &IpsoConfig| {
        IpsoController::new(p.clone(), c, cfg.clone(), Objective::Ipso).map(|_| ())
    };
    let err = build(NoTarget(cost(&[])), &redirected).unwrap_err();
    assert!(err.contains("ipso.redirected_samples"), "{err}");
    assert!(build(NoTarget(cost(&[])), &IpsoConfig::default()).is_ok());
    assert!(IpsoController::new(p.clone(), cost(&[]), redirected, Objective::Ipso).is_ok());
    let bad = IpsoConfig {
        proposals: 0,
        ..IpsoConfig::default()
    };
    assert!(build(NoTarget(cost(&[])), &bad).is_err());
}
