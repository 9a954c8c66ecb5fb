//! IPSO's goal extensions: with a task cost that reports the distance of a sequence's
//! predicted end from a goal, CEM's plans end nearer that goal under `w_goal`; a cost without
//! one refuses the weight; the planner baseline ignores it; the finish pick executes the free
//! draw predicted to finish soonest, else the one ending nearest the goal.

mod common;

use common::{CASES, cost, decide_at, obs, policy};
use ipso_steer::extensions::{Extensions, PickKind};
use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
use ipso_steer::maze::MazeObstacleCost;
use ipso_steer::{EnvCost, ProposalSpec, TaskCost};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The maze cost with a goal point: the goal distance is how far the agent ends (its position
/// plus the executed displacements from step `from`) from `target`, cells; the task counts as
/// finished at the first predicted step the agent is more than `.2` cells from where it
/// started (0: never).
#[derive(Clone)]
struct WithGoal(MazeObstacleCost, [f64; 2], f64);

/// Where raw displacements `seq` (from step `from`) take the agent from `pos`, step by step.
fn path_of(seq: &[f32], pos: &[f64], from: usize) -> Vec<[f64; 2]> {
    seq.chunks_exact(2)
        .skip(from)
        .scan([pos[0], pos[1]], |p, a| {
            *p = [p[0] + a[0] as f64, p[1] + a[1] as f64];
            Some(*p)
        })
        .collect()
}

impl TaskCost for WithGoal {
    fn evaluate(&self, pos: &[f64], raw: &[f32], horizon: usize, from: usize) -> Vec<EnvCost> {
        let mut out = self.0.evaluate(pos, raw, horizon, from);
        for (c, seq) in out.iter_mut().zip(raw.chunks_exact(horizon * 2)) {
            let path = path_of(seq, pos, from);
            let e = path.last().copied().unwrap_or([pos[0], pos[1]]);
            c.goal = (e[0] - self.1[0]).hypot(e[1] - self.1[1]);
            c.finish = path
                .iter()
                .position(|q| self.2 > 0.0 && (q[0] - pos[0]).hypot(q[1] - pos[1]) > self.2);
        }
        out
    }

    fn radial_proposals(
        &self,
        plan_state: &[f64],
        spec: &ProposalSpec<'_>,
        horizon: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f32>> {
        self.0.radial_proposals(plan_state, spec, horizon, rng)
    }

    fn has_goal(&self) -> bool {
        true
    }
}

#[test]
fn a_goal_weight_takes_plans_nearer_the_goal_and_the_planner_ignores_it() {
    let p = policy();
    let plain = IpsoConfig::default();
    let goal = IpsoConfig {
        extensions: Extensions {
            w_goal: 1.0,
            ..Extensions::default()
        },
        ..plain.clone()
    };
    // Per case, a target two cells to the side of the blocked step (not where the policy goes).
    let mut ends = [0.0f64; 2];
    let mut plans = 0;
    for (agent, g, ahead) in CASES {
        let state = [agent[0] as f64, agent[1] as f64];
        let target = [
            state[0] + 2.0 * (g[1] - agent[1]).signum() as f64,
            state[1] - 2.0,
        ];
        let c = WithGoal(cost(&[ahead]), target, 0.0);
        let o = obs(agent, g);
        for seed in 0..3u64 {
            let mut dist = [0.0; 2];
            let mut planned = true;
            for (k, cfg) in [&plain, &goal].into_iter().enumerate() {
                let mut ctrl =
                    IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::Ipso)
                        .unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                let d = decide_at(&mut ctrl, &o, &state, &mut rng);
                planned &= d.planned;
                let plan = d.samples.last().unwrap();
                dist[k] = c.evaluate(&state, plan, p.horizon(), 1)[0].goal;
            }
            if planned {
                plans += 1;
                for k in 0..2 {
                    ends[k] += dist[k];
                }
            }
            // The planner baseline gives the same plan with or without the weight.
            let plan_with = |cfg: &IpsoConfig| {
                let mut ctrl =
                    IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::PlannerOnly)
                        .unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                decide_at(&mut ctrl, &o, &state, &mut rng).actions
            };
            assert_eq!(plan_with(&plain), plan_with(&goal));
        }
    }
    assert!(plans >= 6, "only {plans} of 12 decisions planned in both");
    let (a, b) = (ends[0] / plans as f64, ends[1] / plans as f64);
    eprintln!("{plans} plans: mean end distance {b:.3} with the goal term, {a:.3} without");
    assert!(
        b < 0.6 * a,
        "mean end distance {b:.2} with the goal term, {a:.2} without"
    );
    // The maze's own cost reports no goal distance: the weight is refused, naming it.
    let err = IpsoController::new(p, cost(&[]), goal, Objective::Ipso)
        .map(|_| ())
        .unwrap_err();
    assert!(err.contains("ipso.extensions"), "{err}");
}

