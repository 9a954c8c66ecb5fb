//! Windowed sampling of episodes for diffusion-policy training: windows of `horizon` steps
//! starting `obs_steps - 1` steps in the past, with the episode's edge frames repeated where a
//! window runs past either end (pad before = obs_steps - 1; pad after = action_steps - 1 in the
//! reference, or up to horizon - obs_steps, so that episodes shorter than the horizon still
//! count while every window's current observation stays inside its episode).

use crate::episodes::{EpisodeError, Episodes};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

/// How windows are cut.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WindowSpec {
    /// Window length H (the prediction horizon).
    pub horizon: usize,
    /// Observation steps To at the start of the window.
    pub obs_steps: usize,
    /// Steps a window may run past the episode's end (the reference: Ta - 1, the executed
    /// action steps less one; at most `horizon - obs_steps`). An episode gives windows only if
    /// it is at least `horizon - pad_after - obs_steps + 1` steps long.
    pub pad_after: usize,
}

impl WindowSpec {
    /// The reference windows: padding after the end of `action_steps - 1`.
    pub fn reference(horizon: usize, obs_steps: usize, action_steps: usize) -> Self {
        Self {
            horizon,
            obs_steps,
            pad_after: action_steps.max(1) - 1,
        }
    }

    /// Check the spec: 0 < obs_steps <= horizon and pad_after <= horizon - obs_steps; the
    /// message names the setting.
    pub fn validate(&self) -> Result<(), String> {
        if self.horizon == 0 || self.obs_steps == 0 || self.obs_steps > self.horizon {
            return Err(format!(
                "obs_steps {} must be in 1..=horizon ({})",
                self.obs_steps, self.horizon
            ));
        }
        if self.pad_after + self.obs_steps > self.horizon {
            return Err(format!(
                "pad_after {} must be at most horizon - obs_steps ({})",
                self.pad_after,
                self.horizon - self.obs_steps
            ));
        }
        Ok(())
    }
}

/// All windows of a set of episodes.
#[derive(Debug, Clone)]
pub struct WindowDataset<'a> {
    episodes: &'a Episodes,
    spec: WindowSpec,
    /// (episode, first step of the window relative to the episode start; may be negative).
    index: Vec<(usize, i64)>,
}

/// Split episode ids into (train, validation), holding out `val_fraction` of them (at least
/// one when the fraction is positive and there are two or more episodes), chosen with `seed`.
pub fn split_episodes(n: usize, val_fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut ids: Vec<usize> = (0..n).collect();
    ids.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut n_val = (n as f64 * val_fraction).round() as usize;
    if val_fraction > 0.0 && n >= 2 {
        n_val = n_val.max(1);
    }
    let n_val = n_val.min(n.saturating_sub(1));
    let mut val = ids[..n_val].to_vec();
    let mut train = ids[n_val..].to_vec();
    val.sort_unstable();
    train.sort_unstable();
    (train, val)
}

/// Split the episodes of `episodes` into (train, validation) by the recorded episode each comes
/// from: the recorded episodes are split as [`split_episodes`] splits them, an augmented copy
/// ([`Episodes::with_copies`]) goes wherever its origin goes, and validation keeps only
/// recorded episodes, so its loss compares across runs with and without copies. Without
/// copies this is [`split_episodes`] itself.
pub fn split_by_origin(
    episodes: &Episodes,
    val_fraction: f64,
    seed: u64,
) -> (Vec<usize>, Vec<usize>) {
    let n = episodes.num_episodes();
    let recorded: Vec<usize> = (0..n).filter(|&i| episodes.is_recorded(i)).collect();
    let (_, val) = split_episodes(recorded.len(), val_fraction, seed);
    let val: Vec<usize> = val.iter().map(|&k| recorded[k]).collect();
    let train = (0..n)
        .filter(|&i| val.binary_search(&episodes.origin[i]).is_err())
        .collect();
    (train, val)
}

impl<'a> WindowDataset<'a> {
    /// Index the windows of the episodes `ids`.
    pub fn new(
        episodes: &'a Episodes,
        ids: &[usize],
        spec: WindowSpec,
    ) -> Result<Self, EpisodeError> {
        spec.validate()
            .map_err(|e| EpisodeError::Inconsistent(format!("window spec {spec:?}: {e}")))?;
        let pad_before = spec.obs_steps as i64 - 1;
        let pad_after = spec.pad_after as i64;
        let mut index = Vec::new();
        for &e in ids {
            if e >= episodes.num_episodes() {
                return Err(EpisodeError::Inconsistent(format!(
                    "episode {e} out of range ({} episodes)",
                    episodes.num_episodes()
                )));
            }
            let len = episodes.episode_range(e).len() as i64;
            let last_start = len - spec.horizon as i64 + pad_after;
            for s in -pad_before..=last_start {
                index.push((e, s));
            }
        }
        if index.is_empty() {
            return Err(EpisodeError::Empty);
        }
        Ok(Self {
            episodes,
            spec,
            index,
        })
    }

