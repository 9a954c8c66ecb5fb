//! The shipped PushT keypoint policy pushes the T towards its goal: on the first reference
//! reset seeds its best coverage rises far above where the block started.

use ipso_envs::pusht::coverage::coverage;
use ipso_envs::pusht::{PushT, PushTParams};
use ipso_eval::pusht::{
    EnvSeeds, PolicyInput, PushTRunOptions, make_pusht_trials, run_pusht_trial,
};
use ipso_policy::DiffusionPolicy;
use ipso_steer::controller::PolicyController;
use std::sync::Arc;

#[test]
fn shipped_pusht_policy_raises_coverage_from_reference_resets() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/pusht");
    let policy = Arc::new(DiffusionPolicy::load(std::path::Path::new(dir)).expect("models/pusht"));
    assert_eq!(policy.meta.obs_dim, 20, "keypoint observations");
    let mut env = PushT::new(PushTParams::default());
    let opts = PushTRunOptions {
        obs_steps: policy.meta.obs_steps,
        input: PolicyInput::Keypoints,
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
            "seed {}: coverage {start:.3} -> best {:.3} ({} steps)",
            trial.env_seed, rec.max_coverage, rec.steps
        );
        assert!(
            rec.max_coverage > start + 0.3,
            "seed {}: {start} -> {}",
            trial.env_seed,
            rec.max_coverage
        );
        best.push(rec.max_coverage);
    }
    let mean = best.iter().sum::<f64>() / best.len() as f64;
    assert!(mean >= 0.8, "mean best coverage {mean}");
}
