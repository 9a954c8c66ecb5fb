//! Extension `sample_pick = "finish"`: a replan checks, of its policy draws, one predicted to
//! finish the task (the soonest first), else the free one whose predicted end lies nearest the
//! goal — the policy's own sequences, ranked by the planning model with the goal's position.

use super::SamplePick;
use crate::maze::EnvCost;

/// The finish pick: free draws first (a violating one only when none is free), then those
/// predicted to finish ([`EnvCost::finish`]), soonest first, then the nearest the goal
/// ([`EnvCost::goal`]); ties go to the first draw.
pub struct FinishPick {
    /// A draw with Σ G above this is not free (IPSO's switch threshold).
    pub threshold: f64,
}

impl FinishPick {
    /// The rank of one draw's predicted costs (lower is better).
    fn rank(&self, e: &EnvCost) -> f64 {
        let rank = match e.finish {
            Some(step) => step as f64 - 1e9,
            None => e.goal,
        };
        rank + if e.violations > self.threshold {
            1e12
        } else {
            0.0
        }
    }
}

impl SamplePick for FinishPick {
    fn pick(&self, n: usize, costs: &mut dyn FnMut() -> Vec<EnvCost>) -> usize {
        if n <= 1 {
            return 0;
        }
        let ranks: Vec<f64> = costs().iter().map(|e| self.rank(e)).collect();
        crate::phr::argmin_first(&ranks)
    }

    fn uses_goal(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cost(violations: f64, goal: f64, finish: Option<usize>) -> EnvCost {
        EnvCost {
            violations,
            margin: 0.0,
            goal,
            finish,
        }
    }

    #[test]
    fn free_finishing_draws_come_first_then_the_nearest() {
        let pick = FinishPick { threshold: 0.0 };
        // Blocked but finishing at once < free nearest < free finishing later < free finishing sooner.
        let draws = [
            cost(1.0, 0.0, Some(0)),
            cost(0.0, 3.0, None),
            cost(0.0, 9.0, Some(5)),
            cost(0.0, 9.0, Some(2)),
        ];
        assert_eq!(pick.pick(4, &mut || draws.to_vec()), 3);
        assert_eq!(pick.pick(2, &mut || draws[..2].to_vec()), 1);
        // Nothing free: the ranks still order the blocked ones.
        let blocked = [cost(2.0, 5.0, None), cost(1.0, 4.0, None)];
        assert_eq!(pick.pick(2, &mut || blocked.to_vec()), 1);
        // One draw: no costs needed.
        assert_eq!(pick.pick(1, &mut || unreachable!()), 0);
    }
}
