//! Loading demonstrations named in a config (`[data]`), as episode buffers for training.

use anyhow::{Context, Result, bail};
use ipso_data::episodes::Episodes;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Which demonstrations to train on.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataSpec {
    /// `maze` (a store written by `ipso collect maze`) or `pusht_keypoints`.
    pub kind: String,
    /// Path of the store; relative paths start at the working directory. For PushT a
    /// relative path is also looked up under `IPSO_DATA_DIR`.
    pub path: PathBuf,
    /// PushT only: also train on every demonstration mirrored across the goal T's symmetry
    /// axis (`ipso_envs::pusht::mirror`), doubling the data; a held-out demonstration's mirror
    /// is held out too. Not written when false, so older records still match.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirror: bool,
}

/// Load the episodes of a data spec.
pub fn load_episodes(spec: &DataSpec) -> Result<Episodes> {
    if spec.mirror && spec.kind != "pusht_keypoints" {
        bail!(
            "data.mirror is for PushT (`pusht_keypoints`), not `{}`",
            spec.kind
        );
    }
    match spec.kind.as_str() {
        "maze" => ipso_data::maze_demos::load_maze_demos(&spec.path)
            .with_context(|| format!("cannot load maze demonstrations {}", spec.path.display())),
        "pusht_keypoints" => {
            let store = resolve_pusht_store(&spec.path);
            let ds = ipso_data::pusht::PushTDataset::load(&store, false)
                .with_context(|| format!("cannot load the PushT dataset {}", store.display()))?;
            let bad = || format!("{} has inconsistent episodes", store.display());
            let episodes = ds.to_keypoint_episodes().with_context(bad)?;
            if !spec.mirror {
                return Ok(episodes);
            }
            let goal = ipso_envs::pusht::PushTParams::default().goal();
            let mirrored = ds.mirrored_keypoint_episodes(&goal).with_context(bad)?;
            episodes.with_copies(mirrored).with_context(bad)
        }
        other => bail!("unknown data kind `{other}` (expected `maze` or `pusht_keypoints`)"),
    }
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
