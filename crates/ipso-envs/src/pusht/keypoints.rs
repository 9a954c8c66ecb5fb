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
