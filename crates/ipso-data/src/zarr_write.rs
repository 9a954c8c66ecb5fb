//! Writing Zarr v2 arrays (blosc + zstd, byte shuffle) with their parent groups, every chunk
//! stored, so that the reader can tell a lost chunk file from a fill value.

use crate::zarr::{ZarrError, node_path};
use std::path::Path;
use std::sync::Arc;
use zarrs::array::{Array as ZArray, ArrayMetadata, ArrayMetadataV2, CodecOptions};
use zarrs::filesystem::FilesystemStore;
use zarrs::group::{Group, GroupMetadata};
use zarrs::metadata::v2::GroupMetadataV2;

/// Write an `f32` array as Zarr v2 (`<f4`), creating the store and parent groups.
pub fn write_f32(store: &Path, name: &str, data: &[f32], shape: &[usize]) -> Result<(), ZarrError> {
    write(store, name, data, shape, "<f4", "0.0")
}

/// Write an `i64` array as Zarr v2 (`<i8`), creating the store and parent groups.
pub fn write_i64(store: &Path, name: &str, data: &[i64], shape: &[usize]) -> Result<(), ZarrError> {
    write(store, name, data, shape, "<i8", "0")
}

/// Chunk length along the first axis: about 1 MiB per chunk, whole array when small.
fn chunk_shape(shape: &[usize], elem_bytes: usize) -> Vec<usize> {
    let row: usize = shape.iter().skip(1).product::<usize>().max(1) * elem_bytes;
    let rows = (1 << 20) / row.max(1);
    let mut c: Vec<usize> = shape.iter().map(|&d| d.max(1)).collect();
    if let Some(first) = c.first_mut() {
        *first = (*first).min(rows.max(1));
    }
    c
}

/// Shared writer: group metadata for every parent, then array metadata and chunks.
fn write<T: zarrs::array::Element>(
    store: &Path,
    name: &str,
    data: &[T],
    shape: &[usize],
    dtype: &str,
    fill: &str,
) -> Result<(), ZarrError> {
    let path = node_path(name)?;
    let werr = |reason: String| ZarrError::Write {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason,
    };
    let n: usize = shape.iter().product();
    if n != data.len() {
        return Err(ZarrError::ShapeMismatch {
            store: store.to_path_buf(),
            array: name.to_string(),
            len: data.len(),
            shape: shape.to_vec(),
        });
    }
    std::fs::create_dir_all(store).map_err(|e| werr(e.to_string()))?;
    // Replace an existing array whole, so no stale chunk of an older shape survives.
    let dir = store.join(path.trim_start_matches('/'));
    if dir.join(".zgroup").is_file() {
        return Err(werr("a group already exists at this path".into()));
    }
    if dir.join(".zarray").is_file() {
        std::fs::remove_dir_all(&dir).map_err(|e| werr(e.to_string()))?;
    }
    let fs = Arc::new(FilesystemStore::new(store).map_err(|e| werr(e.to_string()))?);
    // Groups: the root and each parent of the array (Zarr v2 `.zgroup`).
    let parts: Vec<&str> = path.trim_start_matches('/').split('/').collect();
    for depth in 0..parts.len() {
        let gpath = format!("/{}", parts[..depth].join("/"));
        let meta = GroupMetadata::V2(GroupMetadataV2::default());
        let g =
            Group::new_with_metadata(fs.clone(), &gpath, meta).map_err(|e| werr(e.to_string()))?;
        g.store_metadata().map_err(|e| werr(e.to_string()))?;
    }
    let meta_json = serde_json::json!({
        "zarr_format": 2,
        "shape": shape,
        "chunks": chunk_shape(shape, std::mem::size_of::<T>()),
        "dtype": dtype,
        "compressor": {"id": "blosc", "cname": "zstd", "clevel": 5, "shuffle": 1, "blocksize": 0},
        "fill_value": serde_json::from_str::<serde_json::Value>(fill).unwrap_or_default(),
        "order": "C",
        "filters": null,
    });
    let meta: ArrayMetadataV2 =
        serde_json::from_value(meta_json).map_err(|e| werr(format!("metadata: {e}")))?;
    let arr = ZArray::new_with_metadata(fs, &path, ArrayMetadata::V2(meta))
        .map_err(|e| werr(e.to_string()))?;
    arr.store_metadata().map_err(|e| werr(e.to_string()))?;
    if n > 0 {
        // Every chunk is written, even one that holds only the fill value, so that the reader
        // can refuse a missing chunk as a store that lost a file (zarr_check.rs).
        let all_chunks = CodecOptions::default().with_store_empty_chunks(true);
        arr.store_array_subset_opt(&arr.subset_all(), data, &all_chunks)
            .map_err(|e| werr(e.to_string()))?;
    }
    Ok(())
}
