//! The image encoder, the global condition and the U-Net against LeRobot 0.4.4's outputs for
//! the tiny image checkpoint in `../shared/fixtures/lerobot_image_tiny` (46 MB, read in place).

mod common;

use common::max_err;

use std::collections::BTreeMap;
use std::path::PathBuf;

use ipso_policy::config::UnetConfig;
use ipso_policy::fast::FastUnet;
use ipso_policy::tensors::{ShapedData, read_tensor_file};
use ipso_policy::vision::{
    CondLayout, EncoderConfig, RGB_ENCODER_PREFIX, RgbEncoder, VisionError,
    rgb_encoder_from_tensors,
};

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/fixtures/lerobot_image_tiny"
    ))
    .join(name)
}

/// The fixture's sizes, read from its `config.json`.
fn encoder_config() -> EncoderConfig {
    let text = std::fs::read_to_string(fixture("config.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let img = &v["input_features"]["observation.image"]["shape"];
    let crop = &v["crop_shape"];
    let u = |x: &serde_json::Value| x.as_u64().unwrap() as usize;
    assert_eq!(v["vision_backbone"], "resnet18");
    assert_eq!(v["use_group_norm"], true);
    EncoderConfig {
        channels: u(&img[0]),
        image_h: u(&img[1]),
        image_w: u(&img[2]),
        crop_h: u(&crop[0]),
        crop_w: u(&crop[1]),
        widths: [64, 128, 256, 512],
        keypoints: u(&v["spatial_softmax_num_keypoints"]),
    }
}

fn unet_config(cond_dim: usize) -> UnetConfig {
    UnetConfig {
        action_dim: 2,
        horizon: 16,
        cond_dim,
        down_dims: vec![16, 32, 64],
        kernel_size: 5,
        n_groups: 8,
        step_embed_dim: 32,
    }
}

fn load() -> (BTreeMap<String, ShapedData>, BTreeMap<String, ShapedData>) {
    let model = read_tensor_file(&fixture("model.safetensors")).unwrap();
    let io = read_tensor_file(&fixture("image_io.safetensors")).unwrap();
    (model, io)
}

#[test]
#[ignore = "reads the 46 MB LeRobot image fixture from ../shared; .ci/run runs it"]
fn encoder_condition_and_unet_match_lerobot() {
    let (model, io) = load();
    let cfg = encoder_config();
    assert_eq!(cfg, EncoderConfig::resnet18());
    let enc = rgb_encoder_from_tensors(&cfg, &model, RGB_ENCODER_PREFIX).unwrap();
    let (ishape, images) = &io["images"];
    assert_eq!(ishape, &vec![2, 2, 3, 96, 96]);
    let frames = ishape[0] * ishape[1];
    let feats = enc.forward(images, [frames, 3, 96, 96]).unwrap();
    let (fshape, want_f) = &io["encoder_features"];
    assert_eq!(fshape, &vec![4, 64]);
    let e_feat = max_err(&feats, want_f);
    println!("encoder_features (4, 64): max abs error {e_feat:e}");

    let layout = CondLayout {
        obs_steps: 2,
        state_dim: 2,
        feature_dim: cfg.feature_dim(),
    };
    let (_, states) = &io["states"];
    let cond = layout.compose(states, &feats, 2).unwrap();
    let (cshape, want_c) = &io["global_cond"];
    assert_eq!(cshape, &vec![2, layout.cond_dim()]);
    let e_cond = max_err(&cond, want_c);
    println!("global_cond (2, 132): max abs error {e_cond:e}");

    let unet = FastUnet::from_safetensors_file(
        &unet_config(layout.cond_dim()),
        fixture("model.safetensors"),
    )
    .unwrap();
    let (_, sample) = &io["sample"];
    let (_, t) = &io["timestep"];
    assert_eq!(t, &vec![0.0, 57.0]);
    let (_, want_out) = &io["output"];
    let out = unet.forward(sample, t, &cond).unwrap();
    let e_out = max_err(&out, want_out);
    println!("U-Net output (2, 16, 2) at t = 0, 57 from our condition: max abs error {e_out:e}");
    let out_c = unet.forward(sample, t, want_c).unwrap();
    let e_out_c = max_err(&out_c, want_out);
    println!("U-Net output from LeRobot's condition: max abs error {e_out_c:e}");
    for (what, e) in [
        ("features", e_feat),
        ("cond", e_cond),
        ("unet", e_out),
        ("unet (their cond)", e_out_c),
    ] {
        assert!(e <= 1e-4, "{what}: max abs error {e}");
    }

    // The same frames one at a time and with the batch split differently agree exactly.
    let one = enc.forward(&images[..3 * 96 * 96], [1, 3, 96, 96]).unwrap();
    assert_eq!(&one[..], &feats[..64]);
}

#[test]
#[ignore = "reads the 46 MB LeRobot image fixture from ../shared; .ci/run runs it"]
fn encoder_tensors_round_trip_and_bad_tensors_are_named() {
    let (model, io) = load();
    let cfg = EncoderConfig::resnet18();
    let enc = rgb_encoder_from_tensors(&cfg, &model, RGB_ENCODER_PREFIX).unwrap();
    // Every encoder tensor of the file is read and exported unchanged under LeRobot's name.
    let named = enc.named_tensors(RGB_ENCODER_PREFIX);
    let in_file = model
        .keys()
        .filter(|k| k.starts_with(RGB_ENCODER_PREFIX))
        .count();
    assert_eq!(named.len(), in_file);
    for t in &named {
        let (shape, data) = &model[&t.name];
        assert_eq!((&t.shape, &t.data), (shape, data), "{}", t.name);
    }
    let again = RgbEncoder::from_tensors(&cfg, "", |n| {
        named
            .iter()
            .find(|t| t.name == format!("{RGB_ENCODER_PREFIX}{n}"))
            .map(|t| (t.shape.clone(), t.data.clone()))
    })
    .unwrap();
    let (_, images) = &io["images"];
    let a = enc.forward(images, [4, 3, 96, 96]).unwrap();
    let b = again.forward(images, [4, 3, 96, 96]).unwrap();
    assert_eq!(a, b);

    // Missing, misshapen and NaN image tensors are errors naming the tensor.
    let name = format!("{RGB_ENCODER_PREFIX}backbone.6.0.downsample.1.weight");
    let mut m = model.clone();
    m.remove(&name);
    let e = rgb_encoder_from_tensors(&cfg, &m, RGB_ENCODER_PREFIX)
        .err()
        .unwrap();
    assert!(
        matches!(&e, VisionError::Missing { name: n, .. } if n == &name),
        "{e}"
    );
    assert!(e.to_string().contains(&name));
    let mut m = model.clone();
    let conv = format!("{RGB_ENCODER_PREFIX}backbone.7.1.conv2.weight");
    m.insert(conv.clone(), (vec![512, 512, 1, 9], model[&conv].1.clone()));
    let e = rgb_encoder_from_tensors(&cfg, &m, RGB_ENCODER_PREFIX)
        .err()
        .unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains(&conv) && msg.contains("[512, 512, 1, 9]") && msg.contains("[512, 512, 3, 3]"),
        "{msg}"
    );
    let mut m = model;
    let grid = format!("{RGB_ENCODER_PREFIX}pool.pos_grid");
    m.get_mut(&grid).unwrap().1[3] = f32::NAN;
    let e = rgb_encoder_from_tensors(&cfg, &m, RGB_ENCODER_PREFIX)
        .err()
        .unwrap();
    assert!(
        matches!(&e, VisionError::BadValues { name: n, .. } if n == &grid),
        "{e}"
    );
    println!("{e}");
}
