//! A methods file (`--methods FILE`): laid over each task's defaults and validated, as
//! `ipso eval` and `ipso table` resolve it.
#![no_main]

use ipso_cli::cmd::methods::{MethodArgs, Task};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let layers = [(text.to_string(), "fuzz.toml".to_string())];
    for task in [Task::Maze, Task::PushT] {
        let _ = MethodArgs::default().resolve_layers(task, &layers);
    }
});
