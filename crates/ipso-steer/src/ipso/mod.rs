//! IPSO and the planner-only baseline, for any task ([`crate::cost::TaskCost`]). At every
//! replan IPSO draws the policy, predicts its first draw with the dynamics model, executes it
//! when Σ G ≤ g, and otherwise runs CEM on w_π · C_π + w_G · G + w_m · margin from radial
//! proposals and the policy's draws (`plan.rs`), executing the best sequence's first steps.
//! The planner baseline always runs CEM, on G (and the margin) alone. The named extensions
//! (`crate::extensions`) plug in as proposal sources and a sample pick; with none, this is
//! the paper's method.

mod config;
mod plan;

pub use config::IpsoConfig;

use crate::controller::{Context, Controller, Decision, executed_slice};
use crate::cost::TaskCost;
use crate::extensions::finish::FinishPick;
use crate::extensions::redirect::RedirectedSamples;
use crate::extensions::variants::PolicyVariants;
use crate::extensions::{FirstDraw, PickKind, ProposalSource, Replan, SamplePick};
use crate::phases::{Phase, timed};
use ipso_policy::DiffusionPolicy;
use ipso_policy::error::PolicyError;
use std::sync::Arc;

/// Which objective CEM minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Objective {
    /// C_π + G: IPSO.
    Ipso,
    /// G only: the planner baseline.
    PlannerOnly,
}

/// IPSO (or the planner baseline), for any task cost.
///
/// ```
/// use ipso_envs::maze::MazeLayout;
/// use ipso_policy::DiffusionPolicy;
/// use ipso_steer::controller::{Context, Controller};
/// use ipso_steer::ipso::{IpsoConfig, IpsoController, Objective};
/// use ipso_steer::maze::MazeObstacleCost;
/// use rand::SeedableRng;
///
/// # let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
/// # let policy = std::sync::Arc::new(DiffusionPolicy::load(dir.as_ref())?);
/// # let _ = || -> Result<(), Box<dyn std::error::Error>> {
/// let policy = std::sync::Arc::new(DiffusionPolicy::load("models/maze".as_ref())?);
/// # Ok(()) };
/// // G: what the planner knows of the new constraint, an obstacle in cell (1, 2).
/// let cost = MazeObstacleCost::new(&MazeLayout::large(), [(1, 2)]);
/// let mut ipso = IpsoController::new(policy, cost, IpsoConfig::default(), Objective::Ipso)?;
/// // Two observation steps of (row, col, goal row, goal col): at (1, 1), heading for (1, 4).
/// let history = [1.0f32, 1.0, 1.0, 4.0, 1.0, 1.0, 1.0, 4.0];
/// let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
/// let ctx = Context {
///     obs_history: &history,
///     frames: None, // a keypoint policy sees no images
///     plan_state: &[1.0, 1.0],
///     rng: &mut rng,
/// };
/// let decision = ipso.decide(ctx)?; // the policy's draw would hit it, so IPSO plans
/// println!("planned {}, next displacements {:?}", decision.planned, decision.actions);
/// assert!(decision.planned);
/// assert_eq!(decision.actions.len(), 8 * 2); // 8 executed displacements
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct IpsoController<C: TaskCost> {
    policy: Arc<DiffusionPolicy>,
    cost: C,
    cfg: IpsoConfig,
    objective: Objective,
    /// Extensions that add proposals (IPSO only), in the order they draw.
    sources: Vec<Box<dyn ProposalSource>>,
    /// Which policy draw is checked and executed.
    pick: Box<dyn SamplePick>,
    /// CEM's last elites (raw) when the last call planned; empty otherwise.
    last_elites: Vec<Vec<f32>>,
}

impl<C: TaskCost> IpsoController<C> {
    /// Build a controller for `objective`; refuses settings that fail
    /// [`IpsoConfig::validate`] or extensions that the task cannot serve, with a message naming
    /// the setting.
    pub fn new(
        policy: Arc<DiffusionPolicy>,
        cost: C,
        cfg: IpsoConfig,
        objective: Objective,
    ) -> Result<Self, String> {
        cfg.validate()?;
        let ext = &cfg.extensions;
        // The controller's own copy of the policy executes `action_steps` per call; the
        // policy's check names the room its horizon leaves.
        let policy = match ext.action_steps {
            0 => policy,
            k => Arc::new((*policy).clone().with_action_steps(k).map_err(|e| {
                format!("ipso.extensions.action_steps: {e}; 0 keeps the policy's own")
            })?),
        };
        let needs_goal = ext.w_goal > 0.0 || ext.sample_pick == PickKind::Finish;
        crate::check(
            !needs_goal || cost.has_goal(),
            "ipso.extensions",
            "w_goal and sample_pick = \"finish\" need a task cost that reports the goal \
             distance (use 0 and \"first\")",
        )?;
        let mut sources: Vec<Box<dyn ProposalSource>> = Vec::new();
        if ext.policy_variants > 0 {
            sources.push(Box::new(PolicyVariants {
                per_draw: ext.policy_variants,
                std: ext.variant_std,
            }));
        }
        if ext.redirected_samples > 0 {
            let retarget = cost.retarget().ok_or_else(|| {
                "ipso.extensions.redirected_samples: this task has no goal in its observation \
                 to move (use 0)"
                    .to_string()
            })?;
            sources.push(Box::new(RedirectedSamples::new(
                retarget,
                ext.redirected_samples,
                ext.redirect_distances.clone(),
                ext.commit_replans,
            )));
        }
        let pick: Box<dyn SamplePick> = match ext.sample_pick {
            PickKind::First => Box::new(FirstDraw),
            PickKind::Finish => Box::new(FinishPick {
                threshold: cfg.threshold,
            }),
        };
        Ok(Self {
            policy,
            cost,
            cfg,
            objective,
            sources,
            pick,
            last_elites: Vec::new(),
        })
    }

