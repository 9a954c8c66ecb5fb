//! The committed seeds of the `policy_dir` and `safetensors` fuzz targets (`fuzz/corpus/`)
//! are inputs the loaders accept, so the fuzzer starts from the valid formats.
//! `IPSO_WRITE_FUZZ_SEEDS=1` (re)writes the policy seed: a tiny random policy, packed as the
//! target reads its input (4-byte length of `policy.json`, the JSON, the safetensors bytes).

use burn::tensor::Device;
use ipso_data::normalizer::MinMaxNormalizer;
use ipso_policy::DiffusionPolicy;
use ipso_policy::config::UnetConfig;
use ipso_policy::policy::PolicyMeta;
use ipso_policy::schedule::ScheduleConfig;
use ipso_policy::tensors::parse_tensors;
use ipso_policy::unet::ConditionalUnet1d;
use std::path::{Path, PathBuf};

/// A seed folder of the fuzz crate.
fn corpus(target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target)
}

/// The files of a seed folder, sorted.
fn seeds(target: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(corpus(target))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// Split a `policy_dir` input as the target does.
fn unpack(data: &[u8]) -> (&str, &[u8]) {
    let (len, rest) = data.split_first_chunk::<4>().unwrap();
    let n = (u32::from_le_bytes(*len) as usize).min(rest.len());
    let (json, weights) = rest.split_at(n);
    (std::str::from_utf8(json).unwrap(), weights)
}

/// A tiny random keypoint policy (2 actions, horizon 8, widths 8/16).
fn tiny_policy() -> DiffusionPolicy {
    let device = Device::flex();
    let unet = UnetConfig {
        action_dim: 2,
        horizon: 8,
        cond_dim: 8,
        down_dims: vec![8, 16],
        kernel_size: 3,
        n_groups: 4,
        step_embed_dim: 8,
    };
    let meta = PolicyMeta {
        unet: unet.clone(),
        schedule: ScheduleConfig::default(),
        obs_dim: 4,
        obs_steps: 2,
        action_steps: 4,
        obs_features: Default::default(),
        obs_normalizer: MinMaxNormalizer {
            min: vec![0.0; 4],
            max: vec![1.0; 4],
        },
        action_normalizer: MinMaxNormalizer {
            min: vec![-1.0; 2],
            max: vec![1.0; 2],
        },
        train_step: 0,
        provenance: serde_json::Value::Null,
    };
    DiffusionPolicy::new(meta, ConditionalUnet1d::new(&unet, &device), device).unwrap()
}

/// Pack a saved policy directory as one `policy_dir` input.
fn pack(dir: &Path) -> Vec<u8> {
    let json = std::fs::read(dir.join("policy.json")).unwrap();
    let weights = std::fs::read(dir.join("model.safetensors")).unwrap();
    let mut out = (json.len() as u32).to_le_bytes().to_vec();
    out.extend(json);
    out.extend(weights);
    out
}

#[test]
fn every_policy_seed_loads_and_samples() {
    if std::env::var_os("IPSO_WRITE_FUZZ_SEEDS").is_some() {
        let dir = std::env::temp_dir().join(format!("ipso-fuzz-seed-{}", std::process::id()));
        tiny_policy().save(&dir).unwrap();
        std::fs::write(corpus("policy_dir").join("tiny_policy.bin"), pack(&dir)).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
    }
    let all = seeds("policy_dir");
    assert!(!all.is_empty(), "no policy_dir seeds");
    for path in all {
        let data = std::fs::read(&path).unwrap();
        let (json, weights) = unpack(&data);
        let policy = DiffusionPolicy::from_bytes(json, weights)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let obs = vec![0.5f32; 8];
        let a = policy
            .sample(&obs, 1, &mut rand::rng())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(a.iter().all(|x| x.is_finite()));
    }
}

#[test]
fn a_policy_seed_with_a_wrong_width_is_refused_by_name() {
    let data = std::fs::read(corpus("policy_dir").join("tiny_policy.bin")).unwrap();
    let (json, weights) = unpack(&data);
    let wrong = json.replacen("\"step_embed_dim\": 8", "\"step_embed_dim\": 16", 1);
    assert_ne!(wrong, json, "the seed's JSON names step_embed_dim 8");
    let e = DiffusionPolicy::from_bytes(&wrong, weights).unwrap_err();
    assert!(e.to_string().contains("diffusion_step_encoder"), "{e}");
}

#[test]
fn every_safetensors_seed_parses_with_matching_shapes() {
    let all = seeds("safetensors");
    assert!(all.len() >= 3, "{} safetensors seeds", all.len());
    for path in all {
        let t = parse_tensors(&std::fs::read(&path).unwrap(), &path).unwrap();
        assert!(!t.is_empty(), "{}", path.display());
        for (name, (shape, v)) in &t {
            assert_eq!(shape.iter().product::<usize>(), v.len(), "{name}");
        }
    }
}
