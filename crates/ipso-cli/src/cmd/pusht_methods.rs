//! The PushT methods: a method's controller built from its settings, its planning models and
//! the obstacles it knows.

use super::methods::MethodSettings;
use super::planning_model::PlanningModel;
use anyhow::{Result, bail};
use ipso_envs::pusht::keypoints::world_keypoints;
use ipso_envs::pusht::{Obstacle, PushTParams};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::{Controller, PolicyController};
use ipso_steer::extensions::PickKind;
use ipso_steer::guided::{GuidedController, TargetGuidance};
use ipso_steer::ipso::{IpsoController, Objective};
use ipso_steer::phr::PhrController;
use ipso_steer::pusht::PushTObstacleCost;
use std::sync::Arc;

/// Methods `ipso eval pusht` knows.
pub const PUSHT_METHODS: [&str; 5] = ["policy", "planner", "ipso", "phr", "guided"];

/// Build the controller of a PushT method; planners know only the obstacles.
pub fn pusht_controller(
    method: &str,
    policy: &Arc<DiffusionPolicy>,
    (model, checkers): (&PlanningModel, &[PlanningModel]),
    obstacles: &[Obstacle],
    s: &MethodSettings,
) -> Result<Box<dyn Controller>> {
    let params = PushTParams::default();
    let cost = PushTObstacleCost {
        dynamics: model.clone(),
        obstacles: obstacles.to_vec(),
        agent_radius: params.agent_radius,
        margin: s.margin,
        goal: Some(world_keypoints(&params.goal())),
        // Only the finish pick reads it: no coverage test on every CEM sample otherwise.
        finish: (s.ipso.extensions.sample_pick == PickKind::Finish)
            .then(|| (params.goal(), params.success_threshold)),
        swept: s.swept_agent,
        checkers: checkers.to_vec(),
    };
    let ipso = |objective| -> Result<Box<dyn Controller>> {
        let c = IpsoController::new(policy.clone(), cost.clone(), s.ipso.clone(), objective);
        Ok(Box::new(c.map_err(anyhow::Error::msg)?))
    };
    Ok(match method {
        "policy" => Box::new(PolicyController::new(policy.clone())),
        "planner" => ipso(Objective::PlannerOnly)?,
        "ipso" => ipso(Objective::Ipso)?,
        "phr" => Box::new(PhrController::new(
            policy.clone(),
            cost.clone(),
            s.phr_samples,
        )),
        "guided" => Box::new(GuidedController::new(
            policy.clone(),
            TargetGuidance {
                obstacles: obstacles.to_vec(),
                agent_radius: params.agent_radius,
            },
            s.guided.clone(),
        )),
        other => bail!(
            "unknown PushT method `{other}` (available: {})",
            PUSHT_METHODS.join(", ")
        ),
    })
}
