//! What the Zarr reader accepts of a v2 array before it reads a byte: a little-endian (or
//! byte-order-free) numeric dtype, a compressor it can decode, chunks that fit the shape, and
//! every chunk file present. Zarr reads a missing chunk as the fill value, which in a store of
//! recorded data means a file lost in a copy, not zeros meant: such a store is refused.

use super::zarr::ZarrError;
use std::path::Path;

/// Compressor ids the reader decodes (`null`: uncompressed).
const COMPRESSORS: [&str; 2] = ["blosc", "zstd"];

/// The largest chunk the reader decodes, in bytes (the PushT store's image chunks are 17.8 MB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// The most elements one read returns (a whole array, or the rows asked for): 2^28, 1 GiB as
/// `f32`. The PushT store's images (709 M values) are read by rows.
pub const MAX_READ_ELEMENTS: u64 = 1 << 28;

/// Bytes per element of a v2 dtype string such as `<f4` or `|u1` (8 when it names none, the
/// widest numeric type, so that the bound errs on the safe side).
fn item_bytes(dtype: &str) -> u64 {
    dtype
        .get(2..)
        .and_then(|n| n.parse::<u64>().ok())
        .filter(|&n| n > 0)
        .unwrap_or(8)
}

/// The product of `dims`, or `None` past `u64`.
fn elements(dims: &[u64]) -> Option<u64> {
    dims.iter().try_fold(1u64, |acc, &d| acc.checked_mul(d))
}

/// Check the `.zarray` of array `name` (folder `dir`) in `store`; a `zarr.json` (v3) array is
/// left to the library.
pub fn check_v2_array(store: &Path, name: &str, dir: &Path) -> Result<(), ZarrError> {
    let meta_path = dir.join(".zarray");
    if !meta_path.is_file() {
        return Ok(());
    }
    let bad = |reason: String| ZarrError::BadMetadata {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason,
    };
    let text = std::fs::read_to_string(&meta_path)
        .map_err(|e| bad(format!("cannot read {}: {e}", meta_path.display())))?;
    let meta: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad(format!(".zarray is not JSON: {e}")))?;
    let dtype = meta["dtype"]
        .as_str()
        .ok_or_else(|| bad("no dtype string (structured dtypes are not read)".into()))?;
    if dtype.starts_with('>') && !dtype.ends_with("1") {
        return Err(bad(format!(
            "dtype {dtype} is big-endian; this reader takes little-endian data only (rewrite \
             the array as <{})",
            &dtype[1..]
        )));
    }
    match &meta["compressor"] {
        serde_json::Value::Null => {}
        c => {
            let id = c["id"].as_str().unwrap_or("?");
            if !COMPRESSORS.contains(&id) {
                return Err(bad(format!(
                    "compressor {id:?} is not one this reader decodes ({}, or none)",
                    COMPRESSORS.join(", ")
                )));
            }
        }
    }
    if !meta["filters"].is_null() {
        return Err(bad("filters are not read (\"filters\": null only)".into()));
    }
    let dims = |key: &str| -> Result<Vec<u64>, ZarrError> {
        meta[key]
            .as_array()
            .and_then(|a| a.iter().map(|v| v.as_u64()).collect::<Option<Vec<u64>>>())
            .ok_or_else(|| bad(format!("{key} is not a list of whole numbers")))
    };
    let (shape, chunks) = (dims("shape")?, dims("chunks")?);
    if shape.len() != chunks.len() || chunks.contains(&0) {
        return Err(bad(format!(
            "chunks {chunks:?} do not fit shape {shape:?} (one chunk length >= 1 per dimension)"
        )));
    }
    if elements(&shape).is_none() {
        return Err(bad(format!(
            "shape {shape:?} has more elements than a u64 counts"
        )));
    }
    let chunk_bytes = elements(&chunks).and_then(|n| n.checked_mul(item_bytes(dtype)));
    if chunk_bytes.is_none_or(|b| b > MAX_CHUNK_BYTES) {
        return Err(bad(format!(
            "chunks {chunks:?} of {dtype} are larger than this reader decodes ({MAX_CHUNK_BYTES} \
             bytes a chunk)"
        )));
    }
    let sep = meta["dimension_separator"].as_str().unwrap_or(".");
    // Every chunk of the grid must be there, in the grid's row-major order.
    let grid: Vec<u64> = shape
        .iter()
        .zip(&chunks)
        .map(|(s, c)| s.div_ceil(*c))
        .collect();
    if grid.contains(&0) {
        return Ok(());
    }
    let mut index = vec![0u64; grid.len()];
    loop {
        let key = if index.is_empty() {
            "0".to_string()
        } else {
            index
                .iter()
                .map(u64::to_string)
                .collect::<Vec<_>>()
                .join(sep)
        };
        if !dir.join(&key).is_file() {
            return Err(bad(format!(
                "chunk {key} is missing ({}): the store is incomplete (Zarr would read it as \
                 the fill value {})",
                dir.join(&key).display(),
                meta["fill_value"]
            )));
        }
        // Next index, last dimension fastest.
        let mut d = grid.len();
        loop {
            if d == 0 {
                return Ok(());
            }
            d -= 1;
            index[d] += 1;
            if index[d] < grid[d] {
                break;
            }
            index[d] = 0;
        }
    }
}
