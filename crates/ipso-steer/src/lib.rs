//! Steering a diffusion policy at run time: the policy-alignment cost C_π, environment costs,
//! the Cross-Entropy Method, and the controllers (Policy, Planner, IPSO, PHR, Guided) behind one
//! [`Controller`] trait.

pub mod alignment;
pub mod cem;
pub mod controller;
pub mod cost;
pub mod extensions;
pub mod guided;
pub mod ipso;
pub mod maze;
pub mod phases;
pub mod phr;
pub mod pusht;

pub use alignment::{AlignmentConfig, alignment_cost};
pub use cem::{CemConfig, CemResult, cem_optimize};
pub use controller::{Controller, Decision, PolicyController};
pub use cost::{EnvCost, ProposalSpec, TaskCost};

/// A check on a setting: `Ok` when `ok`, else the setting's name and what is allowed.
pub(crate) fn check(ok: bool, name: &str, allowed: &str) -> Result<(), String> {
    if ok {
        Ok(())
    } else {
        Err(format!("{name}: {allowed}"))
    }
}
