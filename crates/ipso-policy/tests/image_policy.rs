//! The image policy: ∂L/∂(global condition) of the fast backward pass against central
//! differences (and a perturbed gradient that fails it), a tiny image policy whose training
//! loss falls, its save/load round trip (weights under LeRobot's encoder names), the
//! resumable checkpoint, and clear errors for frames of the wrong size.

mod common;

use burn::tensor::Device;
use common::max_err;
use ipso_data::episodes::Episodes;
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::fast::FastUnet;
use ipso_policy::train::{
    ImageNetConfig, NetworkConfig, OptimConfig, TrainConfig, Trainer, param_values,
};
use ipso_policy::unet::{ConditionalUnet1d, reset_parameters};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const HWC: [usize; 3] = [24, 24, 3];

#[test]
fn dloss_dcond_matches_central_differences() {
    let cfg = UnetConfig {
        action_dim: 2,
        horizon: 8,
        cond_dim: 6,
        down_dims: vec![8, 16],
        kernel_size: 3,
        n_groups: 4,
        step_embed_dim: 8,
    };
    let model = reset_parameters(ConditionalUnet1d::new(&cfg, &Device::flex()), 3);
    let net = FastUnet::from_param_values(&cfg, &param_values(&model)).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let n = 3;
    let per = cfg.horizon * cfg.action_dim;
    let mut draw = |k: usize| -> Vec<f32> { (0..k).map(|_| rng.random_range(-1.0..1.0)).collect() };
    let (x, cond, noise) = (draw(n * per), draw(n * cfg.cond_dim), draw(n * per));
    let t = vec![3.0, 40.0, 97.0];
    let (_, _, dcond) = net.loss_grads_and_dcond(&x, &t, &cond, &noise).unwrap();
    assert_eq!(dcond.len(), cond.len());
    let loss = |c: &[f32]| net.loss_and_grads(&x, &t, c, &noise).unwrap().0 as f64;
    let h = 1e-2f32;
    let numeric: Vec<f64> = (0..cond.len())
        .map(|i| {
            let (mut up, mut down) = (cond.clone(), cond.clone());
            up[i] += h;
            down[i] -= h;
            (loss(&up) - loss(&down)) / (2.0 * h as f64)
        })
        .collect();
    let scale = numeric.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let err = |g: &[f32]| {
        g.iter()
            .zip(&numeric)
            .fold(0.0f64, |m, (a, b)| m.max((*a as f64 - b).abs()))
    };
    let e = err(&dcond);
    eprintln!("max |dL/dcond - central difference| = {e:.3e} (largest {scale:.3e})");
    assert!(scale > 1e-4, "the condition has no effect: {scale}");
    assert!(e < 0.005 * scale, "error {e} vs scale {scale}");
    let mut wrong = dcond.clone();
    wrong[4] += 0.05 * scale as f32;
    assert!(err(&wrong) > 0.005 * scale, "a perturbed gradient passes");
}

/// Two episodes observing a 2-D state whose frames show a bright square at the state.
fn data() -> (Episodes, Vec<u8>) {
    let (mut obs, mut actions, mut frames) = (Vec::new(), Vec::new(), Vec::new());
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let lens = [30usize, 26];
    for &len in &lens {
        let (mut px, mut py) = (
            rng.random_range(4.0..20.0f32),
            rng.random_range(4.0..20.0f32),
        );
        for _ in 0..len {
            let (dx, dy) = (
                rng.random_range(-1.0..1.0f32),
                rng.random_range(-1.0..1.0f32),
            );
            obs.extend([px, py]);
            actions.extend([px + 2.0 * dx, py + 2.0 * dy]);
            for y in 0..HWC[0] {
                for x in 0..HWC[1] {
                    let near = (x as f32 - px).abs() < 3.0 && (y as f32 - py).abs() < 3.0;
                    let v = if near { 230u8 } else { 20 };
                    frames.extend([v, v / 2, 255 - v]);
                }
            }
            px = (px + dx).clamp(2.0, 21.0);
            py = (py + dy).clamp(2.0, 21.0);
        }
    }
    let ends = vec![lens[0], lens[0] + lens[1]];
    (Episodes::new(2, 2, obs, actions, ends).unwrap(), frames)
}

