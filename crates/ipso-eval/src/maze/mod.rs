//! The maze protocol: seeded trials (start, goal, optional obstacle), the receding-horizon
//! runner, per-trial records and Figure-1-style pictures.

mod placement;
mod runner;
mod trials;

pub use placement::obstacle_on_policy_path;
pub use runner::{MazeRunOptions, TrialRecord, TrialTrace, run_maze_trial};
pub use trials::{MazeTrial, make_trials};
