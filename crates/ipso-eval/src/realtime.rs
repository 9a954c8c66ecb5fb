//! The real-time check of `ipso eval --realtime`: which controller calls ran past the control
//! period, the time the chunk executed before the next call takes on the robot (PushT: 8
//! steps at 10 Hz, 0.8 s; the maze: 8 steps of 0.04 s, its demonstrations' control step).

use crate::maze::{ReplanTime, TrialTiming};
use serde::Serialize;

/// The maze's control step, seconds: its demonstrations are a point mass simulated at dt 0.01
/// and recorded every 4th physics step.
pub const MAZE_STEP_S: f64 = 0.04;

/// The control period of a chunk of `action_steps` steps of `step_s` seconds each.
pub fn control_period_s(step_s: f64, action_steps: usize) -> f64 {
    step_s * action_steps as f64
}

/// Indices of the calls of `replans` that took longer than `period_s`.
pub fn late_calls(replans: &[ReplanTime], period_s: f64) -> Vec<usize> {
    replans
        .iter()
        .enumerate()
        .filter(|(_, r)| r.wall_s > period_s)
        .map(|(i, _)| i)
        .collect()
}

/// How many calls of an evaluation ran past the control period.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RealtimeSummary {
    /// The control period, seconds.
    pub period_s: f64,
    /// Controller calls.
    pub calls: usize,
    /// Calls longer than the period.
    pub late_calls: usize,
    /// Of those, calls in which the planner ran.
    pub late_planned_calls: usize,
    /// Trials with at least one late call.
    pub trials_with_late_calls: usize,
    /// The longest call, seconds.
    pub longest_call_s: Option<f64>,
}

impl RealtimeSummary {
    /// Count the late calls of the timing lines `lines` against `period_s`.
    pub fn of(lines: &[TrialTiming], period_s: f64) -> Self {
        let all = || lines.iter().flat_map(|l| l.replans.iter());
        let late = || all().filter(|r| r.wall_s > period_s);
        Self {
            period_s,
            calls: all().count(),
            late_calls: late().count(),
            late_planned_calls: late().filter(|r| r.planned).count(),
            trials_with_late_calls: lines
                .iter()
                .filter(|l| !late_calls(&l.replans, period_s).is_empty())
                .count(),
            longest_call_s: all().map(|r| r.wall_s).max_by(f64::total_cmp),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn calls_past_the_period_are_counted_per_call_and_per_trial() {
        let call = |wall_s, planned| ReplanTime { wall_s, planned };
        let line = |trial, replans| TrialTiming {
            trial,
            wall_s: 1.0,
            replans,
            late_calls: Vec::new(),
        };
        let period = control_period_s(0.1, 8);
        assert!((period - 0.8).abs() < 1e-12);
        let lines = vec![
            line(0, vec![call(0.2, false), call(0.81, true), call(1.5, true)]),
            line(1, vec![call(0.8, true), call(0.9, false)]),
            line(2, vec![call(0.1, false)]),
        ];
        assert_eq!(late_calls(&lines[0].replans, period), vec![1, 2]);
        // Exactly the period is in time.
        assert_eq!(late_calls(&lines[1].replans, period), vec![1]);
        let s = RealtimeSummary::of(&lines, period);
        assert_eq!(
            (
                s.calls,
                s.late_calls,
                s.late_planned_calls,
                s.trials_with_late_calls
            ),
            (6, 3, 2, 2)
        );
        assert_eq!(s.longest_call_s, Some(1.5));
    }
}
