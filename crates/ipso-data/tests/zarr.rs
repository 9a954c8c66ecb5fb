//! Zarr v2 reader/writer: round trips, error cases, and (with IPSO_DATA_DIR) the real store.

use std::path::{Path, PathBuf};

use ipso_data::zarr::{ZarrError, read_f32, read_i64, write_f32, write_i64};

/// A fresh, empty folder under the system temp dir, unique to this test.
fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-zarr-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn f32_and_i64_round_trip_with_groups() {
    let store = scratch("rt").join("demo.zarr");
    let data: Vec<f32> = (0..(7 * 3 * 2)).map(|i| i as f32 * 0.5 - 3.25).collect();
    write_f32(&store, "data/obs", &data, &[7, 3, 2]).unwrap();
    let ends = vec![3i64, 5, 7];
    write_i64(&store, "meta/episode_ends", &ends, &[3]).unwrap();

    let back = read_f32(&store, "data/obs").unwrap();
    assert_eq!(back.shape, vec![7, 3, 2]);
    assert_eq!(back.data, data);
    let e = read_i64(&store, "meta/episode_ends").unwrap();
    assert_eq!(e.shape, vec![3]);
    assert_eq!(e.data, ends);
    // Integers are readable as f32 too.
    assert_eq!(
        read_f32(&store, "meta/episode_ends").unwrap().data,
        vec![3.0, 5.0, 7.0]
    );
    // Zarr v2 layout, groups included, as Python zarr expects.
    assert!(store.join(".zgroup").is_file());
    assert!(store.join("data/.zgroup").is_file());
    assert!(store.join("meta/.zgroup").is_file());
    let meta = std::fs::read_to_string(store.join("data/obs/.zarray")).unwrap();
    let meta: serde_json::Value = serde_json::from_str(&meta).unwrap();
    assert_eq!(meta["zarr_format"], 2);
    assert_eq!(meta["dtype"], "<f4");
    // Overwriting with a different shape replaces the array.
    write_f32(&store, "data/obs", &[1.0, 2.0], &[2]).unwrap();
    let back = read_f32(&store, "data/obs").unwrap();
    assert_eq!((back.shape, back.data), (vec![2], vec![1.0, 2.0]));
}

#[test]
fn large_array_spans_several_chunks() {
    let store = scratch("big").join("big.zarr");
    let n = 300_000usize; // > 1 MiB of f32 → several chunks
    let data: Vec<f32> = (0..n * 2).map(|i| (i % 977) as f32).collect();
    write_f32(&store, "data/x", &data, &[n, 2]).unwrap();
    let back = read_f32(&store, "data/x").unwrap();
    assert_eq!(back.shape, vec![n, 2]);
    assert!(back.data == data);
}

#[test]
fn missing_store_is_a_clear_error() {
    let store = scratch("none").join("absent.zarr");
    let err = read_f32(&store, "data/state").unwrap_err();
    assert!(matches!(err, ZarrError::MissingStore { .. }), "{err}");
    assert!(err.to_string().contains("absent.zarr"));
}