fn tiny_config(steps: usize) -> TrainConfig {
    TrainConfig {
        horizon: 8,
        obs_steps: 2,
        action_steps: 4,
        network: NetworkConfig {
            down_dims: vec![16, 32],
            kernel_size: 3,
            n_groups: 4,
            step_embed_dim: 16,
        },
        optim: OptimConfig {
            lr: 1e-3,
            warmup_steps: 2,
            ..OptimConfig::default()
        },
        steps,
        batch_size: 8,
        val_fraction: 0.0,
        val_every: 0,
        checkpoint_every: 0,
        image: Some(ImageNetConfig {
            crop: 20,
            widths: [16, 16, 32, 32],
            keypoints: 4,
        }),
        ..TrainConfig::default()
    }
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-img-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Frames of `b` histories in [0, 1], CHW, from the data's first steps.
fn frames_chw(frames: &[u8], steps: &[usize]) -> Vec<f32> {
    let (h, w, c) = (HWC[0], HWC[1], HWC[2]);
    let mut out = Vec::new();
    for &s in steps {
        let f = &frames[s * h * w * c..(s + 1) * h * w * c];
        for ch in 0..c {
            out.extend((0..h * w).map(|i| f[i * c + ch] as f32 / 255.0));
        }
    }
    out
}

#[test]
fn a_tiny_image_policy_trains_saves_loads_and_resumes() {
    let (eps, frames) = data();
    let steps = 40;
    let mut tr = Trainer::new_image(
        tiny_config(steps),
        &eps,
        &frames,
        HWC,
        serde_json::json!({}),
    )
    .unwrap();
    let losses: Vec<f32> = (0..steps).map(|_| tr.train_step().unwrap()).collect();
    let head: f32 = losses[..8].iter().sum::<f32>() / 8.0;
    let tail: f32 = losses[steps - 8..].iter().sum::<f32>() / 8.0;
    eprintln!("image policy loss: first 8 steps {head:.4}, last 8 {tail:.4}");
    assert!(tail < 0.8 * head, "loss did not fall: {head} -> {tail}");

    // Save / load: same conditions, same samples; the encoder under LeRobot's names.
    let policy = tr.ema_policy().unwrap();
    let dir = scratch("policy");
    policy.save(&dir).unwrap();
    let text = std::fs::read_to_string(dir.join("policy.json")).unwrap();
    assert!(
        text.contains("\"image\"") && text.contains("\"keypoints\": 4"),
        "{text}"
    );
    let names = ipso_policy::weights::read_weights(&dir).unwrap();
    assert!(names.contains_key("diffusion.rgb_encoder.backbone.0.weight"));
    assert!(names.contains_key("diffusion.rgb_encoder.pool.pos_grid"));
    let back = DiffusionPolicy::load(&dir).unwrap();
    assert_eq!(back.image_obs(), policy.image_obs());
    let states = [5.0f32, 6.0, 5.5, 6.5, 10.0, 12.0, 11.0, 12.5];
    let images = frames_chw(&frames, &[0, 1, 30, 31]);
    let c0 = policy.condition_with_images(&states, &images).unwrap();
    assert_eq!(c0, back.condition_with_images(&states, &images).unwrap());
    assert_eq!(c0.len(), 2 * policy.cond_dim());
    let draw = |p: &DiffusionPolicy| {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        p.sample_with_images(&states, &images, 3, &mut rng).unwrap()
    };
    let s0 = draw(&policy);
    assert_eq!(s0.len(), 2 * 3 * policy.horizon() * policy.action_dim());
    assert_eq!(s0, draw(&back));

    // Wrong inputs are errors that say what was expected.
    let e = policy
        .condition_with_images(&states, &images[..images.len() - 24 * 24])
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 channels x 24 x 24 pixels"), "{e}");
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let e = policy.sample(&states, 1, &mut rng).unwrap_err().to_string();
    assert!(e.contains("sample_with_images"), "{e}");
    let mut nan = images.clone();
    nan[7] = f32::NAN;
    assert!(policy.condition_with_images(&states, &nan).is_err());

    // A checkpoint resumes to the same next step.
    let ck = scratch("ckpt");
    tr.save_checkpoint(&ck).unwrap();
    let next = tr.train_step().unwrap();
    let mut again = Trainer::new_image(
        tiny_config(steps),
        &eps,
        &frames,
        HWC,
        serde_json::json!({}),
    )
    .unwrap();
    again.load_checkpoint(&ck).unwrap();
    assert_eq!(again.step(), steps);
    assert_eq!(again.train_step().unwrap(), next);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&ck);
}

