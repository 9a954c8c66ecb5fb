//! What a run of PushT trials scored: successes, failure reasons, mean max coverage, and the
//! mean max reward (clip(coverage / 0.95, 0, 1)), the score Diffusion Policy and LeRobot report
//! as "mean score" or "average max reward", so our runs read beside theirs.

use super::PushTTrialRecord;
use ipso_envs::pusht::coverage::reward;
use serde::Serialize;

/// Aggregate scores of PushT trial records.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PushTScore {
    /// Trials scored.
    pub trials: usize,
    /// Trials that reached success.
    pub successes: usize,
    /// Failures by touching the obstacle.
    pub obstacle: usize,
    /// Failures by running out of steps.
    pub timeout: usize,
    /// Mean over trials of the highest coverage reached.
    pub mean_max_coverage: f64,
    /// Mean over trials of the highest reward reached (reward = clip(coverage / threshold, 0, 1)).
    pub mean_max_reward: f64,
    /// Mean environment steps per trial.
    pub mean_steps: f64,
}

impl PushTScore {
    /// Scores `records`, with success at coverage above `success_threshold` (0.95 in PushT).
    /// With no records every count and mean is 0.
    pub fn of(records: &[PushTTrialRecord], success_threshold: f64) -> Self {
        let n = records.len().max(1) as f64;
        let reason = |why: &str| {
            records
                .iter()
                .filter(|r| r.reason.as_deref() == Some(why))
                .count()
        };
        let mean = |f: &dyn Fn(&PushTTrialRecord) -> f64| records.iter().map(f).sum::<f64>() / n;
        Self {
            trials: records.len(),
            successes: records.iter().filter(|r| r.success).count(),
            obstacle: reason("obstacle"),
            timeout: reason("timeout"),
            mean_max_coverage: mean(&|r| r.max_coverage),
            // The reward rises with the coverage, so the highest reward is that of the highest
            // coverage.
            mean_max_reward: mean(&|r| reward(r.max_coverage, success_threshold)),
            mean_steps: mean(&|r| r.steps as f64),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(
        success: bool,
        reason: Option<&str>,
        max_coverage: f64,
        steps: usize,
    ) -> PushTTrialRecord {
        PushTTrialRecord {
            trial: 0,
            method: "policy".into(),
            env_seed: 0,
            obstacle: None,
            success,
            reason: reason.map(str::to_string),
            contact: None,
            steps,
            replans: 0,
            planner_calls: 0,
            max_coverage,
            final_coverage: max_coverage,
        }
    }

    #[test]
    fn scores_count_reasons_and_clip_the_reward_at_one() {
        let records = [
            record(true, None, 0.96, 100),
            record(false, Some("timeout"), 0.76, 300),
            record(false, Some("obstacle"), 0.38, 50),
            record(false, Some("timeout"), 0.0, 300),
        ];
        let s = PushTScore::of(&records, 0.95);
        assert_eq!((s.trials, s.successes, s.obstacle, s.timeout), (4, 1, 1, 2));
        assert!((s.mean_max_coverage - 2.1 / 4.0).abs() < 1e-12);
        // Rewards by hand: 1 (0.96 clipped), 0.8, 0.4, 0.
        assert!((s.mean_max_reward - 2.2 / 4.0).abs() < 1e-12);
        assert!((s.mean_steps - 187.5).abs() < 1e-12);
    }

    #[test]
    fn no_records_score_zero_not_nan() {
        let s = PushTScore::of(&[], 0.95);
        assert_eq!(s.trials, 0);
        assert_eq!((s.mean_max_coverage, s.mean_max_reward), (0.0, 0.0));
    }
}
