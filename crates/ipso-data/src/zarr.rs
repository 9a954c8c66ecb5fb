//! Reading and writing Zarr v2 arrays (through the `zarrs` crate): any numeric dtype read as
//! `f32` or `i64`, arrays written as Zarr v2 (blosc + zstd, byte shuffle) with their groups.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::zarr_check::MAX_READ_ELEMENTS;
pub use crate::zarr_write::{write_f32, write_i64};

use thiserror::Error;
use zarrs::array::Array as ZArray;
use zarrs::array::data_type::{
    Float32DataType, Float64DataType, Int8DataType, Int16DataType, Int32DataType, Int64DataType,
    UInt8DataType, UInt16DataType, UInt32DataType, UInt64DataType,
};
use zarrs::filesystem::FilesystemStore;

/// An n-dimensional array, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Array<T> {
    /// Length of each dimension.
    pub shape: Vec<usize>,
    /// Elements in row-major (C) order; `data.len()` is the product of `shape`.
    pub data: Vec<T>,
}

impl<T> Array<T> {
    /// Number of elements.
    pub fn len(&self) -> usize {
        self.data.len()
    }

    /// True when the array holds no element.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

/// Errors raised while reading or writing a Zarr store; each names the store and the array.
#[derive(Debug, Error)]
pub enum ZarrError {
    /// The store folder does not exist.
    #[error("zarr store {store} does not exist (or is not a folder)")]
    MissingStore {
        /// Store path.
        store: PathBuf,
    },
    /// The array has no `.zarray` (or `zarr.json`) in the store.
    #[error("zarr store {store} has no array {array:?}")]
    MissingArray {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
    },
    /// The array metadata could not be parsed or describes an unsupported array.
    #[error("zarr array {array:?} in {store} has bad or unsupported metadata: {reason}")]
    BadMetadata {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
        /// What was wrong.
        reason: String,
    },
    /// The array's dtype cannot be converted to the requested element type.
    #[error("zarr array {array:?} in {store} has dtype {dtype}, which cannot be read as {wanted}")]
    UnsupportedDtype {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
        /// The dtype found.
        dtype: String,
        /// The element type asked for.
        wanted: &'static str,
    },
    /// Chunk data could not be read or decoded.
    #[error("zarr array {array:?} in {store}: cannot read data: {reason}")]
    Read {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
        /// What failed.
        reason: String,
    },
    /// Data could not be written.
    #[error("zarr array {array:?} in {store}: cannot write: {reason}")]
    Write {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
        /// What failed.
        reason: String,
    },
    /// The array name is empty or contains `..`.
    #[error("invalid zarr array name {array:?} (want a path like \"data/state\")")]
    BadName {
        /// The offending name.
        array: String,
    },
    /// `data.len()` does not match the product of `shape`.
    #[error(
        "cannot write zarr array {array:?} in {store}: {len} values do not fill shape {shape:?}"
    )]
    ShapeMismatch {
        /// Store path.
        store: PathBuf,
        /// Array name inside the store.
        array: String,
        /// Number of values given.
        len: usize,
        /// Shape given.
        shape: Vec<usize>,
    },
}

/// Normalise a user name like "data/state" or "/data/state" into a zarrs node path.
pub(crate) fn node_path(name: &str) -> Result<String, ZarrError> {
    let trimmed = name.trim_matches('/');
    let bad = trimmed.is_empty() || trimmed.split('/').any(|p| p.is_empty() || p == "..");
    if bad {
        return Err(ZarrError::BadName {
            array: name.to_string(),
        });
    }
    Ok(format!("/{trimmed}"))
}

/// Open an existing array in a store.
fn open(store: &Path, name: &str) -> Result<ZArray<FilesystemStore>, ZarrError> {
    let path = node_path(name)?;
    if !store.is_dir() {
        return Err(ZarrError::MissingStore {
            store: store.to_path_buf(),
        });
    }
    let rel = path.trim_start_matches('/');
    let dir = store.join(rel);
    if !dir.join(".zarray").is_file() && !dir.join("zarr.json").is_file() {
        return Err(ZarrError::MissingArray {
            store: store.to_path_buf(),
            array: name.to_string(),
        });
    }
    crate::zarr_check::check_v2_array(store, name, &dir)?;
    let fs = FilesystemStore::new(store).map_err(|e| ZarrError::Read {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason: e.to_string(),
    })?;
    ZArray::open(Arc::new(fs), &path).map_err(|e| ZarrError::BadMetadata {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason: e.to_string(),
    })
}

/// Refuse a read of more than [`MAX_READ_ELEMENTS`] elements before anything is allocated.
fn check_read_size(store: &Path, name: &str, dims: &[u64]) -> Result<(), ZarrError> {
    let n = dims.iter().try_fold(1u64, |acc, &d| acc.checked_mul(d));
    match n {
        Some(n) if n <= MAX_READ_ELEMENTS => Ok(()),
        _ => Err(ZarrError::Read {
            store: store.to_path_buf(),
            array: name.to_string(),
            reason: format!(
                "a read of shape {dims:?} is more than the {MAX_READ_ELEMENTS} elements one read \
                 returns"
            ),
        }),
    }
}

/// Read every element of `array` as `T`, then convert each with `f`.
fn retrieve<T, U>(
    arr: &ZArray<FilesystemStore>,
    store: &Path,
    name: &str,
    f: impl Fn(T) -> U,
) -> Result<Vec<U>, ZarrError>
where
    T: zarrs::array::ElementOwned,
{
    check_read_size(store, name, arr.shape())?;
    let v: Vec<T> = arr
        .retrieve_array_subset(&arr.subset_all())
        .map_err(|e| ZarrError::Read {
            store: store.to_path_buf(),
            array: name.to_string(),
            reason: e.to_string(),
        })?;
    Ok(v.into_iter().map(f).collect())
}

