//! The PushT store loader on small synthetic stores (shapes, errors), and — with
//! IPSO_DATA_DIR — the real demonstrations and their replay in the rapier port.

use std::path::{Path, PathBuf};

use ipso_data::episodes::Episodes;
use ipso_data::pusht::{PushTDataError, PushTDataset};
use ipso_data::zarr::{write_f32, write_i64};
use ipso_envs::pusht::replay::{ReplayStats, replay, summarize};
use ipso_envs::pusht::shape::SceneMap;
use ipso_envs::pusht::{PushT, PushTParams};

/// A fresh folder for one test.
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-pusht-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d.join("s.zarr")
}

/// Write a consistent store of `n` steps cut at `ends`.
fn write_store(store: &Path, n: usize, ends: &[i64]) {
    let state: Vec<f32> = (0..n * 5).map(|i| i as f32).collect();
    let action: Vec<f32> = (0..n * 2).map(|i| 1000.0 + i as f32).collect();
    let kp: Vec<f32> = (0..n * 18).map(|i| -(i as f32)).collect();
    write_f32(store, "data/state", &state, &[n, 5]).unwrap();
    write_f32(store, "data/action", &action, &[n, 2]).unwrap();
    write_f32(store, "data/keypoint", &kp, &[n, 9, 2]).unwrap();
    write_i64(store, "meta/episode_ends", ends, &[ends.len()]).unwrap();
}

#[test]
fn loads_a_synthetic_store_into_episodes() {
    let store = scratch("ok");
    write_store(&store, 7, &[3, 7]);
    let ds = PushTDataset::load(&store, false).unwrap();
    assert_eq!(ds.num_episodes(), 2);
    assert_eq!(ds.episode_range(1).unwrap(), 3..7);
    assert_eq!(
        ds.episode_states(1).unwrap()[0],
        [15.0, 16.0, 17.0, 18.0, 19.0]
    );
    assert_eq!(ds.episode_actions(0).unwrap()[2], [1004.0, 1005.0]);
    // Keypoint observation of step 1: its 18 keypoint values, then agent x, y.
    let o = ds.keypoint_obs(1);
    assert_eq!(o[0], -18.0);
    assert_eq!(o[17], -35.0);
    assert_eq!((o[18], o[19]), (5.0, 6.0));
    let eps = ds.to_keypoint_episodes().unwrap();
    assert_eq!((eps.obs_dim, eps.action_dim, eps.len()), (20, 2, 7));
    assert!(matches!(
        ds.episode_range(2),
        Err(PushTDataError::NoEpisode { .. })
    ));
}

#[test]
fn malformed_stores_give_clear_errors() {
    let store = scratch("missing");
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(err.to_string().contains("does not exist"), "{err}");

    let store = scratch("shape");
    write_store(&store, 4, &[4]);
    write_f32(&store, "data/state", &[0.0; 12], &[4, 3]).unwrap();
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(
        matches!(
            err,
            PushTDataError::Shape {
                array: "data/state",
                ..
            }
        ),
        "{err}"
    );

    let store = scratch("ends");
    write_store(&store, 5, &[2, 4]);
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(matches!(err, PushTDataError::EpisodeEnds { .. }), "{err}");

    let store = scratch("order");
    write_store(&store, 5, &[3, 3, 5]);
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(matches!(err, PushTDataError::EpisodeEnds { .. }), "{err}");

    // A NaN in the middle of the second episode (step 4, agent y) is named with its place.
    let store = scratch("nan");
    write_store(&store, 7, &[3, 7]);
    let mut state: Vec<f32> = (0..35).map(|i| i as f32).collect();
    state[4 * 5 + 1] = f32::NAN;
    write_f32(&store, "data/state", &state, &[7, 5]).unwrap();
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(
        matches!(
            err,
            PushTDataError::NotFinite {
                array: "data/state",
                step: 4,
                episode: 1,
                ..
            }
        ),
        "{err}"
    );

    let store = scratch("noaction");
    write_store(&store, 3, &[3]);
    std::fs::remove_dir_all(store.join("data/action")).unwrap();
    let err = PushTDataset::load(&store, false).unwrap_err();
    assert!(err.to_string().contains("data/action"), "{err}");
}

