//! Steering a diffusion policy at run time: the policy-alignment cost C_π, environment costs,
//! the Cross-Entropy Method, and the controllers (Policy, Planner, IPSO, PHR, Guided) behind one
//! [`Controller`] trait.

pub mod alignment;
pub mod cem;
pub mod controller;
pub mod cost;
pub mod guided;
pub mod ipso;
pub mod maze;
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

/// True for a count option that is off (0): such options are left out of serialized settings,
/// so records of runs made before the option existed still match.
pub fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// True for a switch that is off, left out of serialized settings like [`is_zero`].
pub fn is_false(b: &bool) -> bool {
    !*b
}

/// True for a real-valued option that is off (0.0), left out of serialized settings like
/// [`is_zero`].
pub fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}
