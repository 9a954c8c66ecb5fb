//! Training end to end: exact resume, and a bimodal toy task whose samples cover both modes
//! without averaging them.

use ipso_data::episodes::Episodes;
use ipso_policy::train::{
    NetworkConfig, RunOptions, TrainConfig, Trainer, run_training, snapshot_dir,
};
use ipso_policy::{DiffusionPolicy, train::OptimConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const H: usize = 16;

/// Episodes of exactly H steps from the same observation: the 2-D path curves left (y < 0) or
/// right (y > 0), alternately, with a little noise. One window per episode.
fn bimodal(n: usize, seed: u64) -> Episodes {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut obs, mut act, mut ends) = (vec![], vec![], vec![]);
    for e in 0..n {
        let side = if e % 2 == 0 { 1.0 } else { -1.0 };
        let amp = side * (1.0 + rng.random_range(-0.1f32..0.1));
        for k in 0..H {
            let s = k as f32 / (H - 1) as f32;
            obs.extend([0.0, 0.0]);
            act.extend([s, amp * s * s]);
        }
        ends.push((e + 1) * H);
    }
    Episodes::new(2, 2, obs, act, ends).unwrap()
}

fn small_config(steps: usize) -> TrainConfig {
    TrainConfig {
        horizon: H,
        obs_steps: 1,
        action_steps: 1,
        network: NetworkConfig {
            down_dims: vec![32, 64],
            kernel_size: 5,
            n_groups: 8,
            step_embed_dim: 32,
        },
        optim: OptimConfig {
            lr: 1e-3,
            warmup_steps: 50,
            ..OptimConfig::default()
        },
        steps,
        batch_size: 64,
        seed: 1,
        val_fraction: 0.05,
        val_every: 0,
        checkpoint_every: 0,
        ..TrainConfig::default()
    }
}

/// [`small_config`] with the tiniest network: for tests of the run's mechanics, not learning.
fn tiny_config(steps: usize) -> TrainConfig {
    let mut cfg = small_config(steps);
    cfg.network.down_dims = vec![8, 16];
    cfg.network.step_embed_dim = 8;
    cfg
}

