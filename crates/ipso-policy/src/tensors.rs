//! Named f32 tensor files (safetensors): reading with validation, and writing.

use crate::error::{PolicyError, Result, io_err};
use crate::unet::NamedTensor;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// A shape and row-major f32 values.
pub type ShapedData = (Vec<usize>, Vec<f32>);

/// Read every tensor of a safetensors file as f32 (F32, F64, F16-free files; I64 and I32 are
/// converted too, for fixtures holding timesteps).
pub fn read_tensor_file(path: &Path) -> Result<BTreeMap<String, ShapedData>> {
    let bytes = std::fs::read(path).map_err(io_err(path))?;
    parse_tensors(&bytes, path)
}

/// [`read_tensor_file`] on the bytes of a safetensors file (`path` only names it in errors).
pub fn parse_tensors(bytes: &[u8], path: &Path) -> Result<BTreeMap<String, ShapedData>> {
    let bad = |msg: String| PolicyError::Safetensors {
        path: path.to_path_buf(),
        msg,
    };
    let st = SafeTensors::deserialize(bytes).map_err(|e| bad(e.to_string()))?;
    let mut out = BTreeMap::new();
    for (name, view) in st.tensors() {
        let raw = view.data();
        let values: Vec<f32> = match view.dtype() {
            Dtype::F32 => raw
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect(),
            Dtype::F64 => raw
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
                .collect(),
            Dtype::I64 => raw
                .chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().expect("8 bytes")) as f32)
                .collect(),
            Dtype::I32 => raw
                .chunks_exact(4)
                .map(|c| i32::from_le_bytes(c.try_into().expect("4 bytes")) as f32)
                .collect(),
            other => {
                return Err(bad(format!(
                    "tensor `{name}` has unsupported dtype {other:?}"
                )));
            }
        };
        out.insert(name, (view.shape().to_vec(), values));
    }
    Ok(out)
}

/// Write tensors (f32) with string metadata.
pub fn write_tensor_file(
    path: &Path,
    tensors: &[NamedTensor],
    metadata: Option<HashMap<String, String>>,
) -> Result<()> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|t| t.data.iter().flat_map(|v| v.to_le_bytes()).collect())
        .collect();
    let views: Vec<(String, TensorView<'_>)> = tensors
        .iter()
        .zip(&bytes)
        .map(|(t, b)| {
            TensorView::new(Dtype::F32, t.shape.clone(), b)
                .map(|v| (t.name.clone(), v))
                .map_err(|e| PolicyError::Shape(format!("tensor `{}`: {e}", t.name)))
        })
        .collect::<Result<_>>()?;
    let bytes =
        safetensors::tensor::serialize(views, metadata).map_err(|e| PolicyError::Safetensors {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
    crate::error::write_file(path, bytes)
}
