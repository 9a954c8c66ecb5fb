//! The PushT demonstration store (`pusht_cchi_v7_replay.zarr`): loading and validating its
//! arrays into episodes, and conversion to an [`Episodes`] buffer of keypoint observations.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::episodes::{EpisodeError, Episodes};
use crate::zarr::{self, ZarrError};
use ipso_envs::pusht::Pose;
use ipso_envs::pusht::keypoints::keypoint_obs;
use ipso_envs::pusht::mirror::Mirror;
use ipso_envs::pusht::rigid::RigidMotion;
use ipso_envs::pusht::shape::SceneMap;

/// Folder name of the store inside the data directory.
pub const STORE_NAME: &str = "pusht/pusht_cchi_v7_replay.zarr";
/// Environment variable naming the data directory (the folder holding `pusht/`).
pub const DATA_DIR_VAR: &str = "IPSO_DATA_DIR";
/// Side of the stored images.
pub const IMAGE_SIZE: usize = 96;

/// Errors raised while locating or loading the PushT store.
#[derive(Debug, Error)]
pub enum PushTDataError {
    /// Neither a path nor `IPSO_DATA_DIR` was given.
    #[error(
        "no PushT dataset given: pass a path to pusht_cchi_v7_replay.zarr or set IPSO_DATA_DIR to the folder holding pusht/"
    )]
    NoPath,
    /// A Zarr array could not be read.
    #[error(transparent)]
    Zarr(#[from] ZarrError),
    /// An array's shape is not what the store should hold.
    #[error("PushT store {store}: array {array} has shape {found:?}, expected {expected}")]
    Shape {
        /// Store path.
        store: PathBuf,
        /// Array name.
        array: &'static str,
        /// Shape found.
        found: Vec<usize>,
        /// Shape wanted, in words.
        expected: String,
    },
    /// An array holds NaN or infinity.
    #[error("PushT store {store}: {array} holds {value} at step {step} (episode {episode})")]
    NotFinite {
        /// Store path.
        store: PathBuf,
        /// Array name.
        array: &'static str,
        /// The value found.
        value: f32,
        /// Step index (row of the array).
        step: usize,
        /// Episode holding that step.
        episode: usize,
    },
    /// `meta/episode_ends` is not increasing or does not end at the step count.
    #[error("PushT store {store}: bad meta/episode_ends: {reason}")]
    EpisodeEnds {
        /// Store path.
        store: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An episode index past the end.
    #[error("episode {index} out of range: the dataset has {count} episodes")]
    NoEpisode {
        /// Index asked for.
        index: usize,
        /// Episodes held.
        count: usize,
    },
    /// The episode buffer rejected the data.
    #[error(transparent)]
    Episodes(#[from] EpisodeError),
}

/// The PushT demonstrations, step-major (N steps over all episodes).
#[derive(Debug, Clone)]
pub struct PushTDataset {
    /// Where it was read from.
    pub store: PathBuf,
    /// (N, 5): agent x, y, block x, y, angle.
    pub state: Vec<f32>,
    /// (N, 9, 2): world keypoints.
    pub keypoint: Vec<f32>,
    /// (N, 2): target agent positions.
    pub action: Vec<f32>,
    /// (N, 96, 96, 3) RGB bytes, when loaded with images.
    pub img: Option<Vec<u8>>,
    /// Exclusive end step of each episode.
    pub episode_ends: Vec<usize>,
}

/// The store path: `explicit` when given, else `$IPSO_DATA_DIR/pusht/pusht_cchi_v7_replay.zarr`.
pub fn store_path(explicit: Option<&Path>) -> Result<PathBuf, PushTDataError> {
    if let Some(p) = explicit {
        return Ok(p.to_path_buf());
    }
    match std::env::var_os(DATA_DIR_VAR) {
        Some(d) if !d.is_empty() => Ok(Path::new(&d).join(STORE_NAME)),
        _ => Err(PushTDataError::NoPath),
    }
}

/// Check that `shape` is `[n, rest…]`.
fn check_shape(
    store: &Path,
    array: &'static str,
    shape: &[usize],
    rest: &[usize],
) -> Result<usize, PushTDataError> {
    let ok = shape.len() == rest.len() + 1 && &shape[1..] == rest;
    if !ok {
        return Err(PushTDataError::Shape {
            store: store.to_path_buf(),
            array,
            found: shape.to_vec(),
            expected: format!("(N, {rest:?})"),
        });
    }
    Ok(shape[0])
}

impl PushTDataset {
    /// Load state, keypoints, actions and episode ends (and the images when `with_images`).
    pub fn load(store: &Path, with_images: bool) -> Result<Self, PushTDataError> {
        let state = zarr::read_f32(store, "data/state")?;
        let n = check_shape(store, "data/state", &state.shape, &[5])?;
        let action = zarr::read_f32(store, "data/action")?;
        let na = check_shape(store, "data/action", &action.shape, &[2])?;
        let keypoint = zarr::read_f32(store, "data/keypoint")?;
        let nk = check_shape(store, "data/keypoint", &keypoint.shape, &[9, 2])?;
        let ends = zarr::read_i64(store, "meta/episode_ends")?;
        let bad = |reason: String| PushTDataError::EpisodeEnds {
            store: store.to_path_buf(),
            reason,
        };
        if na != n || nk != n {
            return Err(bad(format!(
                "arrays disagree on the step count: state {n}, action {na}, keypoint {nk}"
            )));
        }
        let mut episode_ends = Vec::with_capacity(ends.data.len());
        let mut prev = 0usize;
        for (i, &e) in ends.data.iter().enumerate() {
            let e = usize::try_from(e).map_err(|_| bad(format!("episode {i} ends at {e}")))?;
            if e <= prev {
                return Err(bad(format!("episode {i} ends at {e}, not after {prev}")));
            }
            prev = e;
            episode_ends.push(e);
        }
        if episode_ends.last() != Some(&n) {
            return Err(bad(format!(
                "the last episode ends at {:?}, but the arrays hold {n} steps",
                episode_ends.last()
            )));
        }
        for (array, data) in [
            ("data/state", &state.data),
            ("data/action", &action.data),
            ("data/keypoint", &keypoint.data),
        ] {
            if let Some(k) = data.iter().position(|v| !v.is_finite()) {
                // Each array holds n rows (checked above), so n > 0 here.
                let step = k / (data.len() / n);
                return Err(PushTDataError::NotFinite {
                    store: store.to_path_buf(),
                    array,
                    value: data[k],
                    step,
                    episode: episode_ends.partition_point(|&e| e <= step),
                });
            }
        }
        let img = if with_images {
            Some(Self::load_images(store, n)?)
        } else {
            None
        };
        Ok(Self {
            store: store.to_path_buf(),
            state: state.data,
            keypoint: keypoint.data,
            action: action.data,
            img,
            episode_ends,
        })
    }

    /// Read `data/img` (stored as f32 in 0..255) in slices, as bytes.
    fn load_images(store: &Path, n: usize) -> Result<Vec<u8>, PushTDataError> {
        let per = IMAGE_SIZE * IMAGE_SIZE * 3;
        let mut out = Vec::with_capacity(n * per);
        let step = 1024;
        let mut start = 0;
        while start < n {
            let end = (start + step).min(n);
            let a = zarr::read_f32_rows(store, "data/img", start..end)?;
            check_shape(store, "data/img", &a.shape, &[IMAGE_SIZE, IMAGE_SIZE, 3])?;
            out.extend(a.data.iter().map(|&v| v.round().clamp(0.0, 255.0) as u8));
            start = end;
        }
        Ok(out)
    }

    /// Number of steps over all episodes.
    pub fn len(&self) -> usize {
        self.episode_ends.last().copied().unwrap_or(0)
    }

    /// True when there is no step.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of episodes.
    pub fn num_episodes(&self) -> usize {
        self.episode_ends.len()
    }

    /// Step range of episode `i`.
    pub fn episode_range(&self, i: usize) -> Result<std::ops::Range<usize>, PushTDataError> {
        if i >= self.episode_ends.len() {
            return Err(PushTDataError::NoEpisode {
                index: i,
                count: self.episode_ends.len(),
            });
        }
        let start = if i == 0 { 0 } else { self.episode_ends[i - 1] };
        Ok(start..self.episode_ends[i])
    }

    /// Episode `i`'s states as f64 rows.
    pub fn episode_states(&self, i: usize) -> Result<Vec<[f64; 5]>, PushTDataError> {
        Ok(self.episode_range(i)?.map(|t| self.state_row(t)).collect())
    }

    /// Episode `i`'s actions as f64 rows.
    pub fn episode_actions(&self, i: usize) -> Result<Vec<[f64; 2]>, PushTDataError> {
        let r = self.episode_range(i)?;
        Ok(
            r.map(|t| std::array::from_fn(|k| self.action[t * 2 + k] as f64))
                .collect(),
        )
    }

    /// The keypoint observation of step `t`: 9 keypoints flattened + agent (x, y).
    pub fn keypoint_obs(&self, t: usize) -> [f32; 20] {
        let mut o = [0f32; 20];
        o[..18].copy_from_slice(&self.keypoint[t * 18..t * 18 + 18]);
        o[18] = self.state[t * 5];
        o[19] = self.state[t * 5 + 1];
        o
    }

    /// The keypoint episodes mirrored across the goal T's symmetry axis
    /// ([`ipso_envs::pusht::mirror`]): every step's agent, block pose and action reflected,
    /// the keypoints recomputed from the reflected pose (reflected keypoints alone would come
    /// in the mirrored T's order). Episode i mirrors episode i.
    pub fn mirrored_keypoint_episodes(&self, goal: &Pose) -> Result<Episodes, PushTDataError> {
        let m = Mirror::about_goal(goal);
        self.mapped_keypoint_episodes(|_| m)
    }

    /// Every episode moved rigidly ([`ipso_envs::pusht::rigid`]) so that its last recorded
    /// block pose lies exactly on `goal`: the same pushes, finished at full coverage (no
    /// demonstration reaches the success coverage as recorded). Episode i moves episode i.
    pub fn goal_aligned_keypoint_episodes(&self, goal: &Pose) -> Result<Episodes, PushTDataError> {
        let motions = self.goal_alignments(goal)?;
        self.mapped_keypoint_episodes(|e| motions[e])
    }

    /// For each episode, the rigid motion that lays its last recorded block pose on `goal`.
    pub fn goal_alignments(&self, goal: &Pose) -> Result<Vec<RigidMotion>, PushTDataError> {
        (0..self.num_episodes())
            .map(|e| {
                let last = self.episode_range(e)?.end - 1;
                let [_, _, bx, by, angle] = self.state_row(last);
                Ok(RigidMotion::carrying(&Pose::new(bx, by, angle), goal))
            })
            .collect()
    }

    /// Step `t`'s state as f64: agent (x, y), block (x, y), angle.
    fn state_row(&self, t: usize) -> [f64; 5] {
        std::array::from_fn(|k| self.state[t * 5 + k] as f64)
    }

    /// Keypoint episodes of the scene mapped step by step, episode e by `map_of(e)`: its
    /// agent and actions as points, its block as a pose (whose keypoints are recomputed).
    fn mapped_keypoint_episodes<M: SceneMap>(
        &self,
        map_of: impl Fn(usize) -> M,
    ) -> Result<Episodes, PushTDataError> {
        let mut obs = Vec::with_capacity(self.len() * 20);
        let mut actions = Vec::with_capacity(self.len() * 2);
        for e in 0..self.num_episodes() {
            let map = map_of(e);
            for t in self.episode_range(e)? {
                let [ax, ay, bx, by, angle] = self.state_row(t);
                let o = keypoint_obs(&map.pose(&Pose::new(bx, by, angle)), map.point([ax, ay]));
                obs.extend(o.iter().map(|&v| v as f32));
                let a = &self.action[t * 2..t * 2 + 2];
                let [x, y] = map.point([a[0] as f64, a[1] as f64]);
                actions.extend([x as f32, y as f32]);
            }
        }
        Ok(Episodes::new(
            20,
            2,
            obs,
            actions,
            self.episode_ends.clone(),
        )?)
    }

    /// An episode buffer with keypoint observations (20) and actions (2), for training.
    pub fn to_keypoint_episodes(&self) -> Result<Episodes, PushTDataError> {
        let n = self.len();
        let mut obs = Vec::with_capacity(n * 20);
        for t in 0..n {
            obs.extend_from_slice(&self.keypoint_obs(t));
        }
        Ok(Episodes::new(
            20,
            2,
            obs,
            self.action.clone(),
            self.episode_ends.clone(),
        )?)
    }
}