/// Shape of an opened array as `usize`s.
fn shape_of(arr: &ZArray<FilesystemStore>) -> Vec<usize> {
    arr.shape().iter().map(|&d| d as usize).collect()
}

/// Read an array, converting any numeric dtype (floats, signed and unsigned ints) to `f32`.
pub fn read_f32(store: &Path, name: &str) -> Result<Array<f32>, ZarrError> {
    let arr = open(store, name)?;
    let dt = arr.data_type();
    let data = if dt.is::<Float32DataType>() {
        retrieve::<f32, f32>(&arr, store, name, |x| x)?
    } else if dt.is::<Float64DataType>() {
        retrieve::<f64, f32>(&arr, store, name, |x| x as f32)?
    } else if dt.is::<Int8DataType>() {
        retrieve::<i8, f32>(&arr, store, name, f32::from)?
    } else if dt.is::<Int16DataType>() {
        retrieve::<i16, f32>(&arr, store, name, f32::from)?
    } else if dt.is::<Int32DataType>() {
        retrieve::<i32, f32>(&arr, store, name, |x| x as f32)?
    } else if dt.is::<Int64DataType>() {
        retrieve::<i64, f32>(&arr, store, name, |x| x as f32)?
    } else if dt.is::<UInt8DataType>() {
        retrieve::<u8, f32>(&arr, store, name, f32::from)?
    } else if dt.is::<UInt16DataType>() {
        retrieve::<u16, f32>(&arr, store, name, f32::from)?
    } else if dt.is::<UInt32DataType>() {
        retrieve::<u32, f32>(&arr, store, name, |x| x as f32)?
    } else if dt.is::<UInt64DataType>() {
        retrieve::<u64, f32>(&arr, store, name, |x| x as f32)?
    } else {
        return Err(unsupported(store, name, &arr, "f32"));
    };
    Ok(Array {
        shape: shape_of(&arr),
        data,
    })
}

/// Read rows `rows` (along the first axis) of an `f32` (`<f4`) array; the returned shape has
/// `rows.len()` as its first dimension. For large arrays (images) read piece by piece.
pub fn read_f32_rows(
    store: &Path,
    name: &str,
    rows: std::ops::Range<usize>,
) -> Result<Array<f32>, ZarrError> {
    let arr = open(store, name)?;
    let mut shape = shape_of(&arr);
    let rerr = |reason: String| ZarrError::Read {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason,
    };
    if shape.is_empty() || rows.end > shape[0] || rows.start > rows.end {
        return Err(rerr(format!(
            "rows {rows:?} out of range for shape {shape:?}"
        )));
    }
    if !arr.data_type().is::<Float32DataType>() {
        return Err(unsupported(store, name, &arr, "f32 rows"));
    }
    let mut ranges = Vec::with_capacity(shape.len());
    ranges.push(rows.start as u64..rows.end as u64);
    ranges.extend(shape.iter().skip(1).map(|&d| 0..d as u64));
    let dims: Vec<u64> = ranges.iter().map(|r| r.end - r.start).collect();
    check_read_size(store, name, &dims)?;
    let subset = zarrs::array::ArraySubset::new_with_ranges(&ranges);
    let data: Vec<f32> = arr
        .retrieve_array_subset(&subset)
        .map_err(|e| rerr(e.to_string()))?;
    shape[0] = rows.len();
    Ok(Array { shape, data })
}

/// Read an integer array (any signed or unsigned int dtype) as `i64`.
pub fn read_i64(store: &Path, name: &str) -> Result<Array<i64>, ZarrError> {
    let arr = open(store, name)?;
    let dt = arr.data_type();
    let data = if dt.is::<Int64DataType>() {
        retrieve::<i64, i64>(&arr, store, name, |x| x)?
    } else if dt.is::<Int32DataType>() {
        retrieve::<i32, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<Int16DataType>() {
        retrieve::<i16, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<Int8DataType>() {
        retrieve::<i8, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<UInt8DataType>() {
        retrieve::<u8, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<UInt16DataType>() {
        retrieve::<u16, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<UInt32DataType>() {
        retrieve::<u32, i64>(&arr, store, name, i64::from)?
    } else if dt.is::<UInt64DataType>() {
        let v = retrieve::<u64, u64>(&arr, store, name, |x| x)?;
        v.into_iter()
            .map(|x| i64::try_from(x).map_err(|_| overflow(store, name, x)))
            .collect::<Result<Vec<_>, _>>()?
    } else {
        return Err(unsupported(store, name, &arr, "i64"));
    };
    Ok(Array {
        shape: shape_of(&arr),
        data,
    })
}

/// A u64 value too large for i64.
fn overflow(store: &Path, name: &str, x: u64) -> ZarrError {
    ZarrError::Read {
        store: store.to_path_buf(),
        array: name.to_string(),
        reason: format!("value {x} does not fit in i64"),
    }
}

/// The dtype error for an opened array.
fn unsupported(
    store: &Path,
    name: &str,
    arr: &ZArray<FilesystemStore>,
    wanted: &'static str,
) -> ZarrError {
    ZarrError::UnsupportedDtype {
        store: store.to_path_buf(),
        array: name.to_string(),
        dtype: format!("{:?}", arr.data_type()),
        wanted,
    }
}
