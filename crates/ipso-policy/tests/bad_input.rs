//! Bad input gets a clear error, never a panic: broken weight files, missing or misshapen
//! tensors, configs that do not match the weights, NaN/inf in data or observations, empty
//! datasets. Also native (and sharded) save → load gives the same network.

use burn::tensor::Device;
use ipso_data::episodes::{EpisodeError, Episodes};
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::error::PolicyError;
use ipso_policy::lerobot::load_lerobot_unet;
use ipso_policy::policy::PolicyMeta;
use ipso_policy::schedule::ScheduleConfig;
use ipso_policy::tensors::read_tensor_file;
use ipso_policy::train::{TrainConfig, Trainer};
use ipso_policy::unet::unet_from_tensors;
use std::path::PathBuf;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lerobot_tiny")
}

fn tiny() -> UnetConfig {
    UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim: 40,
        down_dims: vec![16, 32, 64],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 32,
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-bad-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn truncated_and_corrupted_files_are_rejected() {
    let bytes = std::fs::read(fixture_dir().join("model.safetensors")).unwrap();
    let dir = scratch("files");
    let truncated = dir.join("truncated.safetensors");
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let e = read_tensor_file(&truncated).unwrap_err();
    assert!(matches!(e, PolicyError::Safetensors { .. }), "{e}");
    assert!(e.to_string().contains("truncated.safetensors"), "{e}");
    let mut corrupt = bytes.clone();
    corrupt[10] = b'#';
    corrupt[11] = 0xff;
    let path = dir.join("corrupt.safetensors");
    std::fs::write(&path, corrupt).unwrap();
    assert!(matches!(
        read_tensor_file(&path),
        Err(PolicyError::Safetensors { .. })
    ));
    let e = read_tensor_file(&dir.join("absent.safetensors")).unwrap_err();
    assert!(matches!(e, PolicyError::Io { .. }), "{e}");
}

/// Found by the `policy_dir` fuzz target's inputs (`fuzz/`): a `policy.json` whose channel
/// width is huge but valid (a multiple of n_groups) aborted the process, the weights' shapes
/// being checked only after the parameter's random initial values were allocated (here 2^40 x
/// 64 x 5 floats).
#[test]
fn a_huge_width_in_the_config_is_a_shape_error_before_anything_is_allocated() {
    let weights = read_tensor_file(&fixture_dir().join("model.safetensors")).unwrap();
    let cfg = UnetConfig {
        down_dims: vec![16, 32, 1 << 40],
        ..tiny()
    };
    cfg.validate().unwrap();
    let e = unet_from_tensors(&cfg, &weights, &Device::flex()).unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { name, expected, .. }
            if name == "diffusion.unet.down_modules.2.0.conv1.block.0.weight"
                && expected[0] == 1 << 40),
        "{e}"
    );
}

#[test]
fn missing_misshapen_and_mismatched_tensors_are_named() {
    let device = Device::flex();
    let weights = read_tensor_file(&fixture_dir().join("model.safetensors")).unwrap();
    let key = "diffusion.unet.mid_modules.1.conv1.block.0.weight";

    let mut missing = weights.clone();
    missing.remove(key);
    let e = unet_from_tensors(&tiny(), &missing, &device).unwrap_err();
    assert!(
        matches!(&e, PolicyError::MissingTensor(n) if n == key),
        "{e}"
    );

    let mut wrong = weights.clone();
    wrong.insert(key.to_string(), (vec![64, 64, 3], vec![0.0; 64 * 64 * 3]));
    let e = unet_from_tensors(&tiny(), &wrong, &device).unwrap_err();
    assert!(
        matches!(&e, PolicyError::ShapeMismatch { name, found, .. } if name == key && found == &vec![64, 64, 3]),
        "{e}"
    );

    // A config with one stage fewer than the weights: the extra stage is reported.
    let smaller = UnetConfig {
        down_dims: vec![16, 32],
        ..tiny()
    };
    assert!(unet_from_tensors(&smaller, &weights, &device).is_err());
    // A config with other widths: shapes disagree.
    let wider = UnetConfig {
        down_dims: vec![32, 64, 128],
        ..tiny()
    };
    let e = unet_from_tensors(&wider, &weights, &device).unwrap_err();
    assert!(matches!(e, PolicyError::ShapeMismatch { .. }), "{e}");

    let mut nan = weights.clone();
    nan.get_mut(key).unwrap().1[3] = f32::NAN;
    let e = unet_from_tensors(&tiny(), &nan, &device).unwrap_err();
    assert!(matches!(e, PolicyError::NonFinite(_)), "{e}");
}

#[test]
fn non_finite_and_empty_data_are_rejected() {
    let nan = Episodes::new(1, 1, vec![0.0, f32::NAN], vec![0.0, 1.0], vec![2]);
    assert!(matches!(
        nan,
        Err(EpisodeError::NonFinite {
            array: "obs",
            step: 1
        })
    ));
    let inf = Episodes::new(1, 1, vec![0.0, 1.0], vec![f32::INFINITY, 1.0], vec![2]);
    assert!(matches!(
        inf,
        Err(EpisodeError::NonFinite {
            array: "actions",
            ..
        })
    ));
    assert!(matches!(
        Episodes::new(1, 1, vec![], vec![], vec![]),
        Err(EpisodeError::Empty)
    ));
    // A buffer corrupted after construction is caught by the trainer too.
    let mut e = Episodes::new(1, 1, vec![0.0; 20], vec![0.0; 20], vec![20]).unwrap();
    e.actions[5] = f32::NAN;
    let cfg = TrainConfig {
        horizon: 4,
        action_steps: 2,
        ..TrainConfig::default()
    };
    assert!(Trainer::new(cfg, &e, serde_json::Value::Null).is_err());
}