    /// Number of windows.
    pub fn len(&self) -> usize {
        self.index.len()
    }

    /// Always false: construction fails on an empty set.
    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// The window spec.
    pub fn spec(&self) -> WindowSpec {
        self.spec
    }

    /// Global step indices (into the episode buffer) of window `i`'s first To steps, edge
    /// frames repeated as [`Self::push_window`] repeats them (e.g. to look up images).
    pub fn obs_indices(&self, i: usize) -> Vec<usize> {
        let (e, start) = self.index[i];
        let range = self.episodes.episode_range(e);
        let last = range.len() as i64 - 1;
        (0..self.spec.obs_steps)
            .map(|k| range.start + (start + k as i64).clamp(0, last) as usize)
            .collect()
    }

    /// Append window `i`: observations of its first To steps (To · obs_dim values) to `obs`
    /// and its H actions (H · action_dim values) to `actions`.
    pub fn push_window(&self, i: usize, obs: &mut Vec<f32>, actions: &mut Vec<f32>) {
        let (e, start) = self.index[i];
        let range = self.episodes.episode_range(e);
        let (od, ad) = (self.episodes.obs_dim, self.episodes.action_dim);
        let last = range.len() as i64 - 1;
        let step = |k: usize| range.start + (start + k as i64).clamp(0, last) as usize;
        for k in 0..self.spec.obs_steps {
            let g = step(k);
            obs.extend_from_slice(&self.episodes.obs[g * od..(g + 1) * od]);
        }
        for k in 0..self.spec.horizon {
            let g = step(k);
            actions.extend_from_slice(&self.episodes.actions[g * ad..(g + 1) * ad]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn two_episodes() -> Episodes {
        // Episode 0: steps 0..3, episode 1: steps 3..8; obs = step index, action = 10 × index.
        let obs: Vec<f32> = (0..8).map(|i| i as f32).collect();
        let actions: Vec<f32> = (0..8).map(|i| 10.0 * i as f32).collect();
        Episodes::new(1, 1, obs, actions, vec![3, 8]).unwrap()
    }

    #[test]
    fn windows_pad_with_edge_frames() {
        let eps = two_episodes();
        let spec = WindowSpec::reference(4, 2, 2);
        let ds = WindowDataset::new(&eps, &[0, 1], spec).unwrap();
        // Episode of length L gives L - H + (Ta - 1) + (To - 1) + 1 windows: 3-4+1+1+1 = 2, 5-4+3 = 4.
        assert_eq!(ds.len(), 6);
        let (mut o, mut a) = (vec![], vec![]);
        ds.push_window(0, &mut o, &mut a);
        assert_eq!(o, vec![0.0, 0.0]);
        assert_eq!(a, vec![0.0, 0.0, 10.0, 20.0]);
        assert_eq!(ds.obs_indices(0), vec![0, 0]);
        assert_eq!(ds.obs_indices(5), vec![5, 6]);
        let (mut o, mut a) = (vec![], vec![]);
        ds.push_window(5, &mut o, &mut a);
        // Last window of episode 1 starts at its step 2 (global 5): 5 6 7 7.
        assert_eq!(o, vec![5.0, 6.0]);
        assert_eq!(a, vec![50.0, 60.0, 70.0, 70.0]);
    }

    #[test]
    fn a_longer_padding_keeps_episodes_shorter_than_the_horizon() {
        let eps = two_episodes();
        // H = 6 is longer than episode 0 (3 steps) and episode 1 (5 steps): the reference
        // padding (Ta - 1 = 1) leaves episode 0 out (L - H + (Ta - 1) + (To - 1) + 1 =
        // 3 - 6 + 1 + 1 + 1 = 0 windows) and gives episode 1 5 - 6 + 3 = 2.
        let reference = WindowDataset::new(&eps, &[0, 1], WindowSpec::reference(6, 2, 2)).unwrap();
        assert_eq!(reference.len(), 2);
        // Padding up to H - To = 4: every start from -1 to L - 2 (the current observation is
        // the episode's last), so 3 + 5 windows.
        let long = WindowSpec {
            horizon: 6,
            obs_steps: 2,
            pad_after: 4,
        };
        let ds = WindowDataset::new(&eps, &[0, 1], long).unwrap();
        assert_eq!(ds.len(), 8);
        // The last window of episode 0 starts at its step 1: its final frame repeated after.
        let (mut o, mut a) = (vec![], vec![]);
        ds.push_window(2, &mut o, &mut a);
        assert_eq!(o, vec![1.0, 2.0]);
        assert_eq!(a, vec![10.0, 20.0, 20.0, 20.0, 20.0, 20.0]);
        let too_long = WindowSpec {
            pad_after: 5,
            ..long
        };
        assert!(WindowDataset::new(&eps, &[0], too_long).is_err());
    }

    #[test]
    fn copies_follow_their_origin_in_the_split() {
        // 50 one-step episodes and a copy of each (episode 50 + i copies episode i).
        let plain =
            |v: f32| Episodes::new(1, 1, vec![v; 50], vec![v; 50], (1..=50).collect()).unwrap();
        let e = plain(0.0).with_copies(plain(1.0)).unwrap();
        assert_eq!(e.num_episodes(), 100);
        assert_eq!((e.origin[3], e.origin[53]), (3, 3));
        assert!(e.is_recorded(3) && !e.is_recorded(53));
        let (train, val) = split_by_origin(&e, 0.1, 7);
        // Validation: the recorded episodes split_episodes holds out, and no copy.
        assert_eq!(val, split_episodes(50, 0.1, 7).1);
        assert_eq!(val.len(), 5);
        for &v in &val {
            assert!(
                !train.contains(&v) && !train.contains(&(v + 50)),
                "{v} leaks"
            );
        }
        assert_eq!(train.len(), 90);
        // Without copies it is split_episodes.
        let (t, v) = split_by_origin(&plain(0.0), 0.1, 7);
        assert_eq!((t, v), split_episodes(50, 0.1, 7));
        // Copies must match the buffer's episodes.
        let short = Episodes::new(1, 1, vec![0.0; 2], vec![0.0; 2], vec![1, 2]).unwrap();
        assert!(plain(0.0).with_copies(short).is_err());
    }

    #[test]
    fn training_only_episodes_always_train_and_leave_validation_alone() {
        let plain = |v: f32, n: usize| {
            Episodes::new(1, 1, vec![v; n], vec![v; n], (1..=n).collect()).unwrap()
        };
        let e = plain(0.0, 50).with_training_only(plain(2.0, 30)).unwrap();
        assert_eq!((e.num_episodes(), e.training_only), (80, 30));
        assert!(e.is_recorded(49) && !e.is_recorded(50) && !e.is_recorded(79));
        assert_eq!(e.obs[50], 2.0);
        let (train, val) = split_by_origin(&e, 0.1, 7);
        // The same validation episodes as without the additions, all of which train.
        assert_eq!(val, split_episodes(50, 0.1, 7).1);
        assert_eq!(train.len(), 45 + 30);
        assert!((50..80).all(|i| train.contains(&i)));
        // Copies come first; widths must match; a buffer of additions only is refused.
        assert!(e.clone().with_copies(plain(1.0, 80)).is_err());
        let wide = Episodes::new(2, 1, vec![0.0; 2], vec![0.0], vec![1]).unwrap();
        assert!(plain(0.0, 5).with_training_only(wide).is_err());
        let mut all_extra = plain(0.0, 3);
        all_extra.training_only = 3;
        assert!(all_extra.validate().is_err());
    }

    #[test]
    fn split_is_seeded_and_disjoint() {
        let (t1, v1) = split_episodes(50, 0.02, 7);
        let (t2, v2) = split_episodes(50, 0.02, 7);
        assert_eq!((t1.clone(), v1.clone()), (t2, v2));
        assert_eq!(v1.len(), 1);
        assert_eq!(t1.len(), 49);
        assert!(v1.iter().all(|v| !t1.contains(v)));
    }

    #[test]
    fn rejects_bad_spec_and_ids() {
        let eps = two_episodes();
        let bad = WindowSpec::reference(2, 3, 1);
        assert!(WindowDataset::new(&eps, &[0], bad).is_err());
        let ok = WindowSpec::reference(2, 1, 1);
        assert!(WindowDataset::new(&eps, &[5], ok).is_err());
    }
}
