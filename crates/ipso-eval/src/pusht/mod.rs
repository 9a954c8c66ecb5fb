//! The PushT protocol: seeded trials (a reset seed and, optionally, an obstacle placed by the
//! spec's sampler), what the policy observes (keypoints or pixels), the receding-horizon
//! runner, per-trial records, their scores and GIFs.

mod gif;
mod observe;
mod runner;
mod score;
mod trials;

pub use gif::{write_gif, write_gif_side_by_side};
pub use observe::{AGENT_STATE_DIM, InputHistory, PolicyInput};
pub use runner::{
    PushTEvent, PushTRunOptions, PushTTrace, PushTTrialRecord, SceneState, recorded_episode,
    run_pusht_trial, run_pusht_trial_observed,
};
pub use score::PushTScore;
pub use trials::{EnvSeeds, PushTTrial, make_pusht_trials};
