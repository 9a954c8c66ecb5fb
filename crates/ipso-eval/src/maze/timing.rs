//! Wall-time summaries of an evaluation: whole trials and single controller calls (the IPSO
//! replan time the paper reports), from the `timing.jsonl` lines.

use super::runner::TrialTiming;
use serde::Serialize;

/// Medians and totals of an evaluation's wall times, seconds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingSummary {
    /// Sum of the trials' wall times.
    pub total_s: f64,
    /// Median wall time of a trial.
    pub median_trial_s: Option<f64>,
    /// Number of controller calls in which the planner ran.
    pub planned_calls: usize,
    /// Median wall time of a call in which the planner ran (an IPSO replan).
    pub median_planned_call_s: Option<f64>,
    /// Number of calls that only sampled the policy.
    pub policy_calls: usize,
    /// Median wall time of a call without planning.
    pub median_policy_call_s: Option<f64>,
}

/// The median of `v` (mean of the two middle values for an even count); `None` when empty.
pub fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

impl TimingSummary {
    /// Summarise the timing lines of an evaluation.
    pub fn of(lines: &[TrialTiming]) -> Self {
        let calls = |planned: bool| -> Vec<f64> {
            lines
                .iter()
                .flat_map(|l| l.replans.iter())
                .filter(|r| r.planned == planned)
                .map(|r| r.wall_s)
                .collect()
        };
        let (planned, policy) = (calls(true), calls(false));
        Self {
            total_s: lines.iter().map(|l| l.wall_s).sum(),
            median_trial_s: median(lines.iter().map(|l| l.wall_s).collect()),
            planned_calls: planned.len(),
            median_planned_call_s: median(planned),
            policy_calls: policy.len(),
            median_policy_call_s: median(policy),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maze::ReplanTime;

    #[test]
    fn medians_and_counts_by_kind_of_call() {
        assert_eq!(median(vec![]), None);
        assert_eq!(median(vec![3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), Some(2.5));
        let call = |wall_s, planned| ReplanTime { wall_s, planned };
        let lines = vec![
            TrialTiming {
                trial: 0,
                wall_s: 2.0,
                replans: vec![call(0.1, false), call(0.9, true)],
                late_calls: Vec::new(),
            },
            TrialTiming {
                trial: 1,
                wall_s: 4.0,
                replans: vec![call(0.3, true), call(0.2, false), call(0.5, true)],
                late_calls: Vec::new(),
            },
        ];
        let s = TimingSummary::of(&lines);
        assert_eq!(s.total_s, 6.0);
        assert_eq!(s.median_trial_s, Some(3.0));
        assert_eq!((s.planned_calls, s.median_planned_call_s), (3, Some(0.5)));
        assert_eq!(
            (s.policy_calls, s.median_policy_call_s),
            (2, Some(0.15000000000000002))
        );
    }
}
