//! The burn U-Net loads the tiny LeRobot checkpoint and reproduces its recorded outputs.

use burn::tensor::{Device, Tensor, TensorData};
use ipso_policy::config::UnetConfig;
use ipso_policy::tensors::read_tensor_file;
use ipso_policy::unet::{named_tensors, unet_from_tensors};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/lerobot_tiny")
        .join(name)
}

fn tiny_config() -> UnetConfig {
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

#[test]
fn burn_unet_matches_lerobot_outputs() {
    let device = Device::flex();
    let weights = read_tensor_file(&fixture("model.safetensors")).unwrap();
    let io = read_tensor_file(&fixture("unet_io.safetensors")).unwrap();
    let unet = unet_from_tensors(&tiny_config(), &weights, &device).unwrap();
    let (s_shape, sample) = io["sample"].clone();
    let (c_shape, cond) = io["global_cond"].clone();
    let (_, t) = io["timestep"].clone();
    let (_, want) = io["output"].clone();
    let x = Tensor::<3>::from_data(TensorData::new(sample, s_shape), &device);
    let c = Tensor::<2>::from_data(TensorData::new(cond, c_shape), &device);
    let got: Vec<f32> = unet.forward(x, &t, c).into_data().try_to_vec().unwrap();
    let err = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    println!("max abs error vs LeRobot: {err:e}");
    assert!(err <= 1e-5, "max abs error {err}");

    // Every tensor of the file is used and comes back unchanged.
    let exported = named_tensors(&unet);
    assert_eq!(exported.len(), weights.len());
    for t in exported {
        let (shape, data) = &weights[&t.name];
        assert_eq!(&t.shape, shape, "{}", t.name);
        assert_eq!(&t.data, data, "{}", t.name);
    }
}
