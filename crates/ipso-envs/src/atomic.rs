//! The one way the project writes a file: nothing partial is ever left at the target path.
//!
//! [`write_with`] writes into a temporary file in the target's folder, flushes, checks every
//! error, syncs and renames it over the target (then syncs the folder). On any failure the
//! temporary file is removed and the error names the target. A target that exists and is not
//! a regular file (a device such as `/dev/full`, a pipe) is written in place, with the same
//! checks, since it cannot be renamed over. [`append_line`] is the append-only counterpart
//! for JSONL logs: each line is written whole, flushed and synced, or the call fails.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A write that did not reach the disk whole.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {}: {source}", path.display())]
pub struct WriteError {
    /// The file the caller asked for (never the temporary one).
    pub path: PathBuf,
    /// What failed.
    #[source]
    pub source: std::io::Error,
}

impl WriteError {
    fn new(path: &Path, source: std::io::Error) -> Self {
        Self {
            path: path.to_path_buf(),
            source,
        }
    }
}

/// Write `bytes` to `path` atomically (see the module's doc); parent folders are created.
pub fn write(path: impl AsRef<Path>, bytes: impl AsRef<[u8]>) -> Result<(), WriteError> {
    let bytes = bytes.as_ref();
    write_with(path, |w| w.write_all(bytes))
}

