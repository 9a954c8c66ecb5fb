//! Where a replan's time goes: wall-time counters per phase (policy draws, C_π forwards,
//! dynamics rollouts, the environment cost G), kept on the calling thread only while
//! [`measure`] runs, for `ipso bench ipso`. Outside [`measure`] a timed phase costs one
//! thread-local read; what is computed never depends on it.

use std::cell::RefCell;
use std::time::{Duration, Instant};

/// A timed phase of a controller call.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    /// Sampling the policy (all draws of one call, DDIM included).
    PolicyDraws,
    /// The policy-alignment cost C_π (its batched U-Net forwards).
    Alignment,
    /// The planning model's rollouts (inside [`Phase::EnvCost`]).
    Dynamics,
    /// The environment cost of a batch of sequences, its rollouts included.
    EnvCost,
}

/// Accumulated wall time per phase.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseTimes {
    /// Policy sampling.
    pub policy_draws: Duration,
    /// C_π.
    pub alignment: Duration,
    /// Dynamics rollouts.
    pub dynamics: Duration,
    /// Environment cost, rollouts included.
    pub env_cost: Duration,
}

impl PhaseTimes {
    /// G alone: the environment cost less its rollouts.
    pub fn g_only(&self) -> Duration {
        self.env_cost.saturating_sub(self.dynamics)
    }

    /// What `total` leaves after the timed phases: CEM's own work (sampling candidates,
    /// sorting, refitting), proposals and copies.
    pub fn rest(&self, total: Duration) -> Duration {
        total.saturating_sub(self.policy_draws + self.alignment + self.env_cost)
    }

    fn slot(&mut self, phase: Phase) -> &mut Duration {
        match phase {
            Phase::PolicyDraws => &mut self.policy_draws,
            Phase::Alignment => &mut self.alignment,
            Phase::Dynamics => &mut self.dynamics,
            Phase::EnvCost => &mut self.env_cost,
        }
    }
}

thread_local! {
    static CLOCK: RefCell<Option<PhaseTimes>> = const { RefCell::new(None) };
}

/// Run `f`, adding its wall time to `phase` when this thread is inside [`measure`].
pub fn timed<T>(phase: Phase, f: impl FnOnce() -> T) -> T {
    if !CLOCK.with(|c| c.borrow().is_some()) {
        return f();
    }
    let start = Instant::now();
    let out = f();
    let spent = start.elapsed();
    CLOCK.with(|c| {
        if let Some(t) = c.borrow_mut().as_mut() {
            *t.slot(phase) += spent;
        }
    });
    out
}

/// Run `f` with the phase counters of this thread on; returns its result, its wall time and
/// the time each phase took inside it.
pub fn measure<T>(f: impl FnOnce() -> T) -> (T, Duration, PhaseTimes) {
    let outer = CLOCK.with(|c| c.borrow_mut().replace(PhaseTimes::default()));
    let start = Instant::now();
    let out = f();
    let total = start.elapsed();
    let times = CLOCK.with(|c| std::mem::replace(&mut *c.borrow_mut(), outer));
    (out, total, times.unwrap_or_default())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spin(d: Duration) {
        let s = Instant::now();
        while s.elapsed() < d {}
    }

    #[test]
    fn phases_add_up_inside_measure_only() {
        // Outside `measure` nothing is kept.
        timed(Phase::Alignment, || spin(Duration::from_millis(2)));
        let ((), total, t) = measure(|| {
            timed(Phase::Alignment, || spin(Duration::from_millis(3)));
            timed(Phase::EnvCost, || {
                timed(Phase::Dynamics, || spin(Duration::from_millis(2)));
                spin(Duration::from_millis(1));
            });
            timed(Phase::Alignment, || spin(Duration::from_millis(3)));
        });
        assert!(t.alignment >= Duration::from_millis(6), "{t:?}");
        assert!(t.dynamics >= Duration::from_millis(2), "{t:?}");
        assert!(t.env_cost >= t.dynamics + Duration::from_millis(1), "{t:?}");
        assert!(t.g_only() >= Duration::from_millis(1), "{t:?}");
        assert_eq!(t.policy_draws, Duration::ZERO);
        assert!(total >= t.alignment + t.env_cost);
        assert!(t.rest(total) <= total);
        // And after it ends, the thread's counters are off again.
        let ((), _, inner) = measure(|| ());
        assert_eq!(inner, PhaseTimes::default());
    }
}
