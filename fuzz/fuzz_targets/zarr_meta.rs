//! A Zarr v2 array's `.zarray` and its first chunk, read as the dataset readers read arrays
//! (`read_f32`, `read_i64`, `read_f32_rows`). Input: a 2-byte little-endian length N, N bytes
//! of `.zarray`, then the bytes of chunk `0` (written as `0`, `0.0` and `0.0.0`). Any input must
//! give an array whose shape matches its data, or an error.
#![no_main]

use ipso_data::zarr::{read_f32, read_f32_rows, read_i64};
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

/// One scratch store per fuzzing process, rewritten for each input.
fn store() -> &'static PathBuf {
    static STORE: OnceLock<PathBuf> = OnceLock::new();
    STORE.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("ipso-fuzz-zarr-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(d.join("a")).unwrap();
        std::fs::write(d.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
        std::fs::write(d.join("a/.zgroup"), r#"{"zarr_format": 2}"#).unwrap();
        d
    })
}

fuzz_target!(|data: &[u8]| {
    let Some((len, rest)) = data.split_first_chunk::<2>() else {
        return;
    };
    let n = (u16::from_le_bytes(*len) as usize).min(rest.len());
    let (meta, chunk) = rest.split_at(n);
    let dir = store().join("a/x");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join(".zarray"), meta).unwrap();
    for key in ["0", "0.0", "0.0.0"] {
        std::fs::write(dir.join(key), chunk).unwrap();
    }
    let check = |shape: &[usize], len: usize| {
        assert_eq!(shape.iter().product::<usize>(), len, "shape {shape:?}");
    };
    if let Ok(a) = read_f32(store(), "a/x") {
        check(&a.shape, a.data.len());
    }
    if let Ok(a) = read_i64(store(), "a/x") {
        check(&a.shape, a.data.len());
    }
    if let Ok(a) = read_f32_rows(store(), "a/x", 0..1) {
        check(&a.shape, a.data.len());
    }
});
