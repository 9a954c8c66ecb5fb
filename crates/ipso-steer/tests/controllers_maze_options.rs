//! IPSO's maze extensions on the shipped maze policy: redirected policy samples keep plans out
//! of walls more often; a chosen redirected goal is followed for the committed replans;
//! extensions a task cannot serve are refused when the controller is built; IPSO can execute
//! fewer steps per call than the policy.

mod common;

use common::{CASES, cost, decide_at, ipso_decide, obs, policy};
use ipso_steer::extensions::Extensions;
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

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

/// The reference settings with `ext` as extensions.
fn with(ext: Extensions) -> IpsoConfig {
    IpsoConfig {
        extensions: ext,
        ..IpsoConfig::default()
    }
}

#[test]
fn redirected_samples_give_plans_that_keep_out_of_walls() {
    // Walls are known to the policy alone. Radial proposals cross them and C_π at t̂ = 0.01
    // barely notices; policy samples asked for other goals take routes that exist.
    let p = policy();
    let plain = IpsoConfig::default();
    let redirected = with(Extensions {
        redirected_samples: 32,
        ..Extensions::default()
    });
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
    let redirected = with(Extensions {
        redirected_samples: 4,
        ..Extensions::default()
    });
    let build = |c: NoTarget, cfg: &IpsoConfig| {
        IpsoController::new(p.clone(), c, cfg.clone(), Objective::Ipso).map(|_| ())
    };
    let err = build(NoTarget(cost(&[])), &redirected).unwrap_err();
    assert!(err.contains("ipso.extensions.redirected_samples"), "{err}");
    assert!(build(NoTarget(cost(&[])), &IpsoConfig::default()).is_ok());
    assert!(IpsoController::new(p.clone(), cost(&[]), redirected, Objective::Ipso).is_ok());
    let bad = IpsoConfig {
        proposals: 0,
        ..IpsoConfig::default()
    };
    assert!(build(NoTarget(cost(&[])), &bad).is_err());
}

#[test]
fn a_chosen_redirected_target_is_followed_for_the_committed_replans() {
    let p = policy();
    let cfg = with(Extensions {
        redirected_samples: 32,
        commit_replans: 2,
        ..Extensions::default()
    });
    let (mut commits, mut follows) = (0, 0);
    for (agent, goal, ahead) in CASES {
        for seed in 0..3u64 {
            let c = cost(&[ahead]);
            let mut ctrl =
                IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::Ipso).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let o = obs(agent, goal);
            let state = [agent[0] as f64, agent[1] as f64];
            let d = decide_at(&mut ctrl, &o, &state, &mut rng);
            if !d.planned {
                // The policy's sample missed the obstacle: nothing to commit to.
                assert!(ctrl.committed().is_none());
                continue;
            }
            let Some((target, left)) = ctrl.committed().map(|(t, n)| (t.to_vec(), n)) else {
                continue;
            };
            commits += 1;
            assert_eq!(left, 2);
            // The target is a redirected goal: not the real one, the agent's positions kept.
            assert_ne!(target[2..4], goal[..]);
            assert_eq!(target[..2], o[..2]);
            // Execute the chosen actions; the next call asks the policy for the same target.
            let mut pos = agent;
            let mut trail = Vec::new();
            for step in d.actions.chunks_exact(2) {
                pos = [pos[0] + step[0], pos[1] + step[1]];
                trail.push(pos);
            }
            let prev = trail[trail.len() - 2];
            let o2 = [prev, goal, pos, goal].concat();
            let state2 = [pos[0] as f64, pos[1] as f64];
            let d2 = decide_at(&mut ctrl, &o2, &state2, &mut rng);
            match (d2.planned, ctrl.committed()) {
                (false, Some((t2, n2))) => {
                    // Followed: the same target, one replan used, the sample obstacle-free.
                    follows += 1;
                    assert_eq!((t2[2..4].to_vec(), n2), (target[2..4].to_vec(), 1));
                    let g = c.evaluate(&state2, &d2.samples[0], p.horizon(), 1)[0].violations;
                    assert_eq!(
                        g, 0.0,
                        "a followed sample is predicted free of the obstacle"
                    );
                }
                // Planned afresh (the followed sample would have hit the obstacle): any new
                // commitment starts with all its replans.
                (true, Some((_, n2))) => assert_eq!(n2, 2),
                // Dropped: target reached, or the policy acted towards the real goal.
                _ => {}
            }
        }
    }
    assert!(
        commits >= 2 && follows >= 1,
        "{commits} commits, {follows} follows"
    );
    let err = IpsoController::new(
        p,
        cost(&[]),
        with(Extensions {
            commit_replans: 2,
            ..Extensions::default()
        }),
        Objective::Ipso,
    )
    .map(|_| ())
    .unwrap_err();
    assert!(err.contains("ipso.extensions.commit_replans"), "{err}");
}

#[test]
fn action_steps_shorten_every_call_and_are_bounded_by_the_horizon() {
    let p = policy();
    let (agent, goal, cell) = CASES[0];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    let short = with(Extensions {
        action_steps: 4,
        ..Extensions::default()
    });
    // A planned call: the same plan as with the policy's 8 steps, of which 4 are executed.
    let full = ipso_decide(&p, &cost(&[cell]), &IpsoConfig::default(), &o, state, 3);
    let cut = ipso_decide(&p, &cost(&[cell]), &short, &o, state, 3);
    assert!(
        full.planned && cut.planned,
        "the obstacle ahead makes IPSO plan"
    );
    assert_eq!(cut.actions, full.actions[..4 * 2]);
    // A call that follows the policy executes 4 steps of the same draw too.
    let free_full = ipso_decide(&p, &cost(&[]), &IpsoConfig::default(), &o, state, 3);
    let free = ipso_decide(&p, &cost(&[]), &short, &o, state, 3);
    assert!(!free.planned);
    assert_eq!(free.samples[0], free_full.samples[0]);
    assert_eq!(free.actions, free_full.actions[..4 * 2]);
    // The caller's policy keeps its own setting.
    assert_eq!(p.meta.action_steps, 8);
    // Horizon 32 with 2 observation steps leaves room for at most 31 executed steps.
    let err = |k: usize| {
        let cfg = with(Extensions {
            action_steps: k,
            ..Extensions::default()
        });
        IpsoController::new(p.clone(), cost(&[]), cfg, Objective::Ipso).err()
    };
    assert!(err(31).is_none());
    let msg = err(32).expect("32 steps do not fit");
    assert!(
        msg.contains("ipso.extensions.action_steps") && msg.contains("31"),
        "{msg}"
    );
}
