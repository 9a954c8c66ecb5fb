//! The maze protocol: seeded trials (start, goal, optional obstacle), the receding-horizon
//! runner, per-trial records, timings and executed paths.

mod figure;
mod placement;
mod runner;
mod timing;
mod trials;

pub use figure::{Panel, figure1, panel_color};
pub use placement::{
    HORIZON_SPEED, PlacedTrial, Placement, horizon_moves, obstacle_cell, obstacle_trials,
    placed_trials,
};
pub use runner::{
    MazeEvent, MazeRunOptions, ReplanTime, TrialPath, TrialRecord, TrialTiming, TrialTrace,
    run_maze_trial, run_maze_trial_observed,
};
pub use timing::{TimingSummary, median};
pub use trials::{MazeTrial, draw_trial, make_trial, make_trials};