/// The real store, when IPSO_DATA_DIR is set.
fn real_store() -> PathBuf {
    ipso_data::pusht::store_path(None).expect("set IPSO_DATA_DIR")
}

#[test]
#[ignore = "needs the PushT dataset: set IPSO_DATA_DIR"]
fn real_store_has_206_demonstrations_with_images() {
    let ds = PushTDataset::load(&real_store(), true).unwrap();
    assert_eq!(ds.num_episodes(), 206);
    assert_eq!(ds.len(), 25650);
    let img = ds.img.as_ref().unwrap();
    assert_eq!(img.len(), 25650 * 96 * 96 * 3);
    // The frames show a white canvas: most bytes are 255.
    let white = img[..96 * 96 * 3].iter().filter(|&&v| v == 255).count();
    assert!(white > 96 * 96 * 3 / 2, "{white}");
}

#[test]
#[ignore = "needs the PushT dataset: set IPSO_DATA_DIR"]
fn replay_of_a_subset_meets_the_acceptance_bounds() {
    let ds = PushTDataset::load(&real_store(), false).unwrap();
    let mut env = PushT::new(PushTParams::default());
    let stats: Vec<_> = (0..ds.num_episodes())
        .step_by(5)
        .map(|i| {
            let s = ds.episode_states(i).unwrap();
            let a = ds.episode_actions(i).unwrap();
            replay(&mut env, &s, &a, |_| {}).unwrap()
        })
        .collect();
    assert_replays_within_bounds(&stats, "recorded");
}

/// The states (agent, block pose) behind keypoint observations `steps` of `eps`.
fn episode_states(eps: &Episodes, steps: std::ops::Range<usize>) -> Vec<[f64; 5]> {
    use ipso_envs::pusht::keypoints::pose_from_obs;
    steps
        .map(|t| {
            let o: Vec<f64> = eps.obs[t * 20..t * 20 + 20]
                .iter()
                .map(|&v| v as f64)
                .collect();
            let (pose, agent) = pose_from_obs(&o);
            [agent[0], agent[1], pose.x, pose.y, pose.angle]
        })
        .collect()
}

/// Demonstrations, recorded or transformed, replay in the port within the acceptance bounds
/// (median 1 px, p90 2 px of largest block error per episode, final coverage within 0.05).
fn assert_replays_within_bounds(stats: &[ReplayStats], what: &str) {
    let (median, p90, cov_ok) = summarize(stats, 0.05);
    println!(
        "{} {what} episodes: median {median:.3} px, p90 {p90:.3} px, coverage ok {cov_ok:.3}",
        stats.len()
    );
    assert!(median <= 1.0, "median {median}");
    assert!(p90 <= 2.0, "p90 {p90}");
    assert!(cov_ok >= 0.95, "coverage agreement {cov_ok}");
}

/// Every fifth episode of `eps` (a transformed copy of the demonstrations of `ds`) replayed in
/// the port from its first state with its own actions.
fn replay_every_fifth(ds: &PushTDataset, eps: &Episodes) -> Vec<ReplayStats> {
    let mut env = PushT::new(PushTParams::default());
    (0..ds.num_episodes())
        .step_by(5)
        .map(|i| {
            let r = ds.episode_range(i).unwrap();
            let states = episode_states(eps, r.clone());
            let actions: Vec<[f64; 2]> = r
                .map(|t| [eps.actions[t * 2] as f64, eps.actions[t * 2 + 1] as f64])
                .collect();
            replay(&mut env, &states, &actions, |_| {}).unwrap()
        })
        .collect()
}

