//! Seeded maze trials: trial i of seed S always has the same start and goal cells.

pub use crate::seeds::trial_rng;
use ipso_envs::maze::{Cell, MazeLayout};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// One trial of the maze protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct MazeTrial {
    /// Index within the run.
    pub index: usize,
    /// Start cell.
    pub start: Cell,
    /// Goal cell (distinct from the start).
    pub goal: Cell,
}

/// `n` trials with random distinct free start and goal cells.
pub fn make_trials(layout: &MazeLayout, n: usize, seed: u64) -> Vec<MazeTrial> {
    (0..n)
        .map(|index| make_trial(layout, index, seed))
        .collect()
}

/// Trial `index` of seed `seed` alone, the same as `make_trials(…)[index]`.
pub fn make_trial(layout: &MazeLayout, index: usize, seed: u64) -> MazeTrial {
    draw_trial(layout, index, &mut trial_rng(seed, index))
}

/// Trial `index` with distinct free start and goal cells drawn from `rng`.
pub fn draw_trial(layout: &MazeLayout, index: usize, rng: &mut impl Rng) -> MazeTrial {
    let free = layout.free_cells();
    let s = rng.random_range(0..free.len());
    let mut g = rng.random_range(0..free.len() - 1);
    if g >= s {
        g += 1;
    }
    MazeTrial {
        index,
        start: free[s],
        goal: free[g],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trials_are_seeded_distinct_and_free() {
        let layout = MazeLayout::large();
        let a = make_trials(&layout, 20, 3);
        assert_eq!(a, make_trials(&layout, 20, 3));
        assert_ne!(a, make_trials(&layout, 20, 4));
        for t in &a {
            assert_ne!(t.start, t.goal);
            assert!(layout.is_free(t.start) && layout.is_free(t.goal));
        }
        // A trial does not depend on how many trials are made.
        assert_eq!(make_trials(&layout, 5, 3)[..], a[..5]);
        assert_eq!(make_trial(&layout, 7, 3), a[7]);
    }
}