#[test]
fn the_finish_pick_executes_the_hand_ranked_free_draw() {
    let p = policy();
    let per = p.horizon() * p.action_dim();
    let cfg = IpsoConfig {
        extensions: Extensions {
            sample_pick: PickKind::Finish,
            w_goal: 0.05,
            ..Extensions::default()
        },
        ..IpsoConfig::default()
    };
    let (mut not_first, mut not_nearest) = (0, 0);
    for (agent, g, ahead) in CASES {
        let state = [agent[0] as f64, agent[1] as f64];
        // A target behind the agent, away from where the policy heads.
        let target = [2.0 * state[0] - g[0] as f64, 2.0 * state[1] - g[1] as f64];
        let o = obs(agent, g);
        for cells in [vec![], vec![ahead]] {
            let c = WithGoal(cost(&cells), target, 1.5);
            for seed in 0..3u64 {
                // The controller's first use of its generator is drawing the policy samples.
                let draws = p
                    .sample(&o, cfg.policy_samples, &mut ChaCha8Rng::seed_from_u64(seed))
                    .unwrap();
                // Hand-ranked: free draws first; among them those that finish, the soonest
                // first; else the nearest the goal.
                let env = c.evaluate(&state, &draws, p.horizon(), 1);
                let free: Vec<usize> = (0..env.len())
                    .filter(|&i| env[i].violations == 0.0)
                    .collect();
                let pool = if free.is_empty() {
                    (0..env.len()).collect()
                } else {
                    free
                };
                let by = |key: &dyn Fn(&EnvCost) -> f64| {
                    *pool
                        .iter()
                        .min_by(|&&x, &&y| key(&env[x]).total_cmp(&key(&env[y])))
                        .unwrap()
                };
                let nearest = by(&|e: &EnvCost| e.goal);
                let best = if pool.iter().any(|&i| env[i].finish.is_some()) {
                    by(&|e: &EnvCost| e.finish.map_or(f64::INFINITY, |s| s as f64))
                } else {
                    nearest
                };
                not_first += usize::from(best != 0);
                not_nearest += usize::from(best != nearest);
                let mut ctrl =
                    IpsoController::new(p.clone(), c.clone(), cfg.clone(), Objective::Ipso)
                        .unwrap();
                let d = decide_at(&mut ctrl, &o, &state, &mut ChaCha8Rng::seed_from_u64(seed));
                if cells.is_empty() {
                    assert!(!d.planned, "no obstacle: nothing to plan around");
                }
                // The checked draw comes first in the decision's samples, planned or not.
                assert_eq!(d.samples[0], draws[best * per..(best + 1) * per]);
            }
        }
    }
    assert!(
        not_first >= 6,
        "the picked draw was not the first in {not_first} of 24 only"
    );
    assert!(
        not_nearest >= 3,
        "the finish pick differs from the nearest draw in {not_nearest} of 24 only"
    );
    // Without a goal distance the pick is refused, naming the extensions.
    let err = IpsoController::new(p.clone(), cost(&[]), cfg, Objective::Ipso)
        .map(|_| ())
        .unwrap_err();
    assert!(err.contains("ipso.extensions"), "{err}");
}
