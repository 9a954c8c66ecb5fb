//! What the binary's tests share: running `ipso` (never a panic) and a fresh scratch folder.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root, where the default model paths resolve.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// Run `ipso ARGS` in `cwd` (the test's own folder when None): exit code, stdout, stderr.
/// Fails the test on a panic.
pub fn ipso_in(cwd: Option<&Path>, args: &[&str]) -> (i32, String, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ipso"));
    cmd.args(args);
    if let Some(dir) = cwd {
        cmd.current_dir(dir);
    }
    let out = cmd.output().expect("the binary runs");
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!stderr.contains("panicked"), "panic: {stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    (out.status.code().unwrap_or(-1), stdout, stderr)
}

/// A fresh, empty folder for one test, named after the process and `name`.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ipso-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small maze demonstration store (40 episodes of seed 0, made by `ipso collect maze`) in
/// `dir`, for tests that train: the full store is generated data, not part of the repository.
pub fn maze_store(dir: &Path) -> PathBuf {
    let store = dir.join("maze.zarr");
    let (code, _, err) = ipso_in(
        None,
        &[
            "collect",
            "maze",
            "--episodes",
            "40",
            "--out",
            store.to_str().unwrap(),
        ],
    );
    assert_eq!(code, 0, "{err}");
    store
}

/// Fail the test unless each of `files` (paths relative to both folders) has the same bytes in
/// `a` and in `b`.
pub fn assert_same_files<P: AsRef<Path>>(a: &Path, b: &Path, files: impl IntoIterator<Item = P>) {
    for f in files {
        let f = f.as_ref();
        let read = |d: &Path| {
            std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{}: {e}", d.join(f).display()))
        };
        assert!(
            read(a) == read(b),
            "{} differs between {} and {}",
            f.display(),
            a.display(),
            b.display()
        );
    }
}
