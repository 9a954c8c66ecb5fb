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
}

/// Load the episodes of a data spec.
pub fn load_episodes(spec: &DataSpec) -> Result<Episodes> {
    match spec.kind.as_str() {
        "maze" => ipso_data::maze_demos::load_maze_demos(&spec.path)
            .with_context(|| format!("cannot load maze demonstrations {}", spec.path.display())),
        "pusht_keypoints" => {
            let store = resolve_pusht_store(&spec.path);
            let ds = ipso_data::pusht::PushTDataset::load(&store, false)
                .with_context(|| format!("cannot load the PushT dataset {}", store.display()))?;
            ds.to_keypoint_episodes()
                .with_context(|| format!("{} has inconsistent episodes", store.display()))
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
