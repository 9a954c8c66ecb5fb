//! LeRobot checkpoints in both layouts: importing LeRobot 0.4.4's own `lerobot_processor_tiny`
//! reproduces what LeRobot computed (`act_io.safetensors`), export → import is the identity,
//! exporting that import rewrites the fixture's tensors and statistics, the pre-0.4 layout
//! (statistics as model buffers) imports to the same policy, and broken layouts are named.

mod common;

use common::max_err as max_diff;

use ipso_policy::DiffusionPolicy;
use ipso_policy::lerobot::processors::{NORMALIZER_STATE_FILE, UNNORMALIZER_STATE_FILE};
use ipso_policy::lerobot::{
    ObsLayout, StatsLayout, chunk_from_noise, export_lerobot, import_lerobot, write_roundtrip_io,
};
use ipso_policy::tensors::{ShapedData, read_tensor_file, write_tensor_file};
use ipso_policy::unet::NamedTensor;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/lerobot_processor_tiny")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-lerobot-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn copy_fixture(name: &str) -> PathBuf {
    let d = scratch(name);
    for e in std::fs::read_dir(fixture()).unwrap() {
        let p = e.unwrap().path();
        std::fs::copy(&p, d.join(p.file_name().unwrap())).unwrap();
    }
    d
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// ipso's raw observation histories (B, To · 20), each step [environment state, state].
fn ipso_obs(io: &BTreeMap<String, ShapedData>, suffix: &str) -> Vec<f32> {
    let (state, env) = (
        &io[&format!("state{suffix}")].1,
        &io[&format!("environment_state{suffix}")].1,
    );
    env.chunks_exact(18)
        .zip(state.chunks_exact(2))
        .flat_map(|(e, s)| e.iter().chain(s).copied())
        .collect()
}

fn imported() -> DiffusionPolicy {
    let (policy, layout) = import_lerobot(&fixture()).unwrap();
    assert_eq!(layout, StatsLayout::Processors);
    policy
}

#[test]
fn import_reproduces_lerobots_normalisation_and_actions() {
    let policy = imported();
    let io = read_tensor_file(&fixture().join("act_io.safetensors")).unwrap();
    let obs = ipso_obs(&io, "");
    let cond = policy.normalize_obs(&obs).unwrap();
    let e_in = max_diff(&cond, &ipso_obs(&io, "_normalised"));
    let (norm, raw) = chunk_from_noise(&policy, &obs, &io["noise"].1).unwrap();
    let e_norm = max_diff(&norm, &io["actions_normalised"].1);
    let e_raw = max_diff(&raw, &io["actions"].1);
    // Raw actions are ~500 px, where one f32 step is 6e-5 px: there the bar is 1e-5 of the
    // half action range, the pixels that one normalised unit spans.
    let n = &policy.meta.action_normalizer;
    let scaled = raw
        .iter()
        .zip(&io["actions"].1)
        .enumerate()
        .map(|(i, (a, b))| (a - b).abs() / (0.5 * (n.max[i % 2] - n.min[i % 2])))
        .fold(0.0, f32::max);
    println!(
        "lerobot_processor_tiny: normalised inputs {e_in:.2e}, normalised chunk {e_norm:.2e}, actions {e_raw:.2e} px ({scaled:.2e} of the half range)"
    );
    assert!(e_in <= 1e-5 && e_norm <= 1e-5, "{e_in} {e_norm}");
    assert!(scaled <= 1e-5, "{e_raw} px, {scaled} of the half range");
    // Saved natively, it loads as any ipso policy and acts the same.
    let dir = scratch("native");
    policy.save(&dir).unwrap();
    let native = DiffusionPolicy::load(&dir).unwrap();
    assert_eq!(
        chunk_from_noise(&native, &obs, &io["noise"].1).unwrap().1,
        raw
    );
}

#[test]
fn export_then_import_is_identical() {
    let policy = imported();
    let dir = scratch("twice");
    let layout = export_lerobot(&policy, &dir, None).unwrap();
    assert_eq!(layout, ObsLayout { state: 2, env: 18 });
    let (back, _) = import_lerobot(&dir).unwrap();
    let mut a = policy.meta.clone();
    let mut b = back.meta.clone();
    a.provenance = Value::Null;
    b.provenance = Value::Null;
    assert_eq!(a, b);
    let named = |p: &DiffusionPolicy| ipso_policy::unet::named_tensors(&p.unet);
    assert_eq!(named(&policy), named(&back));
}

