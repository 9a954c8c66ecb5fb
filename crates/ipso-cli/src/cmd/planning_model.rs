//! The planning model a PushT method predicts with: a learned keypoint dynamics model
//! (`full`, `weak` or a model directory) or the simulator itself (`oracle`).

use anyhow::{Context, Result};
use ipso_dynamics::DynamicsModel;
use ipso_dynamics::pusht::model::LearnedDynamics;
use ipso_dynamics::pusht::oracle::OracleDynamics;
use std::path::PathBuf;
use std::sync::Arc;

/// A PushT planning model.
#[derive(Clone)]
pub enum PlanningModel {
    /// A learned keypoint model (shared, so cloning a controller's cost copies no weights).
    Learned(Arc<LearnedDynamics>),
    /// The simulator.
    Oracle(Arc<OracleDynamics>),
}

impl PlanningModel {
    /// `full`, `weak`, `oracle` or a model directory; also returns the file whose fingerprint
    /// identifies the model (none for the oracle).
    pub fn load(name: &str) -> Result<(Self, Option<PathBuf>)> {
        if name == "oracle" {
            return Ok((Self::Oracle(Arc::new(OracleDynamics::default())), None));
        }
        let dir = match name {
            "full" | "weak" => PathBuf::from("models/pusht_dynamics").join(name),
            other => PathBuf::from(other),
        };
        let m = ipso_dynamics::pusht::io::load(&dir)
            .with_context(|| format!("cannot load the PushT dynamics model {}", dir.display()))?;
        Ok((
            Self::Learned(Arc::new(m)),
            Some(dir.join("model.safetensors")),
        ))
    }
}

impl DynamicsModel for PlanningModel {
    fn state_dim(&self) -> usize {
        match self {
            Self::Learned(m) => m.state_dim(),
            Self::Oracle(o) => o.state_dim(),
        }
    }
    fn action_dim(&self) -> usize {
        match self {
            Self::Learned(m) => m.action_dim(),
            Self::Oracle(o) => o.action_dim(),
        }
    }
    fn predicted_dim(&self) -> usize {
        match self {
            Self::Learned(m) => m.predicted_dim(),
            Self::Oracle(o) => o.predicted_dim(),
        }
    }
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>) {
        match self {
            Self::Learned(m) => m.predict(state, actions, horizon, out),
            Self::Oracle(o) => o.predict(state, actions, horizon, out),
        }
    }
}
