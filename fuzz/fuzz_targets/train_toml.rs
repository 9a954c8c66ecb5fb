//! A training config (`ipso train --config FILE`): parsed with its `[data]` and `[train]`
//! tables and validated, as the command does before it reads any data.
#![no_main]

use ipso_cli::cmd::train::parse_train_file;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok((file, _)) = parse_train_file(text.to_string(), Path::new("fuzz.toml"), &[]) {
        let _ = file.train.validate();
    }
});
