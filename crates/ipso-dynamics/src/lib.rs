//! Planning models T(o_plan, a) → o_plan': predict where a batch of action sequences goes.

pub mod maze;

/// Predicts planning states for a batch of raw action sequences.
pub trait DynamicsModel {
    /// Width of one planning state.
    fn state_dim(&self) -> usize;
    /// Width of one action.
    fn action_dim(&self) -> usize;
    /// From `state` (state_dim), roll out `actions` (N, H, action_dim) row-major and write the
    /// H predicted states of each sequence, (N, H, state_dim), into `out` (cleared first).
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>);
}