    /// The goal an extension is following (`commit_replans`): the observation history it asks
    /// the policy with and the replans left; None when none is followed.
    pub fn committed(&self) -> Option<(&[f32], usize)> {
        self.sources.iter().find_map(|s| s.committed())
    }

    /// Σ G of raw sequences (N, H, A) predicted from `plan_state`: what the switch compares
    /// with the threshold.
    fn violations(&self, plan_state: &[f64], seqs: &[f32]) -> Vec<f64> {
        let p = &self.policy;
        let from = p.meta.obs_steps - 1;
        let costs = timed(Phase::EnvCost, || {
            self.cost.evaluate(plan_state, seqs, p.horizon(), from)
        });
        costs.iter().map(|c| c.violations).collect()
    }

    /// A decision that executes the policy-made sequence `seq` (raw, H × A).
    fn follow(&self, seq: Vec<f32>) -> Decision {
        Decision {
            actions: executed_slice(&self.policy, &seq).to_vec(),
            samples: vec![seq],
            planned: false,
        }
    }
}

impl<C: TaskCost> Controller for IpsoController<C> {
    fn name(&self) -> &str {
        match self.objective {
            Objective::Ipso => "ipso",
            Objective::PlannerOnly => "planner",
        }
    }

    fn elites(&self) -> &[Vec<f32>] {
        &self.last_elites
    }

    fn decide(&mut self, ctx: Context<'_>) -> Result<Decision, PolicyError> {
        let p = self.policy.clone();
        self.last_elites.clear();
        if self.objective == Objective::PlannerOnly {
            let best = self.plan(ctx, &[], &[])?;
            return Ok(Decision {
                actions: executed_slice(&p, &best).to_vec(),
                samples: vec![best],
                planned: true,
            });
        }
        let before = Replan {
            policy: &p,
            obs_history: ctx.obs_history,
            frames: ctx.frames,
            plan_state: ctx.plan_state,
            draws: &[],
        };
        let mut sources = std::mem::take(&mut self.sources);
        let free = |seq: &[f32]| self.violations(ctx.plan_state, seq)[0] <= self.cfg.threshold;
        let mut lead = None;
        for s in sources.iter_mut() {
            lead = s.lead(&before, &free, ctx.rng)?;
            if lead.is_some() {
                break;
            }
        }
        self.sources = sources;
        if let Some(seq) = lead {
            return Ok(self.follow(seq));
        }
        // The reference method: the policy's draws, the picked one checked against G. When the
        // pick is the first draw, it is drawn alone and the others only if the planner runs;
        // otherwise the generator skips their noise, so it moves on as after all n draws.
        let n = self.cfg.policy_samples;
        let first = if self.pick.first_only() && p.draws_split() {
            1
        } else {
            n
        };
        // The condition once per replan (an image policy encodes its frames here).
        let cond = timed(Phase::PolicyDraws, || p.condition(&ctx.observation()))?;
        let mut seqs = timed(Phase::PolicyDraws, || {
            p.sample_from_condition(&cond, first, ctx.rng)
        });
        let per = p.horizon() * p.action_dim();
        let from = p.meta.obs_steps - 1;
        let k = self.pick.pick(first, &mut || {
            timed(Phase::EnvCost, || {
                self.cost.evaluate(ctx.plan_state, &seqs, p.horizon(), from)
            })
        });
        let checked = seqs[k * per..(k + 1) * per].to_vec();
        if self.violations(ctx.plan_state, &checked)[0] <= self.cfg.threshold {
            p.skip_draws(n - first, ctx.rng);
            return Ok(self.follow(checked));
        }
        if first < n {
            let rest = timed(Phase::PolicyDraws, || {
                p.sample_from_condition(&cond, n - first, ctx.rng)
            });
            seqs.extend(rest);
        }
        let best = self.plan(ctx, &cond, &seqs)?;
        Ok(Decision {
            actions: executed_slice(&p, &best).to_vec(),
            samples: vec![checked, best],
            planned: true,
        })
    }
}
