//! LeRobot export of an image policy: a random ResNet-18 image policy written in LeRobot
//! 0.4's layout (config with `observation.image` (3, 96, 96), crop and keypoints; encoder
//! tensors under `diffusion.rgb_encoder.`; image statistics (C, 1, 1)) imports back to the
//! same policy bit for bit; encoders LeRobot cannot describe are refused.

mod common;

use common::random_image_policy;
use ipso_policy::DiffusionPolicy;
use ipso_policy::lerobot::{export_lerobot, import_lerobot};
use ipso_policy::obs::{Frames, ObsHistory};
use ipso_policy::tensors::read_tensor_file;
use ipso_policy::vision::EncoderConfig;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-lerobot-img-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Two histories of two steps: agent positions and random frames in [0, 1].
fn observation() -> (Vec<f32>, Vec<f32>) {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let states = vec![100.0, 200.0, 110.0, 205.0, 400.0, 90.0, 395.0, 95.0];
    let frames = (0..2 * 2 * 3 * 96 * 96)
        .map(|_| rng.random_range(0.0..1.0f32))
        .collect();
    (states, frames)
}

fn sample(p: &DiffusionPolicy, obs: &ObsHistory<'_>) -> Vec<f32> {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    p.sample_obs(obs, 3, &mut rng).unwrap()
}

#[test]
fn an_exported_image_policy_imports_to_the_same_outputs() {
    let policy = random_image_policy(EncoderConfig::resnet18(), 3);
    let dir = scratch("roundtrip");
    let layout = export_lerobot(&policy, &dir, None).unwrap();
    assert_eq!((layout.state, layout.env), (2, 0));

    let cfg: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("config.json")).unwrap()).unwrap();
    let image = &cfg["input_features"]["observation.image"];
    assert_eq!(image["type"], "VISUAL");
    assert_eq!(image["shape"], serde_json::json!([3, 96, 96]));
    assert_eq!(
        cfg["input_features"]["observation.state"]["shape"],
        serde_json::json!([2])
    );
    assert_eq!(cfg["crop_shape"], serde_json::json!([84, 84]));
    assert_eq!(cfg["spatial_softmax_num_keypoints"], 32);
    assert_eq!(cfg["vision_backbone"], "resnet18");
    assert_eq!(cfg["use_group_norm"], true);
    assert_eq!(cfg["normalization_mapping"]["VISUAL"], "MEAN_STD");

    let model = read_tensor_file(&dir.join("model.safetensors")).unwrap();
    let (shape, _) = &model["diffusion.rgb_encoder.backbone.0.weight"];
    assert_eq!(shape, &vec![64, 3, 7, 7]);
    assert!(model.contains_key("diffusion.rgb_encoder.pool.pos_grid"));
    let stats =
        read_tensor_file(&dir.join("policy_preprocessor_step_3_normalizer_processor.safetensors"))
            .unwrap();
    let (shape, mean) = &stats["observation.image.mean"];
    assert_eq!(
        shape,
        &vec![3, 1, 1],
        "image statistics broadcast over (C, H, W)"
    );
    assert_eq!(mean, &policy.image_obs().unwrap().norm.mean);

    let (back, _) = import_lerobot(&dir).unwrap();
    assert_eq!(back.image_obs(), policy.image_obs());
    assert_eq!(back.meta.obs_normalizer, policy.meta.obs_normalizer);
    assert_eq!(back.meta.action_normalizer, policy.meta.action_normalizer);
    let (states, frames) = observation();
    let obs = ObsHistory::with_frames(
        &states,
        Frames {
            chw: [3, 96, 96],
            data: &frames,
        },
    );
    let (c0, c1) = (
        policy.condition(&obs).unwrap(),
        back.condition(&obs).unwrap(),
    );
    assert_eq!(c0.len(), 2 * policy.cond_dim());
    assert_eq!(c0, c1, "the same condition bit for bit");
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let per = policy.horizon() * policy.action_dim();
    let x: Vec<f32> = (0..2 * per).map(|_| rng.random_range(-1.0..1.0)).collect();
    let t = [3.0, 61.0];
    assert_eq!(
        policy.predict_noise(&x, &t, &c0),
        back.predict_noise(&x, &t, &c1),
        "the same U-Net output"
    );
    let s0 = sample(&policy, &obs);
    assert_eq!(s0.len(), 2 * 3 * per);
    assert_eq!(s0, sample(&back, &obs), "the same sampled actions");
    // The frames matter: other frames, other actions.
    let other: Vec<f32> = frames.iter().map(|v| 1.0 - v).collect();
    let moved = ObsHistory::with_frames(
        &states,
        Frames {
            chw: [3, 96, 96],
            data: &other,
        },
    );
    assert_ne!(back.condition(&moved).unwrap(), c1);

    // What ipso's encoder is not is refused on import, by name.
    let cfg_path = dir.join("config.json");
    let body = std::fs::read_to_string(&cfg_path).unwrap();
    for (edit, want, said) in [
        (
            r#""use_group_norm": true"#,
            r#""use_group_norm": false"#,
            "use_group_norm = false",
        ),
        (
            r#""vision_backbone": "resnet18""#,
            r#""vision_backbone": "resnet34""#,
            "vision_backbone `resnet34`",
        ),
        (
            r#""crop_shape": ["#,
            r#""crop_shape": [3, "#,
            "`crop_shape` must be null or [height, width]",
        ),
    ] {
        assert!(body.contains(edit), "{edit}");
        std::fs::write(&cfg_path, body.replacen(edit, want, 1)).unwrap();
        let e = import_lerobot(&dir).unwrap_err().to_string();
        assert!(e.contains(said), "{want}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Tensor names and shapes in a safetensors file's header.
fn header(path: &std::path::Path) -> std::collections::BTreeMap<String, serde_json::Value> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).unwrap();
    let mut n = [0u8; 8];
    f.read_exact(&mut n).unwrap();
    let mut h = vec![0u8; u64::from_le_bytes(n) as usize];
    f.read_exact(&mut h).unwrap();
    let v: serde_json::Value = serde_json::from_slice(&h).unwrap();
    v.as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| k.starts_with("diffusion.rgb_encoder."))
        .map(|(k, t)| (k.clone(), t["shape"].clone()))
        .collect()
}

#[test]
#[ignore = "reads the LeRobot image fixture from ../shared; .ci/run runs it"]
fn the_exported_encoder_has_lerobots_tensor_names_and_shapes() {
    let fixture = std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/lerobot_image_tiny/model.safetensors"
    ));
    let policy = random_image_policy(EncoderConfig::resnet18(), 5);
    let dir = scratch("names");
    export_lerobot(&policy, &dir, None).unwrap();
    let ours = header(&dir.join("model.safetensors"));
    assert_eq!(ours.len(), 65, "ResNet-18 encoder tensors");
    assert_eq!(ours, header(fixture));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn image_policies_lerobot_cannot_describe_are_refused() {
    let narrow = EncoderConfig {
        widths: [16, 16, 32, 32],
        keypoints: 4,
        ..EncoderConfig::resnet18()
    };
    let policy = random_image_policy(narrow, 1);
    let dir = scratch("refused");
    let e = export_lerobot(&policy, &dir, None).unwrap_err().to_string();
    assert!(
        e.contains("resnet18") && e.contains("[16, 16, 32, 32]"),
        "{e}"
    );
    let e = export_lerobot(&policy, &dir, Some(1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("whole 2-value state"), "{e}");
    assert!(!dir.join("config.json").exists());
}
