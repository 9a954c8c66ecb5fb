//! Reading and writing policy directories: `policy.json` (with an image policy's settings
//! under `image`) and the weights (`weights.rs`: one safetensors file or 20 MB shards), the
//! encoder's tensors beside the U-Net's under LeRobot's names.

use crate::error::{PolicyError, Result, io_err};
use crate::image::{IMAGE_KEY, ImageObs};
use crate::policy::{DiffusionPolicy, META_FILE, PolicyMeta};
use crate::tensors::{ShapedData, parse_tensors};
use crate::unet::{ConditionalUnet1d, named_tensors, unet_from_tensors};
use crate::vision::{RGB_ENCODER_PREFIX, RgbEncoder, rgb_encoder_from_tensors};
use crate::weights::{SHARD_BYTES, WEIGHTS_FILE, read_weights, write_weights};
use burn::tensor::Device;
use std::collections::BTreeMap;
use std::path::Path;

/// Load a policy directory: a keypoint policy, or an image policy when `policy.json` has
/// `image`.
pub(crate) fn read_policy_dir(dir: &Path) -> Result<DiffusionPolicy> {
    let meta_path = dir.join(META_FILE);
    let text = std::fs::read_to_string(&meta_path).map_err(io_err(&meta_path))?;
    let (meta, image) = parse_policy_meta(&text, &meta_path)?;
    let tensors = read_weights(dir)?;
    build_policy(meta, image, &tensors)
}

/// A policy from the text of its `policy.json` and the bytes of its `model.safetensors`
/// (checked as [`read_policy_dir`] checks a directory's; the names appear in errors).
pub(crate) fn policy_from_bytes(policy_json: &str, weights: &[u8]) -> Result<DiffusionPolicy> {
    let (meta, image) = parse_policy_meta(policy_json, Path::new(META_FILE))?;
    let tensors = parse_tensors(weights, Path::new(WEIGHTS_FILE))?;
    build_policy(meta, image, &tensors)
}

/// Parse and check the text of `policy.json` (`path` names it in errors): the description,
/// and an image policy's settings under `image`.
fn parse_policy_meta(text: &str, path: &Path) -> Result<(PolicyMeta, Option<ImageObs>)> {
    let parse = |e: serde_json::Error| PolicyError::Parse {
        path: path.to_path_buf(),
        msg: e.to_string(),
    };
    let mut value: serde_json::Value = serde_json::from_str(text).map_err(parse)?;
    let image = match value.as_object_mut().and_then(|m| m.remove(IMAGE_KEY)) {
        Some(v) => Some(serde_json::from_value::<ImageObs>(v).map_err(parse)?),
        None => None,
    };
    let meta: PolicyMeta = serde_json::from_value(value).map_err(parse)?;
    meta.validate_with(image.as_ref())?;
    Ok((meta, image))
}

/// Build the policy a checked description names from its tensors (the U-Net's, and an image
/// policy's encoder beside them).
fn build_policy(
    meta: PolicyMeta,
    image: Option<ImageObs>,
    tensors: &BTreeMap<String, ShapedData>,
) -> Result<DiffusionPolicy> {
    let device = Device::flex();
    let unet = unet_from_tensors(&meta.unet, tensors, &device)?;
    match image {
        None => DiffusionPolicy::new(meta, unet, device),
        Some(image) => {
            let enc = rgb_encoder_from_tensors(&image.encoder, tensors, RGB_ENCODER_PREFIX)?;
            DiffusionPolicy::new_image(meta, unet, image, enc, device)
        }
    }
}

/// Write `policy.json` and `model.safetensors` (shards of at most 20 MB past that) for `unet`
/// into `dir`.
pub fn save_policy_dir(dir: &Path, meta: &PolicyMeta, unet: &ConditionalUnet1d) -> Result<()> {
    write_policy_dir(dir, meta, unet, None)
}

/// [`save_policy_dir`] with, for an image policy, its settings in `policy.json` (key
/// `image`) and the encoder's tensors under LeRobot's names in the same weight files.
pub(crate) fn write_policy_dir(
    dir: &Path,
    meta: &PolicyMeta,
    unet: &ConditionalUnet1d,
    image: Option<(&ImageObs, &RgbEncoder)>,
) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(io_err(dir))?;
    let meta_path = dir.join(META_FILE);
    let mut tensors = named_tensors(unet);
    let text = match image {
        None => serde_json::to_string_pretty(meta).expect("meta serialises"),
        Some((obs, enc)) => {
            let mut v = serde_json::to_value(meta).expect("meta serialises");
            let obs = serde_json::to_value(obs).expect("image settings serialise");
            v.as_object_mut()
                .expect("meta is an object")
                .insert(IMAGE_KEY.into(), obs);
            tensors.extend(enc.named_tensors(RGB_ENCODER_PREFIX));
            serde_json::to_string_pretty(&v).expect("meta serialises")
        }
    };
    crate::error::write_file(&meta_path, text)?;
    write_weights(dir, &tensors, SHARD_BYTES)
}
