//! Loading demonstrations named in a config (`[data]`), as episode buffers for training.

use anyhow::{Context, Result, anyhow, bail};
use ipso_data::episodes::Episodes;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which demonstrations to train on.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSpec {
    /// `maze` (a store written by `ipso collect maze`), `pusht_keypoints`, or `pusht_image`
    /// (agent position + the 96 x 96 frame per step; see [`load_image_episodes`]).
    pub kind: String,
    /// Path of the store; relative paths start at the working directory. For PushT a
    /// relative path is also looked up under `IPSO_DATA_DIR`.
    pub path: PathBuf,
    /// PushT only: also train on every demonstration mirrored across the goal T's symmetry
    /// axis (`ipso_envs::pusht::mirror`), doubling the data; a held-out demonstration's mirror
    /// is held out too. Not written when false, so older records still match.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirror: bool,
    /// PushT only: train on every demonstration moved rigidly so that its last recorded block
    /// pose lies exactly on the goal (`ipso_envs::pusht::rigid`; none of the recorded ones
    /// passes the success coverage), in place of the recorded ones (validation too). Not
    /// with `mirror`. Not written when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub align_to_goal: bool,
    /// PushT only: an episodes file (`ipso eval pusht --episodes FILE`) whose successful
    /// trials are added as training-only episodes (a policy's own successes; never held out
    /// for validation). Relative to the working directory. Not written when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollouts: Option<PathBuf>,
}

/// Load the episodes of a data spec.
pub fn load_episodes(spec: &DataSpec) -> Result<Episodes> {
    for (set, name) in [
        (spec.mirror, "mirror"),
        (spec.align_to_goal, "align_to_goal"),
        (spec.rollouts.is_some(), "rollouts"),
    ] {
        if set && spec.kind != "pusht_keypoints" {
            bail!(
                "data.{name} is for PushT (`pusht_keypoints`), not `{}`",
                spec.kind
            );
        }
    }
    if spec.mirror && spec.align_to_goal {
        bail!("data.mirror and data.align_to_goal cannot be combined: choose one");
    }
    match spec.kind.as_str() {
        "maze" => ipso_data::maze_demos::load_maze_demos(&spec.path)
            .with_context(|| format!("cannot load maze demonstrations {}", spec.path.display())),
        "pusht_keypoints" => {
            let store = resolve_pusht_store(&spec.path);
            let ds = ipso_data::pusht::PushTDataset::load(&store, false)
                .with_context(|| format!("cannot load the PushT dataset {}", store.display()))?;
            let bad = || format!("{} has inconsistent episodes", store.display());
            let goal = ipso_envs::pusht::PushTParams::default().goal();
            let mut episodes = if spec.align_to_goal {
                ds.goal_aligned_keypoint_episodes(&goal).with_context(bad)?
            } else {
                ds.to_keypoint_episodes().with_context(bad)?
            };
            if spec.mirror {
                let mirrored = ds.mirrored_keypoint_episodes(&goal).with_context(bad)?;
                episodes = episodes.with_copies(mirrored).with_context(bad)?;
            }
            match &spec.rollouts {
                None => Ok(episodes),
                Some(file) => episodes
                    .with_training_only(successful_rollouts(file)?)
                    .with_context(|| format!("cannot add the rollouts of {}", file.display())),
            }
        }
        other => bail!("unknown data kind `{other}` (expected `maze` or `pusht_keypoints`)"),
    }
}

/// Frame size (H, W, C) of the PushT store's `data/img`.
pub const PUSHT_FRAME: [usize; 3] = [96, 96, 3];

/// The demonstrations of a `pusht_image` data spec: episodes observing the agent position
/// (2 values per step) and the store's frames, (N, 96, 96, 3) bytes, one per step.
pub fn load_image_episodes(spec: &DataSpec) -> Result<(Episodes, Vec<u8>)> {
    if spec.kind != "pusht_image" {
        bail!(
            "data kind `{}` has no frames (expected `pusht_image`)",
            spec.kind
        );
    }
    if spec.mirror || spec.align_to_goal || spec.rollouts.is_some() {
        bail!("data.mirror, data.align_to_goal and data.rollouts are for `pusht_keypoints`");
    }
    let store = resolve_pusht_store(&spec.path);
    let ds = ipso_data::pusht::PushTDataset::load(&store, true)
        .with_context(|| format!("cannot load the PushT dataset {}", store.display()))?;
    let obs: Vec<f32> = ds
        .state
        .chunks_exact(5)
        .flat_map(|s| [s[0], s[1]])
        .collect();
    let episodes = Episodes::new(2, 2, obs, ds.action.clone(), ds.episode_ends.clone())
        .with_context(|| format!("{} has inconsistent episodes", store.display()))?;
    let frames = ds
        .img
        .ok_or_else(|| anyhow!("{}: no images loaded", store.display()))?;
    Ok((episodes, frames))
}

/// A PushT store path as given, or (when relative and absent) under `IPSO_DATA_DIR`.
fn resolve_pusht_store(path: &Path) -> PathBuf {
    if path.is_relative()
        && !path.exists()
        && let Some(dir) = std::env::var_os("IPSO_DATA_DIR").filter(|d| !d.is_empty())
    {
        return Path::new(&dir).join(path);
    }
    path.to_path_buf()
}