#[test]
fn missing_array_is_a_clear_error() {
    let store = scratch("miss").join("s.zarr");
    write_i64(&store, "meta/episode_ends", &[1], &[1]).unwrap();
    let err = read_f32(&store, "data/state").unwrap_err();
    assert!(matches!(err, ZarrError::MissingArray { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("data/state") && msg.contains("s.zarr"),
        "{msg}"
    );
}

#[test]
fn corrupt_metadata_is_a_clear_error() {
    let store = scratch("bad").join("s.zarr");
    write_f32(&store, "data/state", &[1.0; 4], &[2, 2]).unwrap();
    std::fs::write(store.join("data/state/.zarray"), "{ not json").unwrap();
    let err = read_f32(&store, "data/state").unwrap_err();
    assert!(matches!(err, ZarrError::BadMetadata { .. }), "{err}");
    assert!(err.to_string().contains("data/state"));
}

#[test]
fn corrupt_chunk_is_a_read_error() {
    let store = scratch("chunk").join("s.zarr");
    write_f32(&store, "data/state", &[1.0; 4], &[2, 2]).unwrap();
    std::fs::write(store.join("data/state/0.0"), b"garbage bytes").unwrap();
    let err = read_f32(&store, "data/state").unwrap_err();
    assert!(matches!(err, ZarrError::Read { .. }), "{err}");
}

#[test]
fn float_array_is_not_read_as_i64() {
    let store = scratch("dtype").join("s.zarr");
    write_f32(&store, "x", &[1.5], &[1]).unwrap();
    let err = read_i64(&store, "x").unwrap_err();
    assert!(matches!(err, ZarrError::UnsupportedDtype { .. }), "{err}");
}

#[test]
fn bad_names_and_shapes_are_rejected() {
    let store = scratch("names").join("s.zarr");
    assert!(matches!(
        write_f32(&store, "", &[], &[0]),
        Err(ZarrError::BadName { .. })
    ));
    assert!(matches!(
        read_f32(&store, "../etc"),
        Err(ZarrError::BadName { .. })
    ));
    let err = write_f32(&store, "x", &[1.0, 2.0, 3.0], &[2, 2]).unwrap_err();
    assert!(matches!(err, ZarrError::ShapeMismatch { .. }), "{err}");
}

/// The real PushT store, when IPSO_DATA_DIR points at the data folder.
fn pusht_store() -> Option<PathBuf> {
    let dir = std::env::var_os("IPSO_DATA_DIR")?;
    Some(Path::new(&dir).join("pusht/pusht_cchi_v7_replay.zarr"))
}

#[test]
#[ignore = "needs the PushT dataset: set IPSO_DATA_DIR"]
fn reads_the_real_pusht_store() {
    let store = pusht_store().expect("set IPSO_DATA_DIR");
    let ends = read_i64(&store, "meta/episode_ends").unwrap();
    assert_eq!(ends.shape, vec![206]);
    assert_eq!(*ends.data.last().unwrap(), 25650);
    let state = read_f32(&store, "data/state").unwrap();
    assert_eq!(state.shape, vec![25650, 5]);
    // Values are in the 512 px world (angles in radians).
    assert!(
        state
            .data
            .iter()
            .all(|v| v.is_finite() && (-1.0..=600.0).contains(v))
    );
    let act = read_f32(&store, "data/action").unwrap();
    assert_eq!(act.shape, vec![25650, 2]);
}

/// Rewrite one key of an array's `.zarray`.
fn edit_meta(array_dir: &Path, key: &str, value: serde_json::Value) {
    let path = array_dir.join(".zarray");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    meta[key] = value;
    std::fs::write(&path, meta.to_string()).unwrap();
}

#[test]
fn a_missing_chunk_is_refused_not_read_as_the_fill_value() {
    let store = scratch("missing-chunk").join("s.zarr");
    let n = 300_000usize; // several chunks along the first axis
    let data: Vec<f32> = (0..n * 2).map(|i| i as f32).collect();
    write_f32(&store, "data/x", &data, &[n, 2]).unwrap();
    let chunks: Vec<String> = std::fs::read_dir(store.join("data/x"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.'))
        .collect();
    assert!(chunks.len() >= 2, "{chunks:?}");
    std::fs::remove_file(store.join("data/x/1.0")).unwrap();
    let err = read_f32(&store, "data/x").unwrap_err();
    assert!(matches!(err, ZarrError::BadMetadata { .. }), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("chunk 1.0 is missing") && msg.contains("fill value 0"),
        "{msg}"
    );
}

#[test]
fn big_endian_dtypes_unknown_compressors_and_misfit_chunks_are_refused() {
    let store = scratch("meta-checks").join("s.zarr");
    let dir = store.join("data/state");
    for (key, value, needle) in [
        ("dtype", serde_json::json!(">f4"), "dtype >f4 is big-endian"),
        (
            "compressor",
            serde_json::json!({"id": "lz4"}),
            "compressor \"lz4\" is not one this reader decodes",
        ),
        ("chunks", serde_json::json!([2]), "do not fit shape [2, 2]"),
        (
            "chunks",
            serde_json::json!([0, 2]),
            "do not fit shape [2, 2]",
        ),
        (
            "filters",
            serde_json::json!([{"id": "delta"}]),
            "filters are not read",
        ),
    ] {
        write_f32(&store, "data/state", &[1.0, 2.0, 3.0, 4.0], &[2, 2]).unwrap();
        edit_meta(&dir, key, value);
        let err = read_f32(&store, "data/state").unwrap_err().to_string();
        assert!(
            err.contains(needle) && err.contains("data/state"),
            "{key}: {err}"
        );
    }
}

/// A one-array store whose `.zarray` says `shape` and `chunks` of `dtype`, with a tiny chunk 0.
fn sized_store(tag: &str, shape: u64, chunks: u64, dtype: &str) -> PathBuf {
    let store = scratch(tag).join("s.zarr");
    write_f32(&store, "x", &[1.0; 4], &[4]).unwrap();
    let meta = format!(
        r#"{{"chunks": [{chunks}], "compressor": null, "dtype": "{dtype}", "fill_value": 0,
            "filters": null, "order": "C", "shape": [{shape}], "zarr_format": 2}}"#
    );
    std::fs::write(store.join("x/.zarray"), meta).unwrap();
    std::fs::write(store.join("x/0"), [0u8; 16]).unwrap();
    store
}

#[test]
fn sizes_past_the_bounds_are_refused_before_anything_is_read() {
    // One 8 GiB chunk: refused by the chunk bound (a decoder would allocate it).
    let store = sized_store("bigchunk", 1 << 30, 1 << 30, "<f8");
    let err = read_f32(&store, "x").unwrap_err();
    assert!(matches!(err, ZarrError::BadMetadata { .. }), "{err}");
    assert!(
        err.to_string().contains("larger than this reader decodes"),
        "{err}"
    );
    // 2^29 one-byte values in one chunk: the chunk fits, a whole read of them does not.
    let store = sized_store("bigread", 1 << 29, 1 << 29, "|u1");
    let err = read_f32(&store, "x").unwrap_err();
    assert!(matches!(err, ZarrError::Read { .. }), "{err}");
    assert!(
        err.to_string().contains("elements one read returns"),
        "{err}"
    );
    // A shape whose element count overflows.
    let store = sized_store("overflow", u64::MAX, u64::MAX, "|u1");
    let msg = read_i64(&store, "x").unwrap_err().to_string();
    assert!(
        msg.contains("more elements than") || msg.contains("larger than"),
        "{msg}"
    );
}
