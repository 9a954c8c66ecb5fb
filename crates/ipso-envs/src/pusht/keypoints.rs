//! The 9 block keypoints of the reference and the 20-wide keypoint policy observation.

use super::shape::{P2, Pose};

/// The 9 keypoints in the block frame (pixels), as the reference defines them.
pub const LOCAL_KEYPOINTS: [P2; 9] = [
    [9.269787, 90.040974],
    [-60.983472, -1.186730],
    [60.912756, -1.393364],
    [-0.270503, 25.543625],
    [-14.064928, 122.815854],
    [39.002739, 32.857404],
    [-39.966414, 32.729655],
    [-16.824344, 62.863179],
    [23.541461, -1.700288],
];

/// Width of the keypoint policy observation: 9 keypoints flattened + agent (x, y).
pub const KEYPOINT_OBS_DIM: usize = 20;

/// World keypoints of a block pose: `R(angle) k + position`.
pub fn world_keypoints(pose: &Pose) -> [P2; 9] {
    LOCAL_KEYPOINTS.map(|k| pose.apply(k))
}

/// The keypoint observation (x0, y0, …, x8, y8, agent_x, agent_y).
pub fn keypoint_obs(pose: &Pose, agent: P2) -> [f64; KEYPOINT_OBS_DIM] {
    let mut out = [0.0; KEYPOINT_OBS_DIM];
    for (i, k) in world_keypoints(pose).iter().enumerate() {
        out[2 * i] = k[0];
        out[2 * i + 1] = k[1];
    }
    out[18] = agent[0];
    out[19] = agent[1];
    out
}

/// The block pose that best explains 9 world keypoints (least squares over rigid motions,
/// 2-D Procrustes without scaling): the angle from the centred cross/dot sums, then the
/// position from the centroids. The angle is in (−π, π]; exact for noise-free keypoints.
pub fn pose_from_keypoints(world: &[P2; 9]) -> Pose {
    let n = LOCAL_KEYPOINTS.len() as f64;
    let mean = |pts: &[P2]| {
        let s = pts
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n, s[1] / n]
    };
    let kc = mean(&LOCAL_KEYPOINTS);
    let wc = mean(world);
    let (mut dot, mut cross) = (0.0, 0.0);
    for (k, w) in LOCAL_KEYPOINTS.iter().zip(world) {
        let (kx, ky) = (k[0] - kc[0], k[1] - kc[1]);
        let (wx, wy) = (w[0] - wc[0], w[1] - wc[1]);
        dot += kx * wx + ky * wy;
        cross += kx * wy - ky * wx;
    }
    let angle = cross.atan2(dot);
    let (s, c) = angle.sin_cos();
    Pose::new(
        wc[0] - (c * kc[0] - s * kc[1]),
        wc[1] - (s * kc[0] + c * kc[1]),
        angle,
    )
}

/// The block pose and agent position of a keypoint observation (its first 20 values).
pub fn pose_from_obs(obs: &[f64]) -> (Pose, P2) {
    let kp: [P2; 9] = std::array::from_fn(|i| [obs[2 * i], obs[2 * i + 1]]);
    (pose_from_keypoints(&kp), [obs[18], obs[19]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn angle_diff(a: f64, b: f64) -> f64 {
        let t = std::f64::consts::TAU;
        let d = (a - b).rem_euclid(t);
        d.min(t - d)
    }

    #[test]
    fn exact_recovery_over_all_angles() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for i in 0..500 {
            // Angles sweep ±π (and beyond, which must come back wrapped).
            let angle = -std::f64::consts::PI
                + std::f64::consts::TAU * i as f64 / 499.0
                + if i % 7 == 0 {
                    4.0 * std::f64::consts::PI
                } else {
                    0.0
                };
            let pose = Pose::new(
                rng.random_range(-50.0..560.0),
                rng.random_range(-50.0..560.0),
                angle,
            );
            let got = pose_from_keypoints(&world_keypoints(&pose));
            assert!((got.x - pose.x).abs() < 1e-9, "{got:?} vs {pose:?}");
            assert!((got.y - pose.y).abs() < 1e-9, "{got:?} vs {pose:?}");
            assert!(
                angle_diff(got.angle, pose.angle) < 1e-12,
                "{got:?} vs {pose:?}"
            );
            assert!(got.angle > -std::f64::consts::PI - 1e-12);
            assert!(got.angle <= std::f64::consts::PI + 1e-12);
        }
    }

    #[test]
    fn small_noise_gives_small_pose_error() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut worst_p, mut worst_a) = (0.0f64, 0.0f64);
        for _ in 0..500 {
            let pose = Pose::new(
                rng.random_range(50.0..450.0),
                rng.random_range(50.0..450.0),
                rng.random_range(-3.2..3.2),
            );
            let noisy = world_keypoints(&pose).map(|k| {
                [
                    k[0] + rng.random_range(-1.0..1.0),
                    k[1] + rng.random_range(-1.0..1.0),
                ]
            });
            let got = pose_from_keypoints(&noisy);
            worst_p = worst_p.max(((got.x - pose.x).powi(2) + (got.y - pose.y).powi(2)).sqrt());
            worst_a = worst_a.max(angle_diff(got.angle, pose.angle));
        }
        // ±1 px uniform noise on 9 points spread over ~120 px: the fit stays within ~2 px and
        // ~1.5°; a fit that ignored the noise model (e.g. two points only) would do worse.
        assert!(worst_p < 2.0, "worst position error {worst_p}");
        assert!(worst_a < 0.025, "worst angle error {worst_a}");
        assert!(worst_p > 0.0);
    }

    #[test]
    fn obs_round_trip() {
        let pose = Pose::new(200.0, 300.0, 2.5);
        let obs = keypoint_obs(&pose, [10.0, 20.0]);
        let (p, a) = pose_from_obs(&obs);
        assert_eq!(a, [10.0, 20.0]);
        assert!((p.x - 200.0).abs() < 1e-9 && (p.y - 300.0).abs() < 1e-9);
        assert!((p.angle - 2.5).abs() < 1e-12);
    }
}
