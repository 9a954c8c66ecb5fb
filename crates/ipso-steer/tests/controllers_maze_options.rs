//! IPSO's optional extras on the shipped maze policy: redirected policy samples keep plans out
//! of walls more often; warm start carries a plan over only after planning; a chosen
//! redirected target is followed for the committed replans; settings a task cannot serve are
//! refused when the controller is built; a replan can pick the medoid or the best-aligned of
//! its policy draws; IPSO can execute fewer steps per call than the policy.

mod common;

use common::{CASES, cost, decide_at, ipso_decide, obs, policy};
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
    let mut decide =
        |ctrl: &mut IpsoController<MazeObstacleCost>| decide_at(ctrl, &o, &state, &mut rng);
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

#[test]
fn a_chosen_redirected_target_is_followed_for_the_committed_replans() {
    let p = policy();
    let cfg = IpsoConfig {
        redirected_samples: 32,
        commit_replans: 2,
        ..IpsoConfig::default()
    };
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
        IpsoConfig {
            commit_replans: 2,
            ..IpsoConfig::default()
        },
        Objective::Ipso,
    )
    .map(|_| ())
    .unwrap_err();
    assert!(err.contains("ipso.commit_replans"), "{err}");
}

#[test]
fn a_picked_sample_is_the_medoid_or_the_best_aligned_of_the_draws() {
    use ipso_steer::alignment::alignment_cost;
    use ipso_steer::ipso::{SamplePick, medoid_costs};
    let p = policy();
    let (agent, goal, _) = CASES[1];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    let per = p.horizon() * p.action_dim();
    let mut picked = Vec::new();
    for (pick, seed) in [(SamplePick::Medoid, 4u64), (SamplePick::Aligned, 5)] {
        let cfg = IpsoConfig {
            sample_pick: pick,
            ..IpsoConfig::default()
        };
        // No obstacle: the policy acts, with the sample picked from the controller's draws,
        // which a generator seeded alike reproduces.
        let d = ipso_decide(&p, &cost(&[]), &cfg, &o, state, seed);
        assert!(!d.planned);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let draws = p.sample(&o, cfg.policy_samples, &mut rng).unwrap();
        let mut norm = draws.clone();
        p.normalize_actions(&mut norm);
        let costs = match pick {
            SamplePick::Medoid => medoid_costs(&norm, per),
            _ => {
                let cond = p.normalize_obs(&o).unwrap();
                alignment_cost(&p, &cond, &norm, &cfg.alignment, &mut rng)
            }
        };
        let best = ipso_steer::phr::argmin_first(&costs);
        assert_eq!(
            d.samples[0],
            draws[best * per..(best + 1) * per],
            "{pick:?}"
        );
        picked.push(best);
    }
    // Not the first draw by accident: these seeds pick others.
    assert!(picked.iter().all(|&k| k > 0), "picked {picked:?}");
    // The default executes the first draw.
    let d = ipso_decide(&p, &cost(&[]), &IpsoConfig::default(), &o, state, 3);
    let draws = p.sample(&o, 8, &mut ChaCha8Rng::seed_from_u64(3)).unwrap();
    assert_eq!(d.samples[0], draws[..per]);
}

#[test]
fn plan_steps_cut_only_planned_sequences_and_are_bounded_by_the_policy() {
    let p = policy();
    let (agent, goal, cell) = CASES[0];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    let full = ipso_decide(&p, &cost(&[cell]), &IpsoConfig::default(), &o, state, 3);
    assert!(full.planned, "the obstacle ahead makes IPSO plan");
    assert_eq!(full.actions.len(), 8 * 2);
    let cut_cfg = IpsoConfig {
        plan_steps: 3,
        ..IpsoConfig::default()
    };
    // The same plan (the option draws nothing), of which only the first 3 steps are executed.
    let cut = ipso_decide(&p, &cost(&[cell]), &cut_cfg, &o, state, 3);
    assert!(cut.planned);
    assert_eq!(cut.actions, full.actions[..3 * 2]);
    // A call that follows the policy still executes all of its action steps.
    let free = ipso_decide(&p, &cost(&[]), &cut_cfg, &o, state, 3);
    assert!(!free.planned);
    assert_eq!(free.actions.len(), 8 * 2);
    let too_many = IpsoConfig {
        plan_steps: 9,
        ..IpsoConfig::default()
    };
    let err = IpsoController::new(p.clone(), cost(&[]), too_many, Objective::Ipso)
        .err()
        .unwrap();
    assert!(err.contains("ipso.plan_steps"), "{err}");
}

#[test]
fn action_steps_shorten_every_call_and_are_bounded_by_the_horizon() {
    let p = policy();
    let (agent, goal, cell) = CASES[0];
    let o = obs(agent, goal);
    let state = [agent[0] as f64, agent[1] as f64];
    let short = IpsoConfig {
        action_steps: 4,
        ..IpsoConfig::default()
    };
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
        let cfg = IpsoConfig {
            action_steps: k,
            ..IpsoConfig::default()
        };
        IpsoController::new(p.clone(), cost(&[]), cfg, Objective::Ipso).err()
    };
    assert!(err(31).is_none());
    let msg = err(32).expect("32 steps do not fit");
    assert!(
        msg.contains("ipso.action_steps") && msg.contains("31"),
        "{msg}"
    );
    // plan_steps is bounded by the steps executed, not by the policy's own.
    let both = IpsoConfig {
        action_steps: 4,
        plan_steps: 6,
        ..IpsoConfig::default()
    };
    let msg = IpsoController::new(p.clone(), cost(&[]), both, Objective::Ipso)
        .err()
        .expect("plan_steps 6 > action_steps 4");
    assert!(msg.contains("ipso.plan_steps"), "{msg}");
}