#[test]
fn exporting_the_import_rewrites_the_fixtures_tensors_and_statistics() {
    let dir = scratch("rewrite");
    export_lerobot(&imported(), &dir, None).unwrap();
    assert_eq!(
        read_tensor_file(&dir.join("model.safetensors")).unwrap(),
        read_tensor_file(&fixture().join("model.safetensors")).unwrap(),
        "the network comes back bit for bit, condition columns in LeRobot's order"
    );
    for file in [NORMALIZER_STATE_FILE, UNNORMALIZER_STATE_FILE] {
        let ours = read_tensor_file(&dir.join(file)).unwrap();
        let theirs = read_tensor_file(&fixture().join(file)).unwrap();
        // ipso keeps min-max ranges only; the fixture's mean/std are unused under MIN_MAX.
        let min_max: BTreeMap<_, _> = theirs
            .into_iter()
            .filter(|(k, _)| k.ends_with(".min") || k.ends_with(".max"))
            .collect();
        assert_eq!(ours, min_max, "{file}");
    }
    for file in ["policy_preprocessor.json", "policy_postprocessor.json"] {
        assert_eq!(json(&dir.join(file)), json(&fixture().join(file)), "{file}");
    }
    let (mut ours, theirs) = (
        json(&dir.join("config.json")),
        json(&fixture().join("config.json")),
    );
    // The only difference: an export is not marked for upload to the Hub.
    assert_eq!(ours["push_to_hub"], false);
    ours["push_to_hub"] = theirs["push_to_hub"].clone();
    assert_eq!(ours, theirs);
}

/// `dir` turned into the pre-0.4 layout: no processor files, statistics as model buffers.
fn to_buffers(dir: &Path) {
    let stats = read_tensor_file(&dir.join(NORMALIZER_STATE_FILE)).unwrap();
    let mut tensors: Vec<NamedTensor> = read_tensor_file(&dir.join("model.safetensors"))
        .unwrap()
        .into_iter()
        .map(|(name, (shape, data))| NamedTensor { name, shape, data })
        .collect();
    for (name, (shape, data)) in stats {
        let (feature, stat) = name.rsplit_once('.').unwrap();
        let prefixes: &[&str] = if feature == "action" {
            &["normalize_targets", "unnormalize_outputs"]
        } else {
            &["normalize_inputs"]
        };
        for p in prefixes {
            tensors.push(NamedTensor {
                name: format!("{p}.buffer_{}.{stat}", feature.replace('.', "_")),
                shape: shape.clone(),
                data: data.clone(),
            });
        }
    }
    write_tensor_file(&dir.join("model.safetensors"), &tensors, None).unwrap();
    for f in std::fs::read_dir(dir).unwrap() {
        let p = f.unwrap().path();
        if p.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("policy_")
        {
            std::fs::remove_file(p).unwrap();
        }
    }
}

#[test]
fn the_pre_04_layout_imports_to_the_same_policy() {
    let policy = imported();
    let dir = copy_fixture("buffers");
    to_buffers(&dir);
    let (old, layout) = import_lerobot(&dir).unwrap();
    assert_eq!(layout, StatsLayout::ModelBuffers);
    assert_eq!(old.meta.obs_normalizer, policy.meta.obs_normalizer);
    assert_eq!(old.meta.action_normalizer, policy.meta.action_normalizer);
    let named = |p: &DiffusionPolicy| ipso_policy::unet::named_tensors(&p.unet);
    assert_eq!(named(&old), named(&policy));
    // Without ENV in the mapping LeRobot leaves the environment state as it is: [-1, 1].
    let cfg = dir.join("config.json");
    let mut c = json(&cfg);
    c["normalization_mapping"]
        .as_object_mut()
        .unwrap()
        .remove("ENV");
    std::fs::write(&cfg, c.to_string()).unwrap();
    let (identity, _) = import_lerobot(&dir).unwrap();
    let n = &identity.meta.obs_normalizer;
    assert_eq!(
        (&n.min[..18], &n.max[..18]),
        (&[-1.0; 18][..], &[1.0; 18][..])
    );
    assert_eq!(&n.min[18..], &policy.meta.obs_normalizer.min[18..]);
    // No statistics in either layout: said so.
    let bare = copy_fixture("bare");
    for f in std::fs::read_dir(&bare).unwrap() {
        let p = f.unwrap().path();
        if p.file_name()
            .unwrap()
            .to_string_lossy()
            .starts_with("policy_")
        {
            std::fs::remove_file(p).unwrap();
        }
    }
    let e = import_lerobot(&bare).unwrap_err().to_string();
    assert!(e.contains("no normalisation statistics"), "{e}");
}

