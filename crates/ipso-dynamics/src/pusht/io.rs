//! Saving and loading a learned model directory: `config.json` (shape, encoding, hold-out,
//! provenance), `normalizer.json` (input and output standardisers) and `model.safetensors`
//! (`layer{l}.weight` of shape (in, out) and `layer{l}.bias`, f32). Loading validates
//! everything and reports which file is wrong.

use super::OBS_DIM;
use super::features::Standardizer;
use super::mlp::Mlp;
use super::model::{FORMAT, LearnedDynamics, ModelConfig};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Why a model directory could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum ModelIoError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A file's content is malformed.
    #[error("{path}: {msg}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
}

/// Both standardisers, as saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Normalizers {
    /// Inputs.
    input: Standardizer,
    /// Targets.
    output: Standardizer,
}

/// An error about `path`.
fn invalid(path: &Path, msg: impl Into<String>) -> ModelIoError {
    ModelIoError::Invalid {
        path: path.to_path_buf(),
        msg: msg.into(),
    }
}

/// Read a file, naming it on failure.
fn read(path: &Path) -> Result<Vec<u8>, ModelIoError> {
    std::fs::read(path).map_err(|cause| ModelIoError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// Write a file, naming it on failure.
fn write(path: &Path, bytes: &[u8]) -> Result<(), ModelIoError> {
    ipso_data::atomic::write(path, bytes).map_err(|e| ModelIoError::Io {
        path: path.to_path_buf(),
        cause: e.source,
    })
}

/// Write `model` into `dir` (created if needed).
pub fn save(model: &LearnedDynamics, dir: &Path) -> Result<(), ModelIoError> {
    std::fs::create_dir_all(dir).map_err(|cause| ModelIoError::Io {
        path: dir.to_path_buf(),
        cause,
    })?;
    write(&dir.join("config.json"), pretty(&model.config).as_bytes())?;
    let norms = Normalizers {
        input: model.input_norm.clone(),
        output: model.output_norm.clone(),
    };
    write(&dir.join("normalizer.json"), pretty(&norms).as_bytes())?;
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = model
        .mlp
        .weights
        .iter()
        .zip(&model.mlp.biases)
        .enumerate()
        .flat_map(|(l, (w, b))| {
            let (i, o) = (model.mlp.sizes[l], model.mlp.sizes[l + 1]);
            let le = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
            [
                (format!("layer{l}.weight"), vec![i, o], le(w)),
                (format!("layer{l}.bias"), vec![o], le(b)),
            ]
        })
        .collect();
    let path = dir.join("model.safetensors");
    let views: Vec<(String, TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, b)| {
            TensorView::new(Dtype::F32, s.clone(), b)
                .map(|v| (n.clone(), v))
                .map_err(|e| invalid(&path, e.to_string()))
        })
        .collect::<Result<_, _>>()?;
    let bytes =
        safetensors::tensor::serialize(views, None).map_err(|e| invalid(&path, e.to_string()))?;
    write(&path, &bytes)
}

/// Pretty JSON of a saved struct.
fn pretty<T: Serialize>(v: &T) -> String {
    serde_json::to_string_pretty(v).expect("plain data serialises")
}

/// Load and validate a model directory.
pub fn load(dir: &Path) -> Result<LearnedDynamics, ModelIoError> {
    if !dir.is_dir() {
        return Err(invalid(dir, "no such model directory"));
    }
    let cpath = dir.join("config.json");
    let config: ModelConfig = serde_json::from_slice(&read(&cpath)?)
        .map_err(|e| invalid(&cpath, format!("not a model config: {e}")))?;
    if config.format != FORMAT {
        return Err(invalid(
            &cpath,
            format!("format {:?}, expected {FORMAT:?}", config.format),
        ));
    }
    let s = &config.sizes;
    let in_dim = config.features.input_dim();
    if s.len() < 2 || s[0] != in_dim || s[s.len() - 1] != OBS_DIM || s.contains(&0) {
        return Err(invalid(
            &cpath,
            format!("sizes {s:?}: need {in_dim} inputs, {OBS_DIM} outputs, no empty layer"),
        ));
    }
    if !(0.0..1.0).contains(&config.holdout_fraction) {
        return Err(invalid(
            &cpath,
            format!(
                "holdout_fraction {} must be in [0, 1) (the held-out episodes the model is scored on)",
                config.holdout_fraction
            ),
        ));
    }
    let npath = dir.join("normalizer.json");
    let norms: Normalizers = serde_json::from_slice(&read(&npath)?)
        .map_err(|e| invalid(&npath, format!("not a normaliser file: {e}")))?;
    for (name, n, d) in [
        ("input", &norms.input, in_dim),
        ("output", &norms.output, OBS_DIM),
    ] {
        if n.dim() != d || !n.is_valid() {
            return Err(invalid(
                &npath,
                format!("{name} standardiser must have {d} finite means and positive stds"),
            ));
        }
    }
    let wpath = dir.join("model.safetensors");
    let bytes = read(&wpath)?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| invalid(&wpath, e.to_string()))?;
    let layers = s.len() - 1;
    if st.len() != 2 * layers {
        return Err(invalid(
            &wpath,
            format!("{} tensors, expected {}", st.len(), 2 * layers),
        ));
    }
    let mut mlp = Mlp {
        sizes: s.clone(),
        weights: Vec::new(),
        biases: Vec::new(),
    };
    for l in 0..layers {
        for (name, shape) in [
            (format!("layer{l}.weight"), vec![s[l], s[l + 1]]),
            (format!("layer{l}.bias"), vec![s[l + 1]]),
        ] {
            let t = st
                .tensor(&name)
                .map_err(|_| invalid(&wpath, format!("missing tensor {name}")))?;
            if t.dtype() != Dtype::F32 || t.shape() != shape.as_slice() {
                return Err(invalid(
                    &wpath,
                    format!(
                        "tensor {name}: {:?} {:?}, expected F32 {shape:?}",
                        t.dtype(),
                        t.shape()
                    ),
                ));
            }
            let v: Vec<f32> = t
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            if v.iter().any(|x| !x.is_finite()) {
                return Err(invalid(
                    &wpath,
                    format!("tensor {name} holds NaN or infinity"),
                ));
            }
            if name.ends_with("weight") {
                mlp.weights.push(v);
            } else {
                mlp.biases.push(v);
            }
        }
    }
    Ok(LearnedDynamics {
        config,
        input_norm: norms.input,
        output_norm: norms.output,
        mlp,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::features::{FeatureKind, INPUT_DIM};

    fn tiny() -> LearnedDynamics {
        let rows: Vec<f32> = (0..INPUT_DIM * 3).map(|i| i as f32 * 0.5).collect();
        let outs: Vec<f32> = (0..OBS_DIM * 3).map(|i| (i % 7) as f32).collect();
        LearnedDynamics {
            config: ModelConfig {
                format: FORMAT.into(),
                features: FeatureKind::AgentRelative,
                sizes: vec![INPUT_DIM, 8, OBS_DIM],
                holdout_seed: 0,
                holdout_fraction: 0.02,
                holdout_min: 4,
                project_rigid: false,
                exact_agent: false,
                provenance: serde_json::json!({"test": true}),
            },
            input_norm: Standardizer::fit(&rows, INPUT_DIM, 1e-3),
            output_norm: Standardizer::fit(&outs, OBS_DIM, 1e-3),
            mlp: Mlp::new(&[INPUT_DIM, 8, OBS_DIM], 5),
        }
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ipso-dyn-io-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn round_trip_and_clear_errors() {
        let m = tiny();
        let d = tmp("rt");
        save(&m, &d).unwrap();
        assert_eq!(load(&d).unwrap(), m);

        let e = load(&d.join("nope")).unwrap_err().to_string();
        assert!(e.contains("no such model directory"), "{e}");

        // Corrupt weights file.
        let w = d.join("model.safetensors");
        let good = std::fs::read(&w).unwrap();
        std::fs::write(&w, b"garbage").unwrap();
        let e = load(&d).unwrap_err().to_string();
        assert!(e.contains("model.safetensors"), "{e}");

        // NaN in a weight.
        let mut bad = m.clone();
        bad.mlp.weights[1][3] = f32::NAN;
        save(&bad, &d).unwrap();
        let e = load(&d).unwrap_err().to_string();
        assert!(e.contains("NaN"), "{e}");
        std::fs::write(&w, &good).unwrap();

        // Config declaring other sizes than the weights hold.
        let mut other = m.clone();
        other.config.sizes = vec![INPUT_DIM, 9, OBS_DIM];
        let cpath = d.join("config.json");
        std::fs::write(&cpath, serde_json::to_string(&other.config).unwrap()).unwrap();
        let e = load(&d).unwrap_err().to_string();
        assert!(
            e.contains("layer0.weight") && e.contains("expected F32 [42, 9]"),
            "{e}"
        );

        // A hold-out fraction that would score the model on its training episodes.
        let mut all = m.clone();
        all.config.holdout_fraction = 2.0;
        save(&all, &d).unwrap();
        let e = load(&d).unwrap_err().to_string();
        assert!(e.contains("holdout_fraction"), "{e}");

        // Missing normaliser file.
        save(&m, &d).unwrap();
        std::fs::remove_file(d.join("normalizer.json")).unwrap();
        let e = load(&d).unwrap_err().to_string();
        assert!(e.contains("normalizer.json"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }
}
