//! The committed seeds of the `zarr_meta` fuzz target (`fuzz/corpus/zarr_meta`) are arrays
//! the reader accepts, so the fuzzer starts from the format our writer and the PushT store
//! use. `IPSO_WRITE_FUZZ_SEEDS=1` (re)writes them from `write_f32` / `write_i64` stores:
//! a 2-byte little-endian length of `.zarray`, the `.zarray`, then the bytes of chunk 0.

use ipso_data::zarr::{read_f32, read_i64, write_f32, write_i64};
use std::path::PathBuf;

/// The seed folder of the target.
fn corpus() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/zarr_meta")
}

/// Write the seeds: a 2-D `<f4` array and a 1-D `<i8` array, as our writer stores them.
fn write_seeds() {
    let store = std::env::temp_dir().join(format!("ipso-zarr-seed-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&store);
    let f: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
    write_f32(&store, "x", &f, &[6, 2]).unwrap();
    write_i64(&store, "y", &[3, 7, 12], &[3]).unwrap();
    for (name, chunk, seed) in [("x", "0.0", "f4_2d.bin"), ("y", "0", "i8_1d.bin")] {
        let meta = std::fs::read(store.join(name).join(".zarray")).unwrap();
        let mut out = (meta.len() as u16).to_le_bytes().to_vec();
        out.extend(meta);
        out.extend(std::fs::read(store.join(name).join(chunk)).unwrap());
        std::fs::write(corpus().join(seed), out).unwrap();
    }
    let _ = std::fs::remove_dir_all(&store);
}

#[test]
fn every_zarr_seed_reads_back_as_the_target_writes_it() {
    if std::env::var_os("IPSO_WRITE_FUZZ_SEEDS").is_some() {
        write_seeds();
    }
    let mut n = 0;
    for e in std::fs::read_dir(corpus()).unwrap() {
        let path = e.unwrap().path();
        let data = std::fs::read(&path).unwrap();
        let (len, rest) = data.split_first_chunk::<2>().unwrap();
        let (meta, chunk) = rest.split_at(u16::from_le_bytes(*len) as usize);
        let store = std::env::temp_dir().join(format!("ipso-zarr-seedread-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&store);
        let dir = store.join("a");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(store.join(".zgroup"), r#"{"zarr_format": 2}"#).unwrap();
        std::fs::write(dir.join(".zarray"), meta).unwrap();
        for key in ["0", "0.0"] {
            std::fs::write(dir.join(key), chunk).unwrap();
        }
        let a = read_f32(&store, "a").unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(a.shape.iter().product::<usize>(), a.data.len());
        if path.file_name().unwrap() == "i8_1d.bin" {
            assert_eq!(read_i64(&store, "a").unwrap().data, [3, 7, 12]);
        }
        n += 1;
        let _ = std::fs::remove_dir_all(&store);
    }
    assert!(n >= 2, "{n} zarr seeds");
}
