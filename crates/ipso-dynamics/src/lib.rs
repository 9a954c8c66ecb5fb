//! Planning models T(o_plan, a) → o_plan': predict where a batch of action sequences goes.

pub mod maze;
pub mod pusht;

/// Predicts planning states for a batch of raw action sequences.
pub trait DynamicsModel {
    /// Width of one planning state (the model's input).
    fn state_dim(&self) -> usize;
    /// Width of one predicted step (the model's output per step; may differ from
    /// [`state_dim`](Self::state_dim), e.g. PushT plans from two observations and a velocity
    /// but predicts one observation per step).
    fn predicted_dim(&self) -> usize;
    /// Width of one action.
    fn action_dim(&self) -> usize;
    /// From `state` (state_dim), roll out `actions` (N, H, action_dim) row-major and write the
    /// H predicted steps of each sequence, (N, H, predicted_dim), into `out` (cleared first).
    fn predict(&self, state: &[f64], actions: &[f32], horizon: usize, out: &mut Vec<f64>);
}