#[test]
#[ignore = "needs the PushT dataset: set IPSO_DATA_DIR"]
fn mirrored_demonstrations_follow_the_stored_keypoint_convention_and_replay_in_the_port() {
    use ipso_envs::pusht::keypoints::keypoint_obs;
    use ipso_envs::pusht::mirror::Mirror;
    let ds = PushTDataset::load(&real_store(), false).unwrap();
    // The stored keypoints are those of the stored block pose, so keypoints recomputed for a
    // mirrored pose are what the dataset would have stored for it.
    let mut errs = Vec::new();
    for t in (0..ds.len()).step_by(7) {
        let s: [f64; 5] = std::array::from_fn(|k| ds.state[t * 5 + k] as f64);
        let o = keypoint_obs(&ipso_envs::pusht::Pose::new(s[2], s[3], s[4]), [s[0], s[1]]);
        let stored = ds.keypoint_obs(t);
        for (a, b) in o.chunks_exact(2).zip(stored.chunks_exact(2)) {
            errs.push((a[0] - b[0] as f64).hypot(a[1] - b[1] as f64));
        }
    }
    errs.sort_by(f64::total_cmp);
    let (median, p99, worst) = (
        errs[errs.len() / 2],
        errs[errs.len() * 99 / 100],
        errs[errs.len() - 1],
    );
    println!("stored vs recomputed keypoints: median {median:.4} px, p99 {p99:.4}, max {worst:.4}");
    assert!(
        median < 0.01 && p99 < 0.1,
        "stored keypoints differ: {median}, {p99} px"
    );
    let mirrored = ds
        .mirrored_keypoint_episodes(&PushTParams::default().goal())
        .unwrap();
    let plain = ds.to_keypoint_episodes().unwrap();
    assert_eq!(mirrored.episode_ends, plain.episode_ends);
    let m = Mirror::about_goal(&PushTParams::default().goal());
    // The mirrored observation is the mirror image of the recorded state.
    for i in (0..ds.num_episodes()).step_by(5) {
        let t = ds.episode_range(i).unwrap().start;
        let s0 = ds.episode_states(i).unwrap()[0];
        let want = m.pose(&ipso_envs::pusht::Pose::new(s0[2], s0[3], s0[4]));
        let got = episode_states(&mirrored, t..t + 1)[0];
        assert!((got[2] - want.x).hypot(got[3] - want.y) < 1e-3);
    }
    let stats = replay_every_fifth(&ds, &mirrored);
    assert_replays_within_bounds(&stats, "mirrored");
}

#[test]
#[ignore = "needs the PushT dataset: set IPSO_DATA_DIR"]
fn goal_aligned_demonstrations_end_on_the_goal_and_replay_in_the_port() {
    use ipso_envs::pusht::coverage::coverage;
    let ds = PushTDataset::load(&real_store(), false).unwrap();
    let goal = PushTParams::default().goal();
    let aligned = ds.goal_aligned_keypoint_episodes(&goal).unwrap();
    assert_eq!(
        aligned.episode_ends,
        ds.to_keypoint_episodes().unwrap().episode_ends
    );
    // Every demonstration now ends with the block on the goal, where as recorded none passes
    // coverage 0.95; its first state is the recorded one moved by the episode's motion.
    let motions = ds.goal_alignments(&goal).unwrap();
    for (i, m) in motions.iter().enumerate() {
        let r = ds.episode_range(i).unwrap();
        let last = episode_states(&aligned, r.end - 1..r.end)[0];
        let pose = ipso_envs::pusht::Pose::new(last[2], last[3], last[4]);
        assert!(coverage(&pose, &goal) > 0.999, "episode {i}: {pose:?}");
        let s0 = ds.episode_states(i).unwrap()[0];
        let first = episode_states(&aligned, r.start..r.start + 1)[0];
        let want = m.point([s0[0], s0[1]]);
        assert!((first[0] - want[0]).hypot(first[1] - want[1]) < 1e-3);
    }
    // Moved rigidly, the pushes are still what the physics does.
    let stats = replay_every_fifth(&ds, &aligned);
    assert_replays_within_bounds(&stats, "goal-aligned");
}
