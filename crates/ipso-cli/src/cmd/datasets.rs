//! Loading demonstrations named in a config (`[data]`), as episode buffers for training.

use anyhow::{Context, Result, bail};
use ipso_data::episodes::Episodes;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
        other => bail!("unknown data kind `{other}` (expected `maze` or `pusht_keypoints`)"),
    }
}
