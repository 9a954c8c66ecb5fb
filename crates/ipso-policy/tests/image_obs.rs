//! Observation histories with frames ([`ObsHistory`]): an image policy's condition from
//! states and frames, the same draws as `sample_with_images`, and clear errors (never a
//! panic) for frames of the wrong size or channel count, missing frames, or frames given to a
//! keypoint policy.

mod common;

use common::random_image_policy;
use ipso_policy::DiffusionPolicy;
use ipso_policy::obs::{Frames, ObsHistory};
use ipso_policy::vision::EncoderConfig;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn small() -> EncoderConfig {
    EncoderConfig {
        channels: 3,
        image_h: 24,
        image_w: 24,
        crop_h: 20,
        crop_w: 20,
        widths: [16, 16, 32, 32],
        keypoints: 4,
    }
}

/// One history of two steps: states and a gradient frame per step.
fn inputs(chw: [usize; 3]) -> (Vec<f32>, Vec<f32>) {
    let n = 2 * chw.iter().product::<usize>();
    let frames = (0..n).map(|i| (i % 97) as f32 / 97.0).collect();
    (vec![30.0, 40.0, 32.0, 41.0], frames)
}

fn err(policy: &DiffusionPolicy, obs: &ObsHistory<'_>) -> String {
    policy.condition(obs).unwrap_err().to_string()
}

#[test]
fn frames_of_the_wrong_shape_are_clear_errors() {
    let policy = random_image_policy(small(), 2);
    assert_eq!(policy.frame_shape(), Some([3, 24, 24]));
    let (states, frames) = inputs([3, 24, 24]);
    let good = ObsHistory::with_frames(
        &states,
        Frames {
            chw: [3, 24, 24],
            data: &frames,
        },
    );
    let cond = policy.condition(&good).unwrap();
    assert_eq!(
        cond,
        policy.condition_with_images(&states, &frames).unwrap()
    );
    let draw = |f: &dyn Fn(&mut ChaCha8Rng) -> Vec<f32>| f(&mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(
        draw(&|r| policy.sample_obs(&good, 2, r).unwrap()),
        draw(&|r| policy.sample_with_images(&states, &frames, 2, r).unwrap())
    );

    // One channel: refused by its shape.
    let (_, grey) = inputs([1, 24, 24]);
    let e = err(
        &policy,
        &ObsHistory::with_frames(
            &states,
            Frames {
                chw: [1, 24, 24],
                data: &grey,
            },
        ),
    );
    assert!(
        e.contains("[1, 24, 24]") && e.contains("observes [3, 24, 24]"),
        "{e}"
    );
    // A larger frame.
    let (_, big) = inputs([3, 32, 32]);
    let e = err(
        &policy,
        &ObsHistory::with_frames(
            &states,
            Frames {
                chw: [3, 32, 32],
                data: &big,
            },
        ),
    );
    assert!(e.contains("[3, 32, 32]"), "{e}");
    // The right shape but too few values.
    let e = err(
        &policy,
        &ObsHistory::with_frames(
            &states,
            Frames {
                chw: [3, 24, 24],
                data: &frames[..frames.len() - 5],
            },
        ),
    );
    assert!(e.contains("3 channels x 24 x 24 pixels"), "{e}");
    // No frames at all.
    let e = err(&policy, &ObsHistory::states(&states));
    assert!(e.contains("needs a [3, 24, 24]"), "{e}");
}

#[test]
fn a_keypoint_policy_refuses_frames() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let policy = DiffusionPolicy::load(std::path::Path::new(dir)).unwrap();
    assert_eq!(policy.frame_shape(), None);
    let history = [1.0f32, 1.0, 1.0, 4.0, 1.0, 1.0, 1.0, 4.0];
    assert_eq!(
        policy.condition(&ObsHistory::states(&history)).unwrap(),
        policy.normalize_obs(&history).unwrap()
    );
    let frame = vec![0.5f32; 2 * 3 * 8 * 8];
    let e = err(
        &policy,
        &ObsHistory::with_frames(
            &history,
            Frames {
                chw: [3, 8, 8],
                data: &frame,
            },
        ),
    );
    assert!(e.contains("observes no images"), "{e}");
}