#[test]
fn image_runs_need_frames_of_the_right_size() {
    let (eps, frames) = data();
    let e = Trainer::new(tiny_config(5), &eps, serde_json::json!({}))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("needs the frames"), "{e}");
    let short = &frames[..frames.len() - 3];
    let e = Trainer::new_image(tiny_config(5), &eps, short, HWC, serde_json::json!({}))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("frame bytes"), "{e}");
}

#[test]
fn a_warm_start_carries_the_encoder_and_its_normalisation_unless_told() {
    let (eps, frames) = data();
    let mut first =
        Trainer::new_image(tiny_config(6), &eps, &frames, HWC, serde_json::json!({})).unwrap();
    for _ in 0..6 {
        first.train_step().unwrap();
    }
    let dir = scratch("warm-first");
    first.ema_policy().unwrap().save(&dir).unwrap();
    let saved = DiffusionPolicy::load(&dir).unwrap();
    let states = [5.0f32, 6.0, 5.5, 6.5];
    let images = frames_chw(&frames, &[0, 1]);
    let want = saved.condition_with_images(&states, &images).unwrap();

    // Darker frames fit another normalisation: a warm start keeps the saved one.
    let dark: Vec<u8> = frames.iter().map(|v| v / 2).collect();
    let mut cfg = tiny_config(6);
    cfg.seed = 9;
    let fresh = Trainer::new_image(cfg.clone(), &eps, &dark, HWC, serde_json::json!({})).unwrap();
    let fresh = fresh.ema_policy().unwrap();
    cfg.init_from = Some(dir.display().to_string());
    let warm = Trainer::new_image(cfg.clone(), &eps, &dark, HWC, serde_json::json!({})).unwrap();
    let warm = warm.ema_policy().unwrap();
    assert_eq!(warm.image_obs(), saved.image_obs());
    assert_ne!(
        fresh.image_obs(),
        saved.image_obs(),
        "the dark frames' norm must differ"
    );
    let got = warm.condition_with_images(&states, &images).unwrap();
    let e = max_err(&got, &want);
    assert!(e <= 1e-6, "warm-started condition differs by {e}");
    let fresh_cond = fresh.condition_with_images(&states, &images).unwrap();
    assert!(
        max_err(&fresh_cond, &want) > 1e-3,
        "a fresh encoder must differ"
    );

    // init_encoder = false: the saved U-Net with the fresh (seeded) encoder and norm.
    cfg.init_encoder = false;
    let unet_only = Trainer::new_image(cfg.clone(), &eps, &dark, HWC, serde_json::json!({}))
        .unwrap()
        .ema_policy()
        .unwrap();
    assert_eq!(unet_only.image_obs(), fresh.image_obs());
    let cond = unet_only.condition_with_images(&states, &images).unwrap();
    assert_eq!(cond, fresh_cond);
    let x = vec![0.1f32; 8 * 2];
    let c = &cond[..saved.cond_dim()];
    let e = max_err(
        &unet_only.predict_noise(&x, &[5.0], c),
        &saved.predict_noise(&x, &[5.0], c),
    );
    assert!(
        e <= 1e-6,
        "the U-Net-only warm start's U-Net differs by {e}"
    );

    // A stray init_encoder = false, or an encoder of other sizes, is refused by name.
    let mut stray = tiny_config(6);
    stray.init_encoder = false;
    let mut other = tiny_config(6);
    other.init_from = cfg.init_from.clone();
    other.image.as_mut().unwrap().widths = [16, 16, 16, 32];
    for (bad, name) in [(stray, "init_encoder"), (other, "image encoder")] {
        let Err(e) = Trainer::new_image(bad, &eps, &frames, HWC, serde_json::json!({})) else {
            panic!("{name}: a bad warm start is refused");
        };
        assert!(e.to_string().contains(name), "{e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