fn import_err(dir: &Path) -> String {
    let e = import_lerobot(dir).unwrap_err().to_string();
    println!("{e}");
    e
}

#[test]
fn bad_layouts_get_clear_errors() {
    // A missing processor file, pipeline or state file.
    let d = copy_fixture("nopost");
    std::fs::remove_file(d.join("policy_postprocessor.json")).unwrap();
    let e = import_err(&d);
    assert!(e.contains("policy_postprocessor.json") && e.contains("missing processor file"));
    let d = copy_fixture("nostate");
    std::fs::remove_file(d.join(NORMALIZER_STATE_FILE)).unwrap();
    let e = import_err(&d);
    assert!(e.contains(NORMALIZER_STATE_FILE) && e.contains("missing processor file"));
    // Statistics of the wrong width, and statistics missing for a normalised feature.
    let d = copy_fixture("width");
    let path = d.join(NORMALIZER_STATE_FILE);
    let mut stats = read_tensor_file(&path).unwrap();
    stats.insert("observation.state.min".into(), (vec![3], vec![0.0; 3]));
    let write = |stats: &BTreeMap<String, ShapedData>| {
        let t: Vec<NamedTensor> = stats
            .iter()
            .map(|(n, (s, v))| NamedTensor {
                name: n.clone(),
                shape: s.clone(),
                data: v.clone(),
            })
            .collect();
        write_tensor_file(&path, &t, None).unwrap();
    };
    write(&stats);
    let e = import_err(&d);
    assert!(e.contains("observation.state.min") && e.contains("3 values, the feature has 2"));
    stats.retain(|k, _| !k.starts_with("observation.environment_state"));
    write(&stats);
    let e = import_err(&d);
    assert!(e.contains("observation.environment_state.min") && e.contains("MIN_MAX"));
    // An unknown feature type, an image input, a non-diffusion policy.
    for (edit, want) in [
        (r#""type": "ENV""#, r#""type": "LIDAR""#),
        (
            r#""observation.environment_state""#,
            r#""observation.image""#,
        ),
        (r#""type": "diffusion""#, r#""type": "act""#),
    ] {
        let d = copy_fixture("config");
        let cfg = d.join("config.json");
        let body = std::fs::read_to_string(&cfg).unwrap().replace(edit, want);
        std::fs::write(&cfg, body).unwrap();
        let e = import_err(&d);
        let expected = match want {
            r#""type": "LIDAR""# => "unknown type `LIDAR`",
            r#""observation.image""# => "LeRobot only uses it under the name",
            _ => "is not `diffusion`",
        };
        assert!(e.contains(expected), "{e}");
    }
    let d = copy_fixture("image");
    let cfg = d.join("config.json");
    let body = std::fs::read_to_string(&cfg).unwrap().replace(
        r#""observation.environment_state": {
            "type": "ENV""#,
        r#""observation.image": {
            "type": "VISUAL""#,
    );
    std::fs::write(&cfg, body).unwrap();
    // The fixture's 18-value ENV as an image: not an image shape.
    let e = import_err(&d);
    assert!(e.contains("has shape [18], not (C, H, W)"), "{e}");
}

#[test]
fn export_refuses_what_lerobot_cannot_run_and_writes_the_io_file() {
    let policy = imported();
    let dir = scratch("refuse");
    for (state, want) in [
        (20, "LeRobot refuses"),
        (0, "does not fit"),
        (21, "does not fit"),
    ] {
        let e = export_lerobot(&policy, &dir, Some(state)).unwrap_err();
        assert!(e.to_string().contains(want), "{state}: {e}");
    }
    let io_path = dir.join("io.safetensors");
    write_roundtrip_io(&policy, ObsLayout { state: 2, env: 18 }, &io_path, 3, 7).unwrap();
    let io = read_tensor_file(&io_path).unwrap();
    let keys: Vec<&str> = io.keys().map(String::as_str).collect();
    assert_eq!(keys, ["actions", "environment_state", "noise", "state"]);
    assert_eq!(io["state"].0, [3, 2, 2]);
    assert_eq!(io["environment_state"].0, [3, 2, 18]);
    assert_eq!(io["noise"].0, [3, 16, 2]);
    assert_eq!(io["actions"].0, [3, 8, 2]);
    let (_, raw) = chunk_from_noise(&policy, &ipso_obs(&io, ""), &io["noise"].1).unwrap();
    assert_eq!(raw, io["actions"].1);
}
