//! PushT from pixels through the binary: `ipso eval pusht` with a tiny random image policy
//! (saved with `DiffusionPolicy::save`, nothing trained) runs the policy and IPSO methods to
//! a results file, `ipso table pusht` runs every column with it, and an image policy whose
//! frames PushT does not render is refused by name.

mod common;

use burn::tensor::Device;
use common::{ipso_in, root, scratch};
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::image::ImageObs;
use ipso_policy::policy::PolicyMeta;
use ipso_policy::schedule::ScheduleConfig;
use ipso_policy::unet::{ConditionalUnet1d, reset_parameters};
use ipso_policy::vision::{EncoderConfig, ImageNorm, RgbEncoder};
use rand::SeedableRng;
use std::path::{Path, PathBuf};

/// Save a tiny random image policy observing `size` x `size` frames into `dir`: agent
/// (x, y) + frame per step, 2 steps, horizon 16, 8 executed, narrow encoder and U-Net.
fn tiny_image_policy(dir: &Path, size: usize) -> PathBuf {
    let encoder = EncoderConfig {
        channels: 3,
        image_h: size,
        image_w: size,
        crop_h: size - 12,
        crop_w: size - 12,
        widths: [16, 16, 32, 32],
        keypoints: 4,
    };
    let (obs_steps, state) = (2, 2);
    let unet = UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim: obs_steps * (state + encoder.feature_dim()),
        down_dims: vec![16, 32],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 16,
    };
    let pixels = MinMaxNormalizer {
        min: vec![0.0; 2],
        max: vec![512.0; 2],
    };
    let meta = PolicyMeta {
        unet: unet.clone(),
        schedule: ScheduleConfig {
            ddim_steps: 2,
            ..ScheduleConfig::default()
        },
        obs_dim: state,
        obs_steps,
        action_steps: 8,
        obs_normalizer: pixels.clone(),
        obs_features: Default::default(),
        action_normalizer: pixels,
        train_step: 0,
        provenance: serde_json::json!({"made_by": "cli_pixels test (random weights)"}),
    };
    let device = Device::flex();
    let net = reset_parameters(ConditionalUnet1d::new(&unet, &device), 1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let enc = RgbEncoder::random(&encoder, &mut rng).unwrap();
    let image = ImageObs {
        encoder,
        norm: ImageNorm {
            mean: vec![0.5, 0.45, 0.4],
            std: vec![0.25, 0.3, 0.2],
        },
    };
    let policy = DiffusionPolicy::new_image(meta, net, image, enc, device).unwrap();
    let out = dir.join(format!("image_policy_{size}"));
    policy.save(&out).unwrap();
    out
}

/// Run `ipso eval pusht` from the workspace root (the shipped planning models resolve there).
fn eval(policy: &Path, out: &Path, extra: &[&str]) -> (i32, String) {
    let base = [
        "eval",
        "pusht",
        "--policy",
        policy.to_str().unwrap(),
        "--trials",
        "1",
        "--jobs",
        "1",
        "--out",
        out.to_str().unwrap(),
    ];
    let (code, _, err) = ipso_in(Some(&root()), &[&base[..], extra].concat());
    (code, err)
}

/// The results file of a finished run: one JSON line per trial.
fn results(out: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(out.join("results.jsonl")).unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn eval_pusht_runs_an_image_policy_from_rendered_frames() {
    let dir = scratch("pixels");
    let policy = tiny_image_policy(&dir, 96);
    let text = std::fs::read_to_string(policy.join("policy.json")).unwrap();
    assert!(text.contains("\"image\""), "an image policy: {text}");

    let out = dir.join("policy_run");
    let (code, err) = eval(&policy, &out, &["--method", "policy"]);
    assert_eq!(code, 0, "{err}");
    let lines = results(&out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    let r = &lines[0];
    assert_eq!(r["method"], "policy");
    // A random policy does not finish: it runs to the step limit, 8 steps a replan.
    assert_eq!(r["steps"], 300, "{r}");
    assert_eq!(r["replans"], 38, "{r}");
    assert!(out.join("summary.json").is_file());

    // IPSO with a small search, an obstacle and the simulator as planning model: it plans
    // from the keypoints while the policy sees pixels.
    let out = dir.join("ipso_run");
    let (code, err) = eval(
        &policy,
        &out,
        &[
            "--method",
            "ipso",
            "--obstacles",
            "sampled",
            "--model",
            "oracle",
            "--set",
            "ipso.cem.population=8",
            "--set",
            "ipso.cem.elites=2",
            "--set",
            "ipso.cem.iterations=1",
            "--set",
            "ipso.proposals=4",
            "--set",
            "ipso.policy_samples=2",
        ],
    );
    assert_eq!(code, 0, "{err}");
    let lines = results(&out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert_eq!(lines[0]["method"], "ipso");
    // The seed-0 trial's first draw is predicted to touch the obstacle: CEM plans with the
    // image policy's condition at least once.
    assert!(
        lines[0]["planner_calls"].as_u64().unwrap() >= 1,
        "{lines:?}"
    );

    // The PushT table shares the evaluation: every column runs with the image policy.
    let table = dir.join("table");
    let small = [
        "--set",
        "ipso.cem.population=8",
        "--set",
        "ipso.cem.elites=2",
        "--set",
        "ipso.cem.iterations=1",
        "--set",
        "ipso.proposals=4",
        "--set",
        "ipso.policy_samples=2",
    ];
    let args = [
        &[
            "table",
            "pusht",
            "--policy",
            policy.to_str().unwrap(),
            "--trials",
            "1",
            "--jobs",
            "1",
            "--out",
            table.to_str().unwrap(),
        ][..],
        &small[..],
    ]
    .concat();
    let (code, _, err) = ipso_in(Some(&root()), &args);
    assert_eq!(code, 0, "{err}");
    let md = std::fs::read_to_string(table.join("table.md")).unwrap();
    assert!(
        md.contains("IPSO (keypoint model)") && md.contains("Guided"),
        "{md}"
    );
    assert_eq!(results(&table.join("s0/guided-full-sampled")).len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_image_policy_of_other_frames_is_refused_by_name() {
    let dir = scratch("pixels-size");
    let policy = tiny_image_policy(&dir, 64);
    let out = dir.join("run");
    let (code, err) = eval(&policy, &out, &["--method", "policy"]);
    assert_ne!(code, 0);
    assert!(
        err.contains("observes 3 x 64 x 64") && err.contains("PushT renders 3 x 96 x 96"),
        "{err}"
    );
    assert!(!out.join("results.jsonl").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
