//! The PushT protocol: seeded trials (a reset seed and, optionally, an obstacle placed by the
//! spec's sampler), the receding-horizon runner, per-trial records and GIFs.

mod gif;
mod runner;
mod trials;

pub use gif::write_gif;
pub use runner::{
    PushTRunOptions, PushTTrace, PushTTrialRecord, SceneState, recorded_episode, run_pusht_trial,
};
pub use trials::{EnvSeeds, PushTTrial, make_pusht_trials};
