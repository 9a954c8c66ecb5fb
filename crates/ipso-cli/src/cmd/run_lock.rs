//! A run directory is one run's: an advisory lock (`.ipso.lock`, holding the holder's PID)
//! taken for the whole run, so a second run into the same `--out` is refused at once instead
//! of writing every record twice.

use anyhow::{Context, Result, bail};
use std::io::{Read, Seek, Write};
use std::path::Path;

/// The lock file's name inside a run directory.
pub const LOCK_FILE: &str = ".ipso.lock";

/// Held for the run: the lock is released when this is dropped (or the process ends).
#[derive(Debug)]
pub struct RunLock {
    _file: std::fs::File,
}

/// Create `dir` if needed and lock it for this run; `flag` (`--out`) names it in messages.
/// Another live run holding it: refused, naming that run's PID.
pub fn lock_run_dir(flag: &str, dir: &Path) -> Result<RunLock> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("{flag}: cannot create {}", dir.display()))?;
    let path = dir.join(LOCK_FILE);
    let mut file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .with_context(|| format!("{flag}: cannot create the lock file {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            let mut pid = String::new();
            let _ = file.read_to_string(&mut pid);
            let pid = pid.trim();
            let holder = if pid.is_empty() { "unknown" } else { pid };
            bail!(
                "{flag} {}: another ipso run (PID {holder}) is writing into this folder; \
                 wait for it to finish or choose another {flag}",
                dir.display()
            );
        }
        Err(std::fs::TryLockError::Error(e)) => {
            return Err(e).with_context(|| format!("{flag}: cannot lock {}", path.display()));
        }
    }
    let stamp = |f: &mut std::fs::File| -> std::io::Result<()> {
        f.set_len(0)?;
        f.rewind()?;
        writeln!(f, "{}", std::process::id())?;
        f.sync_data()
    };
    stamp(&mut file).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(RunLock { _file: file })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_with_the_holders_pid() {
        let d = std::env::temp_dir().join(format!("ipso-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        let held = lock_run_dir("--out", &d).unwrap();
        let err = lock_run_dir("--out", &d).unwrap_err().to_string();
        assert!(
            err.contains(&format!("PID {}", std::process::id())),
            "{err}"
        );
        assert!(err.contains("--out"), "{err}");
        drop(held);
        let again = lock_run_dir("--out", &d).unwrap();
        drop(again);
        std::fs::remove_dir_all(&d).unwrap();
    }
}
