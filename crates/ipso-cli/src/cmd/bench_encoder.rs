//! The image-encoder part of `ipso bench policy --encoder`: the encoder's forward (centre
//! crop included, eval mode) at each of `--encoder-batches` frames, random weights and
//! deterministic normalised frames, medians over repeats; with a torch Python, LeRobot's
//! `DiffusionRgbEncoder` (`bench/torch_encoder.py`) loaded with the same weights and timed on
//! the same frames in the same run, the ours/torch ratios and the largest feature difference.

use super::bench_policy::median_ms;
use super::bench_torch::{TorchNumbers, parse_encoder, run_script};
use anyhow::{Context, Result, bail};
use ipso_policy::lerobot::vision::check_lerobot_encoder;
use ipso_policy::schedule::randn;
use ipso_policy::tensors::write_tensor_file;
use ipso_policy::unet::NamedTensor;
use ipso_policy::vision::{EncoderConfig, RgbEncoder};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// Most frames one `--encoder-batches` entry may ask for (the frames are held in memory).
const MAX_FRAMES: usize = 4096;

/// The encoder sizes of the TOML file `path` (the fields of `EncoderConfig`), checked, and
/// the `--encoder-batches` checked against `MAX_FRAMES` (4096).
pub fn read_config(path: &Path, batches: &[usize]) -> Result<EncoderConfig> {
    if let Some(n) = batches.iter().copied().find(|&n| n > MAX_FRAMES) {
        bail!("--encoder-batches: {n} frames is more than the {MAX_FRAMES} this bench allows");
    }
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read --encoder {}", path.display()))?;
    let cfg: EncoderConfig = toml::from_str(&text)
        .with_context(|| format!("invalid encoder config {}", path.display()))?;
    cfg.validate()
        .with_context(|| format!("invalid encoder config {}", path.display()))?;
    Ok(cfg)
}

/// Where the torch side of the encoder bench comes from.
pub struct TorchSide<'a> {
    /// The Python with torch and lerobot.
    pub python: &'a Path,
    /// `bench/torch_encoder.py`.
    pub script: &'a Path,
}

/// Time the encoder for `cfg` at `batches` frames (`repeats` timed runs after a warm-up) and,
/// with `torch`, the PyTorch baseline; print a summary and return the JSON report.
pub fn run(
    cfg: &EncoderConfig,
    batches: &[usize],
    repeats: usize,
    threads: usize,
    torch: Option<TorchSide<'_>>,
) -> Result<Value> {
    let n = batches.iter().copied().max().unwrap_or(1);
    let enc = RgbEncoder::random(cfg, &mut ChaCha8Rng::seed_from_u64(0))?;
    let params: usize =
        enc.values().iter().map(Vec::len).sum::<usize>() - enc.values().last().map_or(0, Vec::len); // less the pos_grid buffer
    let frame = cfg.channels * cfg.image_h * cfg.image_w;
    let images = randn(&mut ChaCha8Rng::seed_from_u64(7), n * frame);
    let shape = |b: usize| [b, cfg.channels, cfg.image_h, cfg.image_w];
    eprintln!(
        "encoder {}x{} crop of {}x{}x{}, widths {:?}, {} keypoints, {params} parameters",
        cfg.crop_h, cfg.crop_w, cfg.channels, cfg.image_h, cfg.image_w, cfg.widths, cfg.keypoints
    );
    let mut ours = Vec::new();
    for &b in batches {
        let x = &images[..b * frame];
        let mut failed = None;
        let ms = median_ms(repeats, || {
            if let Err(e) = enc.forward(x, shape(b)) {
                failed = Some(e);
            }
        });
        if let Some(e) = failed {
            return Err(e.into());
        }
        eprintln!("encoder forward B={b:4}: {ms:9.2} ms");
        ours.push((b, ms));
    }
    let torch = match torch {
        None => None,
        Some(side) => match torch_baseline(&enc, &images, shape(n), batches, threads, side) {
            Ok(t) => Some(t),
            Err(e) => {
                eprintln!("torch encoder baseline unavailable: {e}");
                None
            }
        },
    };
    let mut rows = Vec::new();
    for &(b, ms) in &ours {
        let t = torch.as_ref().and_then(|(n, _)| n.forward_ms(b));
        let ratio = t.map(|t| ms / t);
        if let (Some(t), Some(r)) = (t, ratio) {
            eprintln!(
                "encoder forward B={b:4}: ours {ms:9.2} ms  torch {t:9.2} ms  ours/torch {r:.2}x"
            );
        }
        rows.push(json!({"batch": b, "ms": ms, "torch_ms": t, "ours_over_torch": ratio}));
    }
    if let Some((n, diff)) = &torch {
        eprintln!(
            "encoder: torch {} ({}), {} threads, {} parameters vs ipso {params}, ipso {threads} \
             threads; max |torch - ipso| feature difference {diff:.3e}",
            n.version, n.module, n.threads, n.params
        );
    }
    Ok(json!({
        "config": cfg,
        "parameters": params,
        "forward": rows,
        "torch": torch.as_ref().map(|(n, diff)| json!({
            "module": n.module,
            "version": n.version,
            "threads": n.threads,
            "parameters": n.params,
            "max_abs_feature_diff": diff,
        })),
    }))
}

/// Write the weights, the frames and our features of them to a temporary safetensors file and
/// run the torch script on it; `Err` says why there are no torch numbers.
fn torch_baseline(
    enc: &RgbEncoder,
    images: &[f32],
    shape: [usize; 4],
    batches: &[usize],
    threads: usize,
    side: TorchSide<'_>,
) -> Result<(TorchNumbers, f64), String> {
    let cfg = enc.config();
    check_lerobot_encoder(cfg).map_err(|e| e.to_string())?;
    let features = enc.forward(images, shape).map_err(|e| e.to_string())?;
    let mut tensors = enc.named_tensors("");
    tensors.push(NamedTensor {
        name: "images".into(),
        shape: shape.to_vec(),
        data: images.to_vec(),
    });
    tensors.push(NamedTensor {
        name: "features".into(),
        shape: vec![shape[0], cfg.feature_dim()],
        data: features,
    });
    let file: PathBuf =
        std::env::temp_dir().join(format!("ipso-encoder-{}.safetensors", std::process::id()));
    write_tensor_file(&file, &tensors, None).map_err(|e| e.to_string())?;
    let list: Vec<String> = batches.iter().map(ToString::to_string).collect();
    let args = [
        "--tensors".to_string(),
        file.display().to_string(),
        "--encoder".to_string(),
        serde_json::to_string(cfg).map_err(|e| e.to_string())?,
        "--batches".to_string(),
        list.join(","),
        "--threads".to_string(),
        threads.to_string(),
    ];
    eprintln!(
        "running the PyTorch encoder baseline ({}) ...",
        side.python.display()
    );
    let text = run_script(side.python, side.script, &args);
    let _ = std::fs::remove_file(&file);
    parse_encoder(&text?)
}
