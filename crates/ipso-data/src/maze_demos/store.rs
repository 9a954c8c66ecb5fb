//! Maze demonstrations on disk, as a Zarr v2 store read by the same loader as the PushT data:
//! `data/state` (N, 2) position, `data/goal` (N, 2), `data/action` (N, 2) displacement,
//! `meta/episode_ends` (E,) i64; the generator's settings and seed in the root `.zattrs`.

use std::path::Path;

use crate::episodes::Episodes;
use crate::zarr::{read_f32, read_i64, write_f32, write_i64};

use super::{ACTION_DIM, DemoError, MazeDemoParams, OBS_DIM};

/// Key of the generator record inside the root `.zattrs`.
const INFO_KEY: &str = "ipso_maze_demos";

/// How a stored dataset was made (kept next to the arrays).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MazeDemoInfo {
    /// Layout name or file given to the generator.
    pub layout_name: String,
    /// The layout itself, in `#` / `O` notation.
    pub layout: String,
    /// Generator seed.
    pub seed: u64,
    /// Number of episodes.
    pub episodes: usize,
    /// Number of steps.
    pub steps: usize,
    /// Generator settings.
    pub params: MazeDemoParams,
}

/// Write an episode buffer (obs = [row, col, goal_row, goal_col], action = [d_row, d_col]).
pub fn save_maze_demos(store: &Path, eps: &Episodes) -> Result<(), DemoError> {
    eps.validate()?;
    if eps.obs_dim != OBS_DIM || eps.action_dim != ACTION_DIM {
        return Err(DemoError::BadStore {
            store: store.display().to_string(),
            reason: format!(
                "maze episodes need obs width {OBS_DIM} and action width {ACTION_DIM}, got {} and {}",
                eps.obs_dim, eps.action_dim
            ),
        });
    }
    let n = eps.len();
    let mut state = Vec::with_capacity(2 * n);
    let mut goal = Vec::with_capacity(2 * n);
    for o in eps.obs.chunks_exact(OBS_DIM) {
        state.extend_from_slice(&o[..2]);
        goal.extend_from_slice(&o[2..]);
    }
    write_f32(store, "data/state", &state, &[n, 2])?;
    write_f32(store, "data/goal", &goal, &[n, 2])?;
    write_f32(store, "data/action", &eps.actions, &[n, ACTION_DIM])?;
    let ends: Vec<i64> = eps.episode_ends.iter().map(|&e| e as i64).collect();
    write_i64(store, "meta/episode_ends", &ends, &[ends.len()])?;
    Ok(())
}

/// Read a maze store back into an episode buffer, checking shapes and episode ends.
pub fn load_maze_demos(store: &Path) -> Result<Episodes, DemoError> {
    let bad = |reason: String| DemoError::BadStore {
        store: store.display().to_string(),
        reason,
    };
    let state = read_f32(store, "data/state")?;
    let goal = read_f32(store, "data/goal")?;
    let action = read_f32(store, "data/action")?;
    let ends = read_i64(store, "meta/episode_ends")?;
    let n = state.shape.first().copied().unwrap_or(0);
    for (name, a) in [
        ("data/state", &state),
        ("data/goal", &goal),
        ("data/action", &action),
    ] {
        if a.shape != [n, 2] {
            return Err(bad(format!(
                "{name} has shape {:?}, expected [{n}, 2]",
                a.shape
            )));
        }
    }
    if ends.shape.len() != 1 {
        return Err(bad(format!(
            "meta/episode_ends has shape {:?}, expected one axis",
            ends.shape
        )));
    }
    let mut episode_ends = Vec::with_capacity(ends.data.len());
    for &e in &ends.data {
        let e = usize::try_from(e).map_err(|_| bad(format!("negative episode end {e}")))?;
        episode_ends.push(e);
    }
    if episode_ends.last() != Some(&n) {
        return Err(bad(format!(
            "last episode end {:?} is not the step count {n}",
            episode_ends.last()
        )));
    }
    let mut obs = Vec::with_capacity(n * OBS_DIM);
    for (s, g) in state.data.chunks_exact(2).zip(goal.data.chunks_exact(2)) {
        obs.extend_from_slice(s);
        obs.extend_from_slice(g);
    }
    Ok(Episodes::new(
        OBS_DIM,
        ACTION_DIM,
        obs,
        action.data,
        episode_ends,
    )?)
}

/// Record the generator settings in the store's root `.zattrs` (other keys are kept).
pub fn write_demo_info(store: &Path, info: &MazeDemoInfo) -> Result<(), DemoError> {
    let path = store.join(".zattrs");
    let err = |reason: String| DemoError::Info {
        path: path.display().to_string(),
        reason,
    };
    let mut attrs = match std::fs::read_to_string(&path) {
        Ok(text) => {
            serde_json::from_str::<serde_json::Value>(&text).map_err(|e| err(e.to_string()))?
        }
        Err(_) => serde_json::json!({}),
    };
    let obj = attrs
        .as_object_mut()
        .ok_or_else(|| err("root attributes are not a JSON object".into()))?;
    obj.insert(
        INFO_KEY.into(),
        serde_json::to_value(info).map_err(|e| err(e.to_string()))?,
    );
    let text = serde_json::to_string_pretty(&attrs).map_err(|e| err(e.to_string()))?;
    crate::atomic::write(&path, text).map_err(|e| err(e.to_string()))
}

/// The generator settings of a store, or `None` when it has no record.
pub fn read_demo_info(store: &Path) -> Result<Option<MazeDemoInfo>, DemoError> {
    let path = store.join(".zattrs");
    let err = |reason: String| DemoError::Info {
        path: path.display().to_string(),
        reason,
    };
    let Ok(text) = std::fs::read_to_string(&path) else {
        return Ok(None);
    };
    let attrs: serde_json::Value = serde_json::from_str(&text).map_err(|e| err(e.to_string()))?;
    match attrs.get(INFO_KEY) {
        None => Ok(None),
        Some(v) => serde_json::from_value(v.clone())
            .map(Some)
            .map_err(|e| err(e.to_string())),
    }
}
