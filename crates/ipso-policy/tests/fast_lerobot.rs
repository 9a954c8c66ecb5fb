//! The fast U-Net against a tiny LeRobot checkpoint and the outputs LeRobot computed for it,
//! plus load errors and batch consistency.

use std::path::PathBuf;

use ipso_policy::config::UnetConfig;
use ipso_policy::fast::{FastError, FastUnet};
use safetensors::SafeTensors;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/lerobot_tiny")
        .join(name)
}

/// The U-Net sizes from LeRobot's `config.json`.
fn config() -> UnetConfig {
    let text = std::fs::read_to_string(fixture("config.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let dim = |f: &str| v["input_features"][f]["shape"][0].as_u64().unwrap() as usize;
    let n_obs = v["n_obs_steps"].as_u64().unwrap() as usize;
    UnetConfig {
        action_dim: v["output_features"]["action"]["shape"][0].as_u64().unwrap() as usize,
        horizon: v["horizon"].as_u64().unwrap() as usize,
        cond_dim: n_obs * (dim("observation.state") + dim("observation.environment_state")),
        down_dims: v["down_dims"]
            .as_array()
            .unwrap()
            .iter()
            .map(|d| d.as_u64().unwrap() as usize)
            .collect(),
        kernel_size: v["kernel_size"].as_u64().unwrap() as usize,
        n_groups: v["n_groups"].as_u64().unwrap() as usize,
        step_embed_dim: v["diffusion_step_embed_dim"].as_u64().unwrap() as usize,
    }
}

fn f32s(st: &SafeTensors<'_>, name: &str) -> Vec<f32> {
    let t = st.tensor(name).unwrap();
    t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

/// All tensors of the checkpoint, for building with altered sets.
fn tensors() -> Vec<(String, Vec<usize>, Vec<f32>)> {
    let bytes = std::fs::read(fixture("model.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    st.names()
        .into_iter()
        .map(|n| {
            (
                n.to_string(),
                st.tensor(n).unwrap().shape().to_vec(),
                f32s(&st, n),
            )
        })
        .collect()
}

fn build(cfg: &UnetConfig, all: &[(String, Vec<usize>, Vec<f32>)]) -> Result<FastUnet, FastError> {
    FastUnet::from_tensors(cfg, |name| {
        all.iter()
            .find(|(n, _, _)| n == name)
            .map(|(_, s, d)| (s.clone(), d.clone()))
    })
}

#[test]
fn matches_lerobot_outputs() {
    let cfg = config();
    assert_eq!(cfg.cond_dim, 40);
    let net = FastUnet::from_safetensors_file(&cfg, fixture("model.safetensors")).unwrap();
    let bytes = std::fs::read(fixture("unet_io.safetensors")).unwrap();
    let io = SafeTensors::deserialize(&bytes).unwrap();
    let ts = io.tensor("timestep").unwrap();
    let timesteps: Vec<f32> = ts
        .data()
        .chunks_exact(8)
        .map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f32)
        .collect();
    let sample = f32s(&io, "sample");
    let cond = f32s(&io, "global_cond");
    let want = f32s(&io, "output");
    assert_eq!(timesteps.len(), 4);
    let got = net.forward(&sample, &timesteps, &cond).unwrap();
    let err = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    let scale = want.iter().map(|v| v.abs()).fold(0.0f32, f32::max);
    println!("max abs error {err:e} (max |output| {scale})");
    assert!(err <= 1e-5, "max abs error {err}");
}

#[test]
fn batched_equals_per_sample_and_shared() {
    let cfg = config();
    let net = FastUnet::from_safetensors_file(&cfg, fixture("model.safetensors")).unwrap();
    let per = cfg.horizon * cfg.action_dim;
    let nb = 20; // at least conv::GROUP_MIN: the batched pass runs position groups
    let mut state = 12345u64;
    let mut rnd = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let sample: Vec<f32> = (0..nb * per).map(|_| rnd()).collect();
    let cond: Vec<f32> = (0..nb * cfg.cond_dim).map(|_| rnd()).collect();
    let timesteps: Vec<f32> = (0..nb).map(|i| (i * 13 % 100) as f32).collect();
    let batched = net.forward(&sample, &timesteps, &cond).unwrap();
    for b in 0..nb {
        let one = net
            .forward(
                &sample[b * per..(b + 1) * per],
                &timesteps[b..b + 1],
                &cond[b * cfg.cond_dim..(b + 1) * cfg.cond_dim],
            )
            .unwrap();
        for (x, y) in one.iter().zip(&batched[b * per..(b + 1) * per]) {
            assert!((x - y).abs() <= 1e-6, "sample {b}: {x} vs {y}");
        }
    }
    // One shared (timestep, condition) for the whole batch.
    let c0 = &cond[..cfg.cond_dim];
    let shared = net.forward_shared(&sample, 40.0, c0).unwrap();
    let repeated: Vec<f32> = (0..nb).flat_map(|_| c0.iter().copied()).collect();
    let general = net.forward(&sample, &vec![40.0; nb], &repeated).unwrap();
    assert_eq!(shared, general);
}

#[test]
fn missing_tensor_is_named() {
    let cfg = config();
    let mut all = tensors();
    let victim = "diffusion.unet.mid_modules.1.conv2.block.0.weight";
    all.retain(|(n, _, _)| n != victim);
    match build(&cfg, &all) {
        Err(FastError::Missing { name, expected }) => {
            assert_eq!(name, victim);
            assert_eq!(expected, vec![64, 64, 5]);
        }
        Err(e) => panic!("wrong error {e}"),
        Ok(_) => panic!("built without {victim}"),
    }
}

#[test]
fn wrong_shape_names_both_shapes() {
    let cfg = config();
    let mut all = tensors();
    let victim = "diffusion.unet.up_modules.0.2.weight";
    for (n, s, _) in all.iter_mut() {
        if n == victim {
            *s = vec![32, 16, 8];
        }
    }
    let err = build(&cfg, &all).err().expect("a wrong shape must fail");
    let msg = err.to_string();
    assert!(
        msg.contains(victim) && msg.contains("[32, 16, 8]") && msg.contains("[32, 32, 4]"),
        "{msg}"
    );
    // A config that disagrees with the weights fails the same way, naming the first mismatch.
    let wide = UnetConfig {
        down_dims: vec![16, 32, 128],
        ..cfg.clone()
    };
    let err = FastUnet::from_safetensors_file(&wide, fixture("model.safetensors"))
        .err()
        .unwrap();
    assert!(matches!(err, FastError::Shape { .. }), "{err}");
    // Wrong input sizes are errors, not panics.
    let net = build(&cfg, &tensors()).unwrap();
    let err = net.forward(&[0.0; 31], &[1.0], &[0.0; 40]).err().unwrap();
    assert!(
        matches!(err, FastError::Input { what: "sample", .. }),
        "{err}"
    );
    let err = FastUnet::from_safetensors_file(&cfg, fixture("nope.safetensors"))
        .err()
        .unwrap();
    assert!(matches!(err, FastError::Io { .. }), "{err}");
}