/// An empty scratch directory of this test process.
fn scratch(name: &str) -> std::path::PathBuf {
    let tmp = std::env::temp_dir().join(format!("ipso-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    tmp
}

fn opts(dir: &std::path::Path, stop_at: Option<usize>, resume: bool) -> RunOptions {
    RunOptions {
        out_dir: dir.to_path_buf(),
        resume,
        progress: false,
        stop_at,
    }
}

#[test]
fn resumed_run_equals_uninterrupted_run() {
    let data = bimodal(20, 0);
    let cfg = tiny_config(8);
    let tmp = scratch("resume");

    let mut full = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    run_training(&mut full, &opts(&tmp.join("full"), None, false)).unwrap();

    let mut first = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    let r = run_training(&mut first, &opts(&tmp.join("split"), Some(4), false)).unwrap();
    assert_eq!((r.step, r.finished), (4, false));
    // Without --resume an existing checkpoint is refused.
    let mut again = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    assert!(run_training(&mut again, &opts(&tmp.join("split"), None, false)).is_err());
    let mut second = Trainer::new(cfg, &data, serde_json::Value::Null).unwrap();
    let r = run_training(&mut second, &opts(&tmp.join("split"), None, true)).unwrap();
    assert_eq!((r.step, r.steps_run, r.finished), (8, 4, true));

    let (a, b) = (full.raw_params(), second.raw_params());
    let worst = a
        .iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-6, "resumed weights differ by {worst}");
    // The saved EMA policies agree too.
    let pa = DiffusionPolicy::load(&tmp.join("full/policy")).unwrap();
    let pb = DiffusionPolicy::load(&tmp.join("split/policy")).unwrap();
    let x = vec![0.1f32; H * 2];
    let c = vec![0.0f32; 2];
    let (ea, eb) = (
        pa.predict_noise(&x, &[5.0], &c),
        pb.predict_noise(&x, &[5.0], &c),
    );
    assert!(ea.iter().zip(&eb).all(|(u, v)| (u - v).abs() <= 1e-6));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_checkpoint_of_another_format_is_refused_on_resume() {
    let data = bimodal(20, 0);
    let cfg = tiny_config(8);
    let tmp = scratch("format");
    let mut first = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    run_training(&mut first, &opts(&tmp, Some(4), false)).unwrap();
    let record = tmp.join("checkpoint/trainer.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&record).unwrap()).unwrap();
    assert_eq!(v["format"], 2, "a checkpoint records its format");
    for (old, shown) in [(serde_json::Value::Null, "none"), (1.into(), "1")] {
        match &old {
            serde_json::Value::Null => v.as_object_mut().unwrap().remove("format"),
            _ => v
                .as_object_mut()
                .unwrap()
                .insert("format".into(), old.clone()),
        };
        std::fs::write(&record, v.to_string()).unwrap();
        let mut again = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
        let err = run_training(&mut again, &opts(&tmp, None, true))
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(&format!(
                "checkpoint format {shown}, but this build reads format 2"
            )),
            "{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn snapshots_keep_the_ema_policy_of_their_step_and_survive_a_resume_with_another_period() {
    let data = bimodal(20, 0);
    let mut cfg = tiny_config(8);
    cfg.snapshot_every = 2;
    let tmp = scratch("snapshots");
    let mut first = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    run_training(&mut first, &opts(&tmp, Some(4), false)).unwrap();
    // Resuming with another snapshot period is allowed; another learning rate is not.
    let mut other = cfg.clone();
    other.optim.lr *= 2.0;
    let mut refused = Trainer::new(other, &data, serde_json::Value::Null).unwrap();
    assert!(run_training(&mut refused, &opts(&tmp, None, true)).is_err());
    cfg.snapshot_every = 3;
    let mut second = Trainer::new(cfg, &data, serde_json::Value::Null).unwrap();
    let r = run_training(&mut second, &opts(&tmp, None, true)).unwrap();
    assert!(r.finished);
    // Steps 2 and 4 (period 2, before the resume) and 6 (period 3, after it); none at the
    // final step 8, whose policy is `policy/`.
    let kept: Vec<usize> = (1..=8)
        .filter(|&s| snapshot_dir(&tmp, s).exists())
        .collect();
    assert_eq!(kept, [2, 4, 6]);
    assert!(tmp.join("policy").exists());
    let at2 = DiffusionPolicy::load(&snapshot_dir(&tmp, 2)).unwrap();
    let at4 = DiffusionPolicy::load(&snapshot_dir(&tmp, 4)).unwrap();
    assert_eq!((at2.meta.train_step, at4.meta.train_step), (2, 4));
    let x = vec![0.1f32; H * 2];
    let c = vec![0.0f32; 2];
    assert_ne!(
        at2.predict_noise(&x, &[5.0], &c),
        at4.predict_noise(&x, &[5.0], &c)
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn learns_both_modes_of_a_bimodal_task() {
    let data = bimodal(64, 0);
    let cfg = small_config(1500);
    let tmp = scratch("bimodal");
    let mut trainer = Trainer::new(cfg, &data, serde_json::Value::Null).unwrap();
    let report = run_training(&mut trainer, &opts(&tmp, None, false)).unwrap();
    println!("trained: {report:?}");
    let policy = trainer.ema_policy().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let samples = policy.sample(&[0.0, 0.0], 200, &mut rng).unwrap();
    let (mut left, mut right, mut middle) = (0, 0, 0);
    for seq in samples.chunks_exact(H * 2) {
        // Final lateral offset: ±1 for the modes, 0 for their average.
        let y_end = seq[(H - 1) * 2 + 1];
        if y_end > 0.5 {
            right += 1;
        } else if y_end < -0.5 {
            left += 1;
        } else {
            middle += 1;
        }
    }
    println!("left {left}, right {right}, between {middle} of 200");
    assert!(left >= 50 && right >= 50, "left {left}, right {right}");
    assert!(middle <= 10, "{middle} samples between the modes");
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn fast_and_burn_backends_take_the_same_steps() {
    let data = bimodal(20, 0);
    let mut cfg = tiny_config(6);
    let mut losses = Vec::new();
    for backend in ["fast", "burn"] {
        cfg.backend = backend.into();
        let mut t = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
        let l: Vec<f32> = (0..6).map(|_| t.train_step().unwrap()).collect();
        losses.push((l, t.val_loss().unwrap()));
    }
    let ((fast, vf), (burn, vb)) = (&losses[0], &losses[1]);
    println!("fast {fast:?} val {vf}\nburn {burn:?} val {vb}");
    for (a, b) in fast.iter().zip(burn).chain([(vf, vb)]) {
        assert!((a - b).abs() <= 1e-3 * b.abs().max(1e-3), "{a} vs {b}");
    }
    cfg.backend = "gpu".into();
    let Err(e) = Trainer::new(cfg, &data, serde_json::Value::Null) else {
        panic!("an unknown backend is refused");
    };
    assert!(e.to_string().contains("backend must be"), "{e}");
}

#[test]
fn fourier_observation_features_widen_the_condition_and_survive_save_and_load() {
    use ipso_policy::features::ObsFeatures;
    let data = bimodal(20, 0);
    let mut cfg = tiny_config(3);
    cfg.obs_features = ObsFeatures { fourier_octaves: 3 };
    let tmp = scratch("features");
    let mut t = Trainer::new(cfg, &data, serde_json::Value::Null).unwrap();
    run_training(&mut t, &opts(&tmp, None, false)).unwrap();
    let p = DiffusionPolicy::load(&tmp.join("policy")).unwrap();
    // One step of 2 values, each with 3 octaves of sin and cos: 2 × 7.
    assert_eq!(p.cond_dim(), 14);
    assert_eq!(p.meta.obs_features, ObsFeatures { fourier_octaves: 3 });
    let obs = [0.0f32, 0.0];
    let cond = p.normalize_obs(&obs).unwrap();
    let mut norm = obs.to_vec();
    p.meta.obs_normalizer.normalize(&mut norm);
    assert_eq!(cond, p.meta.obs_features.encode(&norm, 2));
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    assert_eq!(p.sample(&obs, 2, &mut rng).unwrap().len(), 2 * H * 2);
    // Histories come in the raw width (2 per step), not the feature width.
    assert!(p.normalize_obs(&[0.0; 3]).is_err());
    assert_eq!(p.normalize_obs(&[0.0; 4]).unwrap().len(), 28);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn warm_start_begins_from_the_policy_weights_and_refuses_another_network() {
    let data = bimodal(20, 0);
    let cfg = tiny_config(3);
    let tmp = scratch("warm");
    let mut t = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    run_training(&mut t, &opts(&tmp.join("first"), None, false)).unwrap();
    let first = tmp.join("first/policy");
    let saved = DiffusionPolicy::load(&first).unwrap();

    let fresh = Trainer::new(cfg.clone(), &data, serde_json::Value::Null).unwrap();
    let mut warm_cfg = cfg.clone();
    warm_cfg.init_from = Some(first.display().to_string());
    let warm = Trainer::new(warm_cfg.clone(), &data, serde_json::Value::Null).unwrap();
    assert_eq!(warm.step(), 0, "a warm start is a new run");
    // Its weights are the saved (EMA) weights, not a fresh initialisation.
    let x = vec![0.1f32; H * 2];
    let c = vec![0.0f32; 2];
    let want = saved.predict_noise(&x, &[5.0], &c);
    let got = warm.ema_policy().unwrap().predict_noise(&x, &[5.0], &c);
    let worst = want
        .iter()
        .zip(&got)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst <= 1e-6, "warm-started noise differs by {worst}");
    let fresh_out = fresh.ema_policy().unwrap().predict_noise(&x, &[5.0], &c);
    assert!(
        fresh_out
            .iter()
            .zip(&want)
            .any(|(a, b)| (a - b).abs() > 1e-3),
        "the saved policy must differ from a fresh initialisation for this test to mean anything"
    );

    // Another network, or a missing directory, is refused with a message naming init_from.
    let mut other = warm_cfg.clone();
    other.network.down_dims = vec![8, 8];
    let mut missing = cfg;
    missing.init_from = Some(tmp.join("nowhere").display().to_string());
    for bad in [other, missing] {
        let Err(e) = Trainer::new(bad, &data, serde_json::Value::Null) else {
            panic!("a bad warm start is refused");
        };
        assert!(e.to_string().contains("init_from"), "{e}");
    }
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn observation_noise_jitters_only_the_training_batches_and_is_checked() {
    // The bimodal task with observations that vary (a constant one normalises to a constant,
    // jitter or not).
    let mut data = bimodal(20, 0);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    data.obs
        .iter_mut()
        .for_each(|v| *v = rng.random_range(-5.0..5.0));
    let clean_cfg = tiny_config(4);
    let noisy_cfg = TrainConfig {
        obs_noise: 0.5,
        ..clean_cfg.clone()
    };
    let mut clean = Trainer::new(clean_cfg.clone(), &data, serde_json::Value::Null).unwrap();
    let mut noisy = Trainer::new(noisy_cfg.clone(), &data, serde_json::Value::Null).unwrap();
    // Validation windows stay clean: same weights, same validation loss.
    let (vc, vn) = (clean.val_loss().unwrap(), noisy.val_loss().unwrap());
    assert_eq!(vc.to_bits(), vn.to_bits());
    // Training batches differ: two steps (the warm-up's first has learning rate 0) move the
    // weights differently.
    for _ in 0..2 {
        clean.train_step().unwrap();
        noisy.train_step().unwrap();
    }
    let differ = clean
        .raw_params()
        .iter()
        .flatten()
        .zip(noisy.raw_params().iter().flatten())
        .any(|(a, b)| a != b);
    assert!(differ, "obs_noise = 0.5 left the training step unchanged");

    // Written only when set (so older runs' provenance is unchanged), and read back.
    let text = serde_json::to_string(&clean_cfg).unwrap();
    assert!(!text.contains("obs_noise"), "{text}");
    let back: TrainConfig =
        serde_json::from_str(&serde_json::to_string(&noisy_cfg).unwrap()).unwrap();
    assert_eq!(back.obs_noise, 0.5);
    // A negative or non-finite deviation is refused with a message naming it.
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        let cfg = TrainConfig {
            obs_noise: bad,
            ..clean_cfg.clone()
        };
        let err = Trainer::new(cfg, &data, serde_json::Value::Null)
            .err()
            .expect("refused");
        assert!(err.to_string().contains("obs_noise"), "{err}");
    }
}
