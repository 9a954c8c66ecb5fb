//! PushT's redirected observations: the goal is not in its observation, so IPSO's
//! `redirected_samples` ask the policy for other pushes by shifting everything else — every
//! keypoint and the agent moved by one offset — and shift the sampled targets back.

use ipso_envs::pusht::keypoints::KEYPOINT_OBS_DIM;

/// `count` redirected histories like `obs_history`: every keypoint and the agent shifted by one
/// offset `d`, at one of `distances` (px, cycled) in directions spread over the circle from a
/// random offset, shortened where needed to keep every point inside the workspace. The policy
/// then pushes the block towards the goal from where it believes the block is; shifted back
/// ([`shift_back`]), its sample pushes the real block towards the goal moved by `−d`: a
/// plausible push to another place. Empty for anything but a keypoint history.
pub(crate) fn redirected_histories(
    obs_history: &[f32],
    count: usize,
    distances: &[f64],
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Vec<f32> {
    use rand::Rng;
    if distances.is_empty()
        || obs_history.is_empty()
        || !obs_history.len().is_multiple_of(KEYPOINT_OBS_DIM)
    {
        return Vec::new();
    }
    let offset: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let mut out = Vec::with_capacity(count * obs_history.len());
    for i in 0..count {
        let angle = offset + std::f64::consts::TAU * i as f64 / count as f64;
        let u = [angle.cos(), angle.sin()];
        let r = shift_limit(obs_history, u, distances[i % distances.len()]);
        out.extend(shifted(obs_history, [r * u[0], r * u[1]]));
    }
    out
}

/// `obs_history` shifted by the offset of `redirected` from `made_from`; None for histories of
/// other lengths.
pub(crate) fn kept_history(
    obs_history: &[f32],
    redirected: &[f32],
    made_from: &[f32],
) -> Option<Vec<f32>> {
    let d = redirect_offset(made_from, redirected)?;
    (obs_history.len() == made_from.len()).then(|| shifted(obs_history, d))
}

/// Targets `seq` (px pairs) sampled for `redirected` moved back into the frame of
/// `obs_history`.
pub(crate) fn shift_back(obs_history: &[f32], redirected: &[f32], seq: &mut [f32]) {
    if let Some(d) = redirect_offset(obs_history, redirected) {
        for p in seq.chunks_exact_mut(2) {
            p[0] -= d[0] as f32;
            p[1] -= d[1] as f32;
        }
    }
}

/// Redirected observations keep every point within this range of both coordinates (px): the
/// 512-px workspace less a border.
const SHIFT_BOUNDS: (f64, f64) = (20.0, 492.0);

/// The largest `s ≤ r` (≥ 0) for which every point of `history` moved by `s · u` stays within
/// [`SHIFT_BOUNDS`] (points already outside do not shorten it).
fn shift_limit(history: &[f32], u: [f64; 2], r: f64) -> f64 {
    let (lo, hi) = SHIFT_BOUNDS;
    let mut s = r;
    for p in history.chunks_exact(2) {
        for (c, &uc) in [p[0] as f64, p[1] as f64].into_iter().zip(&u) {
            let room = if uc > 1e-12 {
                (hi - c) / uc
            } else if uc < -1e-12 {
                (lo - c) / uc
            } else {
                continue;
            };
            if room >= 0.0 {
                s = s.min(room);
            }
        }
    }
    s.max(0.0)
}

/// `history` (steps of [`KEYPOINT_OBS_DIM`] px values) with every point moved by `d`.
fn shifted(history: &[f32], d: [f64; 2]) -> Vec<f32> {
    history
        .chunks_exact(2)
        .flat_map(|p| [p[0] + d[0] as f32, p[1] + d[1] as f32])
        .collect()
}

/// The offset by which `redirected` was shifted from `real` (their last agent positions), if
/// both are histories of the same whole number of observations.
fn redirect_offset(real: &[f32], redirected: &[f32]) -> Option<[f64; 2]> {
    let n = real.len();
    (n >= KEYPOINT_OBS_DIM && n.is_multiple_of(KEYPOINT_OBS_DIM) && redirected.len() == n).then(
        || {
            [
                (redirected[n - 2] - real[n - 2]) as f64,
                (redirected[n - 1] - real[n - 1]) as f64,
            ]
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipso_envs::pusht::Pose;
    use ipso_envs::pusht::keypoints::keypoint_obs;

    /// Two keypoint observations (block at (200, 300, 0.5), agent moving from (100, 100) to
    /// (104, 100)): a history of 40 raw values.
    fn history() -> Vec<f32> {
        let pose = Pose::new(200.0, 300.0, 0.5);
        let mut h: Vec<f32> = keypoint_obs(&pose, [100.0, 100.0])
            .iter()
            .map(|&v| v as f32)
            .collect();
        h.extend(
            keypoint_obs(&pose, [104.0, 100.0])
                .iter()
                .map(|&v| v as f32),
        );
        h
    }

    #[test]
    fn redirected_observations_shift_every_point_by_one_offset_inside_the_workspace() {
        use rand::SeedableRng;
        let real = history();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let obs = redirected_histories(&real, 8, &[60.0, 150.0], &mut rng);
        assert_eq!(obs.len(), 8 * real.len());
        let mut shortened = 0;
        for (i, h) in obs.chunks_exact(real.len()).enumerate() {
            let d = [h[0] - real[0], h[1] - real[1]];
            for (p, q) in h.chunks_exact(2).zip(real.chunks_exact(2)) {
                assert!((p[0] - q[0] - d[0]).abs() < 1e-3 && (p[1] - q[1] - d[1]).abs() < 1e-3);
                assert!(p.iter().all(|v| (20.0 - 1e-3..=492.0 + 1e-3).contains(v)));
            }
            let r = (d[0] as f64).hypot(d[1] as f64);
            let want = [60.0, 150.0][i % 2];
            if (r - want).abs() > 1e-3 {
                // Only a shift that would leave the workspace is shortened: the agent at
                // x = 100 has 80 px to the left border, at y = 100 80 px to the top.
                assert!(r < want, "shift {i}: {r}");
                shortened += 1;
            }
        }
        assert!((1..8).contains(&shortened), "{shortened} shortened");
        // Spread over the circle: 8 directions, 45° apart.
        let angle = |h: &[f32]| ((h[1] - real[1]) as f64).atan2((h[0] - real[0]) as f64);
        let a: Vec<f64> = obs.chunks_exact(real.len()).map(angle).collect();
        for w in a.windows(2) {
            let step = (w[1] - w[0]).rem_euclid(std::f64::consts::TAU);
            assert!((step - std::f64::consts::FRAC_PI_4).abs() < 1e-3, "{step}");
        }
        // Not a keypoint history: nothing.
        assert!(redirected_histories(&real[..30], 4, &[60.0], &mut rng).is_empty());
    }

    #[test]
    fn a_redirected_sample_is_shifted_back_and_a_kept_target_keeps_its_offset() {
        let real = history();
        let redirected = shifted(&real, [30.0, -50.0]);
        // Targets for the shifted world come back 30 px left and 50 px down.
        let mut seq = vec![134.0f32, 50.0, 140.0, 60.0];
        shift_back(&real, &redirected, &mut seq);
        let want = [104.0f32, 100.0, 110.0, 110.0];
        assert!(
            seq.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-4),
            "{seq:?}"
        );
        // Later, with the agent and block moved on, the same offset applies to the new history.
        let now = shifted(&real, [7.0, 3.0]);
        let kept = kept_history(&now, &redirected, &real).unwrap();
        let again = shifted(&now, [30.0, -50.0]);
        assert!(kept.iter().zip(&again).all(|(a, b)| (a - b).abs() < 1e-3));
        // Histories of another length are refused.
        assert!(kept_history(&now[..20], &redirected, &real).is_none());
    }
}
