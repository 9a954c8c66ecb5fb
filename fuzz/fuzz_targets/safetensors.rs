//! A safetensors file as every loader reads one (weights, fixtures, LeRobot processors).
#![no_main]

use ipso_policy::tensors::parse_tensors;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(tensors) = parse_tensors(data, Path::new("fuzz.safetensors")) {
        for (name, (shape, values)) in &tensors {
            let n: usize = shape.iter().product();
            assert_eq!(
                n,
                values.len(),
                "{name}: shape {shape:?} against {} values",
                values.len()
            );
        }
    }
});
