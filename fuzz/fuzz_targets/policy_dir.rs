//! A policy directory from bytes: `policy.json` and `model.safetensors` as
//! `DiffusionPolicy::load` reads them. Input: a 4-byte little-endian length N, N bytes of
//! `policy.json`, then the safetensors bytes. Any input must give a policy or an error.
#![no_main]

use ipso_policy::policy::DiffusionPolicy;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((len, rest)) = data.split_first_chunk::<4>() else {
        return;
    };
    let n = (u32::from_le_bytes(*len) as usize).min(rest.len());
    let (json, weights) = rest.split_at(n);
    let Ok(json) = std::str::from_utf8(json) else {
        return;
    };
    let _ = DiffusionPolicy::from_bytes(json, weights);
});
