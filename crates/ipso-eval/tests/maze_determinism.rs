//! The maze runner is reproducible: the same seed gives identical trial records, another seed
//! gives other trials. Uses a small untrained policy (its behaviour is arbitrary but seeded).

use burn::tensor::Device;
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_envs::maze::{MazeEnv, MazeLayout, MazeParams};
use ipso_eval::maze::{MazeRunOptions, TrialRecord, make_trials, run_maze_trial};
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::policy::PolicyMeta;
use ipso_policy::schedule::ScheduleConfig;
use ipso_policy::unet::{ConditionalUnet1d, reset_parameters};
use ipso_steer::controller::PolicyController;
use std::sync::Arc;

fn tiny_policy() -> Arc<DiffusionPolicy> {
    let cfg = UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim: 8,
        down_dims: vec![8, 16],
        kernel_size: 5,
        n_groups: 4,
        step_embed_dim: 8,
    };
    let device = Device::flex();
    let unet = reset_parameters(ConditionalUnet1d::new(&cfg, &device), 9);
    let meta = PolicyMeta {
        unet: cfg,
        schedule: ScheduleConfig::default(),
        obs_dim: 4,
        obs_steps: 2,
        action_steps: 8,
        obs_features: Default::default(),
        obs_normalizer: MinMaxNormalizer {
            min: vec![0.0, 0.0, 0.0, 0.0],
            max: vec![8.0, 11.0, 8.0, 11.0],
        },
        action_normalizer: MinMaxNormalizer {
            min: vec![-0.2, -0.2],
            max: vec![0.2, 0.2],
        },
        train_step: 0,
        provenance: serde_json::Value::Null,
    };
    Arc::new(DiffusionPolicy::new(meta, unet, device).unwrap())
}

fn run(seed: u64) -> Vec<TrialRecord> {
    let layout = MazeLayout::large();
    let policy = tiny_policy();
    let mut env = MazeEnv::new(
        layout.clone(),
        MazeParams {
            max_steps: Some(40),
            ..MazeParams::default()
        },
    )
    .unwrap();
    let opts = MazeRunOptions {
        obs_steps: 2,
        seed,
        keep_samples_every: 0,
    };
    make_trials(&layout, 3, seed)
        .iter()
        .map(|t| {
            let mut c = PolicyController::new(policy.clone());
            run_maze_trial(&mut env, t, &mut c, &opts).unwrap().0
        })
        .collect()
}

#[test]
fn same_seed_same_records() {
    let a = run(5);
    let b = run(5);
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
    assert!(a.iter().all(|r| r.steps > 0 && r.replans > 0));
    assert_ne!(
        a.iter().map(|r| r.start).collect::<Vec<_>>(),
        run(6).iter().map(|r| r.start).collect::<Vec<_>>()
    );
}