/// The successful trials of an episodes file as keypoint episodes: each step's observation and
/// the action applied from it (the observation after the last action is dropped).
pub fn successful_rollouts(file: &Path) -> Result<Episodes> {
    use ipso_dynamics::pusht::OBS_DIM;
    /// Agent target (x, y) per step.
    const ACTION_DIM: usize = 2;
    let all = ipso_dynamics::pusht::data::read_recorded_episodes(file).map_err(|e| anyhow!(e))?;
    if let Some(ep) = all.iter().find(|e| e.success.is_none()) {
        bail!(
            "{}: trial {} has no outcome (written before episodes files recorded one); \
             record the rollouts again with `ipso eval pusht --episodes FILE`",
            file.display(),
            ep.trial
        );
    }
    let (mut obs, mut actions, mut ends) = (Vec::new(), Vec::new(), Vec::new());
    for ep in all
        .iter()
        .filter(|e| e.success == Some(true) && !e.actions.is_empty())
    {
        obs.extend(ep.obs[..ep.actions.len()].iter().flatten());
        actions.extend(ep.actions.iter().flatten());
        ends.push(actions.len() / ACTION_DIM);
    }
    if ends.is_empty() {
        bail!(
            "{}: none of its {} trials succeeded, so there is no rollout to train on",
            file.display(),
            all.len()
        );
    }
    Episodes::new(OBS_DIM, ACTION_DIM, obs, actions, ends)
        .with_context(|| format!("{} has inconsistent episodes", file.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipso_dynamics::pusht::data::RecordedEpisode;

    #[test]
    #[ignore = "needs IPSO_DATA_DIR"]
    fn image_episodes_pair_the_agent_position_with_one_frame_per_step() {
        let spec = DataSpec {
            kind: "pusht_image".into(),
            path: "pusht/pusht_cchi_v7_replay.zarr".into(),
            mirror: false,
            align_to_goal: false,
            rollouts: None,
        };
        let (eps, frames) = load_image_episodes(&spec).unwrap();
        assert_eq!(
            (eps.obs_dim, eps.action_dim, eps.num_episodes()),
            (2, 2, 206)
        );
        assert_eq!(
            frames.len(),
            eps.len() * PUSHT_FRAME.iter().product::<usize>()
        );
        let keypoints = DataSpec {
            kind: "pusht_keypoints".into(),
            ..spec
        };
        assert!(load_image_episodes(&keypoints).is_err());
    }

    /// A recorded trial of `steps` actions whose values count up from `base`.
    fn episode(trial: usize, steps: usize, base: f32, success: Option<bool>) -> RecordedEpisode {
        RecordedEpisode {
            trial,
            env_seed: trial as u32,
            obs: (0..=steps).map(|t| [base + t as f32; 20]).collect(),
            actions: (0..steps).map(|t| [base + t as f32 + 0.5; 2]).collect(),
            success,
        }
    }

    fn write(name: &str, eps: &[RecordedEpisode]) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ipso-rollouts-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join(name);
        let lines: Vec<String> = eps
            .iter()
            .map(|e| serde_json::to_string(e).unwrap())
            .collect();
        std::fs::write(&file, lines.join("\n")).unwrap();
        file
    }

    #[test]
    fn only_successful_rollouts_are_kept_each_step_with_the_action_applied_from_it() {
        let file = write(
            "mixed.jsonl",
            &[
                episode(0, 3, 0.0, Some(true)),
                episode(1, 4, 100.0, Some(false)),
                episode(2, 2, 200.0, Some(true)),
            ],
        );
        let e = successful_rollouts(&file).unwrap();
        assert_eq!(e.episode_ends, vec![3, 5]);
        // Step 3 is the second success's first step: observation 200, action 200.5.
        assert_eq!((e.obs[3 * 20], e.actions[3 * 2]), (200.0, 200.5));
        // The observation after each last action is dropped: no 3.0 and no 202.0.
        assert!(!e.obs.contains(&3.0) && !e.obs.contains(&202.0));
        assert!(!e.obs.contains(&100.0));
    }

    #[test]
    fn rollouts_without_successes_and_misplaced_pusht_options_are_refused() {
        let old = write("old.jsonl", &[episode(0, 3, 0.0, None)]);
        let err = successful_rollouts(&old).unwrap_err().to_string();
        assert!(err.contains("no outcome"), "{err}");
        let failed = write("failed.jsonl", &[episode(0, 3, 0.0, Some(false))]);
        let err = successful_rollouts(&failed).unwrap_err().to_string();
        assert!(err.contains("none of its 1 trials succeeded"), "{err}");
        let maze = DataSpec {
            kind: "maze".into(),
            path: "x".into(),
            mirror: false,
            align_to_goal: false,
            rollouts: Some(old),
        };
        let err = load_episodes(&maze).unwrap_err().to_string();
        assert!(err.contains("data.rollouts is for PushT"), "{err}");
        let aligned_maze = DataSpec {
            align_to_goal: true,
            rollouts: None,
            ..maze.clone()
        };
        let err = load_episodes(&aligned_maze).unwrap_err().to_string();
        assert!(err.contains("data.align_to_goal is for PushT"), "{err}");
        let both = DataSpec {
            kind: "pusht_keypoints".into(),
            mirror: true,
            ..aligned_maze
        };
        let err = load_episodes(&both).unwrap_err().to_string();
        assert!(err.contains("cannot be combined"), "{err}");
    }
}