/// Write to `path` atomically whatever `fill` writes into the (buffered) writer it is given.
pub fn write_with(
    path: impl AsRef<Path>,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let path = path.as_ref();
    let e = |source| WriteError::new(path, source);
    if let Ok(meta) = std::fs::metadata(path)
        && !meta.is_file()
    {
        if meta.is_dir() {
            return Err(e(std::io::Error::other("it is a directory")));
        }
        return write_in_place(path, fill).map_err(e);
    }
    let dir = match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(d) => {
            std::fs::create_dir_all(d).map_err(e)?;
            d.to_path_buf()
        }
        None => PathBuf::from("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| e(std::io::Error::other("the path names no file")))?;
    let tmp = dir.join(format!(
        ".{}.tmp-{}",
        name.to_string_lossy(),
        std::process::id()
    ));
    let guard = TempGuard(Some(tmp.clone()));
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(&tmp)
        .map_err(e)?;
    let mut w = BufWriter::new(file);
    fill(&mut w).map_err(e)?;
    let file = w.into_inner().map_err(|err| e(err.into_error()))?;
    file.sync_all().map_err(e)?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(e)?;
    guard.disarm();
    sync_dir(&dir).map_err(e)
}

/// Append one line (a newline is added) to `path`, creating it; flushed and synced.
pub fn append_line(path: impl AsRef<Path>, line: &str) -> Result<(), WriteError> {
    let path = path.as_ref();
    let e = |source| WriteError::new(path, source);
    if let Some(d) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(d).map_err(e)?;
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(e)?;
    let mut buf = Vec::with_capacity(line.len() + 1);
    buf.extend_from_slice(line.as_bytes());
    buf.push(b'\n');
    f.write_all(&buf).map_err(e)?;
    f.flush().map_err(e)?;
    f.sync_data().map_err(e)
}

/// Write into an existing non-regular file (a device, a pipe), checking every step.
fn write_in_place(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let file = std::fs::OpenOptions::new().write(true).open(path)?;
    let mut w = BufWriter::new(file);
    fill(&mut w)?;
    let file = w.into_inner().map_err(|err| err.into_error())?;
    // A device may not support syncing (EINVAL); a failed write has been reported already.
    match file.sync_all() {
        Err(err) if err.raw_os_error() == Some(22) => Ok(()),
        other => other,
    }
}

/// Sync a folder so that a rename in it survives a crash.
fn sync_dir(dir: &Path) -> std::io::Result<()> {
    match std::fs::File::open(dir)?.sync_all() {
        Err(err) if err.raw_os_error() == Some(22) => Ok(()),
        other => other,
    }
}

/// Removes the temporary file unless the write succeeded.
struct TempGuard(Option<PathBuf>);

impl TempGuard {
    fn disarm(mut self) {
        self.0 = None;
    }
}

impl Drop for TempGuard {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// A folder (a Zarr store) built beside its target and moved into place whole by
/// [`StagedDir::commit`]; dropped uncommitted, it is removed, so a failed build leaves nothing.
#[derive(Debug)]
pub struct StagedDir {
    target: PathBuf,
    tmp: PathBuf,
    done: bool,
}

impl StagedDir {
    /// Start building `target` in a fresh temporary folder next to it.
    pub fn new(target: impl AsRef<Path>) -> Result<Self, WriteError> {
        let target = target.as_ref().to_path_buf();
        let e = |source| WriteError::new(&target, source);
        let name = target
            .file_name()
            .ok_or_else(|| e(std::io::Error::other("the path names no folder")))?
            .to_string_lossy()
            .to_string();
        let parent = match target.parent().filter(|d| !d.as_os_str().is_empty()) {
            Some(d) => d.to_path_buf(),
            None => PathBuf::from("."),
        };
        let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(e)?;
        }
        std::fs::create_dir_all(&tmp).map_err(e)?;
        Ok(Self {
            target,
            tmp,
            done: false,
        })
    }

    /// The temporary folder to build in.
    pub fn path(&self) -> &Path {
        &self.tmp
    }

    /// Move the built folder to the target, replacing what is there (the old folder is moved
    /// aside first and removed only once the new one is in place).
    pub fn commit(mut self) -> Result<(), WriteError> {
        let e = |source| WriteError::new(&self.target, source);
        let aside = self.tmp.with_file_name(
            self.tmp
                .file_name()
                .map(|n| n.to_string_lossy().replace(".tmp-", ".old-"))
                .unwrap_or_default(),
        );
        let had_old = self.target.exists();
        if had_old {
            std::fs::rename(&self.target, &aside).map_err(e)?;
        }
        if let Err(err) = std::fs::rename(&self.tmp, &self.target) {
            if had_old {
                let _ = std::fs::rename(&aside, &self.target);
            }
            return Err(e(err));
        }
        self.done = true;
        if had_old {
            std::fs::remove_dir_all(&aside).map_err(e)?;
        }
        let parent = self.target.parent().filter(|d| !d.as_os_str().is_empty());
        sync_dir(parent.unwrap_or(Path::new("."))).map_err(e)
    }
}

impl Drop for StagedDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ipso-atomic-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn listing(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn writes_whole_and_replaces() {
        let d = scratch("whole");
        let p = d.join("sub/a.json");
        write(&p, b"first").unwrap();
        write(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(listing(&d.join("sub")), ["a.json"]);
    }

    #[test]
    fn a_failed_fill_leaves_the_old_file_and_no_temporary() {
        let d = scratch("fail");
        let p = d.join("a.png");
        write(&p, b"old").unwrap();
        let err = write_with(&p, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("disk full"))
        })
        .unwrap_err();
        assert!(err.to_string().contains("a.png"), "{err}");
        assert!(err.to_string().contains("disk full"), "{err}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(listing(&d), ["a.png"]);
    }

    #[test]
    fn a_full_device_is_an_error() {
        let err = write("/dev/full", vec![0u8; 100_000]).unwrap_err();
        assert!(err.to_string().contains("/dev/full"), "{err}");
        let err = append_line("/dev/full", "{}").unwrap_err();
        assert!(err.to_string().contains("/dev/full"), "{err}");
    }

    #[test]
    fn a_directory_is_refused() {
        let d = scratch("dir");
        let err = write(&d, b"x").unwrap_err();
        assert!(err.to_string().contains("directory"), "{err}");
    }

    #[test]
    fn lines_are_appended() {
        let d = scratch("append");
        let p = d.join("log.jsonl");
        append_line(&p, "1").unwrap();
        append_line(&p, "2").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "1\n2\n");
    }

    #[test]
    fn a_staged_folder_appears_whole_or_not_at_all() {
        let d = scratch("staged");
        let target = d.join("store.zarr");
        let staged = StagedDir::new(&target).unwrap();
        std::fs::write(staged.path().join("a"), b"1").unwrap();
        drop(staged);
        assert!(
            listing(&d).is_empty(),
            "an uncommitted build leaves nothing"
        );
        let staged = StagedDir::new(&target).unwrap();
        std::fs::write(staged.path().join("a"), b"1").unwrap();
        staged.commit().unwrap();
        let staged = StagedDir::new(&target).unwrap();
        std::fs::write(staged.path().join("b"), b"2").unwrap();
        staged.commit().unwrap();
        assert_eq!(listing(&d), ["store.zarr"]);
        assert_eq!(listing(&target), ["b"], "the old folder is replaced whole");
    }
}
