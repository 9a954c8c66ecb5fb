//! The shipped PushT policies push the T towards its goal: on the first reference reset seeds
//! the best coverage of every trial rises far above where the block started, for the keypoint
//! policy and for the image policy, which sees only the agent and the rendered 96 × 96 frame.

use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::{PushT, PushTParams};
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, make_pusht_trials, run_pusht_trial,
};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::PolicyController;
use std::sync::Arc;

/// Runs the shipped policy `name` (under models/) on the first 3 reference resets, checks each
/// trial's best coverage beats its start by 0.3 and returns the input it read and the mean best.
fn first_reference_trials(name: &str) -> (PolicyInput, f64) {
    let dir = format!("{}/../../models/{name}", env!("CARGO_MANIFEST_DIR"));
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(&dir)).expect(name));
    let params = PushTParams::default();
    let input = PolicyInput::for_policy(&policy, &params).unwrap();
    let mut env = PushT::new(params);
    let opts = PushTRunOptions {
        obs_steps: policy.meta.obs_steps,
        input,
        seed: 0,
        keep_scenes: false,
    };
    let mut best = Vec::new();
    for trial in make_pusht_trials(3, 0, EnvSeeds::Reference, None).unwrap() {
        env.try_reset(trial.env_seed as u64).unwrap();
        let start = coverage(&env.block_pose(), &env.goal());
        let mut ctrl = PolicyController::new(policy.clone());
        let (rec, _) = run_pusht_trial(&mut env, &trial, &mut ctrl, &opts).unwrap();
        println!(
            "{name}, seed {}: coverage {start:.3} -> best {:.3} ({} steps)",
            trial.env_seed, rec.max_coverage, rec.steps
        );
        assert!(
            rec.max_coverage > start + 0.3,
            "{name}, seed {}: {start} -> {}",
            trial.env_seed,
            rec.max_coverage
        );
        best.push(rec.max_coverage);
    }
    (input, best.iter().sum::<f64>() / best.len() as f64)
}

#[test]
fn shipped_pusht_policy_raises_coverage_from_reference_resets() {
    let (input, mean) = first_reference_trials("pusht");
    assert_eq!(input, PolicyInput::Keypoints);
    assert!(mean >= 0.8, "mean best coverage {mean}");
}

#[test]
fn shipped_image_policy_raises_coverage_from_rendered_frames() {
    let (input, mean) = first_reference_trials("pusht_image");
    assert_eq!(input, PolicyInput::Pixels { size: 96 });
    assert!(mean >= 0.7, "mean best coverage {mean}");
}