fn lerobot_style_policy() -> DiffusionPolicy {
    let device = Device::flex();
    let (spec, unet) = load_lerobot_unet(&fixture_dir(), &device).unwrap();
    assert_eq!(spec.unet, tiny());
    assert_eq!(spec.inputs.iter().map(|f| f.width()).sum::<usize>(), 20);
    let meta = PolicyMeta {
        unet: spec.unet,
        schedule: ScheduleConfig::default(),
        obs_dim: 20,
        obs_steps: 2,
        action_steps: 8,
        obs_features: Default::default(),
        obs_normalizer: MinMaxNormalizer {
            min: vec![0.0; 20],
            max: vec![512.0; 20],
        },
        action_normalizer: MinMaxNormalizer {
            min: vec![0.0; 2],
            max: vec![512.0; 2],
        },
        train_step: 0,
        provenance: serde_json::Value::Null,
    };
    DiffusionPolicy::new(meta, unet, device).unwrap()
}

#[test]
fn bad_observations_are_rejected_at_sampling() {
    let policy = lerobot_style_policy();
    let mut rng = rand::rng();
    let mut obs = vec![100.0f32; 40];
    assert!(policy.sample(&obs, 2, &mut rng).is_ok());
    obs[7] = f32::NAN;
    assert!(matches!(
        policy.sample(&obs, 2, &mut rng),
        Err(PolicyError::NonFinite(_))
    ));
    assert!(matches!(
        policy.sample(&[1.0; 39], 1, &mut rng),
        Err(PolicyError::Shape(_))
    ));
}

#[test]
fn native_and_sharded_policy_dirs_reload_to_the_same_network() {
    // (LeRobot export and import are tested in lerobot_layouts.rs.)
    let policy = lerobot_style_policy();
    let dir = scratch("export");
    let io = read_tensor_file(&fixture_dir().join("unet_io.safetensors")).unwrap();
    let (x, c, t) = (&io["sample"].1, &io["global_cond"].1, &io["timestep"].1);
    // The native format round-trips.
    let native = dir.join("native");
    policy.save(&native).unwrap();
    let again = DiffusionPolicy::load(&native).unwrap();
    assert_eq!(policy.predict_noise(x, t, c), again.predict_noise(x, t, c));
    // So do weights split into shards (here of at most 20 kB each, as a large policy's are
    // past 20 MB).
    let sharded = dir.join("sharded");
    let tensors = ipso_policy::unet::named_tensors(&policy.unet);
    ipso_policy::weights::write_weights(&sharded, &tensors, 20_000).unwrap();
    std::fs::copy(native.join("policy.json"), sharded.join("policy.json")).unwrap();
    let shards = std::fs::read_dir(&sharded).unwrap().count() - 2;
    assert!(shards > 2, "{shards} shards");
    assert!(!sharded.join("model.safetensors").exists());
    let whole = DiffusionPolicy::load(&sharded).unwrap();
    assert_eq!(policy.predict_noise(x, t, c), whole.predict_noise(x, t, c));
    // The fast path and the burn reference agree.
    let (fast, reference) = (
        policy.predict_noise(x, t, c),
        policy.predict_noise_reference(x, t, c),
    );
    let worst = fast
        .iter()
        .zip(&reference)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-5, "fast vs burn: {worst}");
}

#[test]
fn ddim_step_counts_outside_the_schedule_are_refused() {
    use rand::SeedableRng;
    let policy = lerobot_style_policy();
    for bad in [0, 101] {
        match policy.clone().with_ddim_steps(bad) {
            Err(PolicyError::Config(m)) => assert!(m.contains("ddim_steps"), "{m}"),
            Err(other) => panic!("{bad} steps: not a config error: {other}"),
            Ok(_) => panic!("{bad} steps accepted"),
        }
    }
    let obs = vec![100.0f32; 40];
    let draw = |p: &DiffusionPolicy| {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        p.sample(&obs, 2, &mut rng).unwrap()
    };
    // The default count (10) reproduces the policy's own sampling; another count changes it.
    assert_eq!(
        draw(&policy.clone().with_ddim_steps(10).unwrap()),
        draw(&policy)
    );
    let fifty = policy.clone().with_ddim_steps(50).unwrap();
    assert_eq!(fifty.meta.schedule.ddim_steps, 50);
    assert_ne!(draw(&fifty), draw(&policy));
}

#[test]
fn a_clip_range_that_is_not_positive_is_refused_when_clipping() {
    use ipso_policy::schedule::NoiseSchedule;
    for bad in [-1.0, 0.0, f32::NAN] {
        let cfg = ScheduleConfig {
            clip_sample: true,
            clip_range: bad,
            ..ScheduleConfig::default()
        };
        let e = NoiseSchedule::new(cfg).unwrap_err();
        assert!(e.contains("clip_range"), "{bad}: {e}");
    }
    // Without clipping the range is never used, so it is not checked.
    let unclipped = ScheduleConfig {
        clip_sample: false,
        clip_range: -1.0,
        ..ScheduleConfig::default()
    };
    assert!(NoiseSchedule::new(unclipped).is_ok());
}

#[test]
fn a_misplaced_key_in_policy_json_is_named() {
    let policy = lerobot_style_policy();
    let dir = scratch("misplaced");
    policy.save(&dir).unwrap();
    assert!(DiffusionPolicy::load(&dir).is_ok());
    // `sampler` belongs under `schedule`; at the top it would be silently ignored.
    let path = dir.join("policy.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    meta["sampler"] = serde_json::json!("ddpm");
    std::fs::write(&path, meta.to_string()).unwrap();
    let e = DiffusionPolicy::load(&dir).unwrap_err().to_string();
    assert!(e.contains("sampler"), "{e}");
}
