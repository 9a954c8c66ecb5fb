//! Results files: one JSON object per line, appended as trials finish, so an interrupted run
//! resumes without redoing or losing finished trials.

use serde::Serialize;
use serde::de::DeserializeOwned;
use std::io::Write;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Errors reading or writing results.
#[derive(Debug, Error)]
pub enum ResultsError {
    /// File I/O failed.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A line is not a valid record.
    #[error("{path}:{line}: not a valid result record: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Parser message.
        msg: String,
    },
}

/// Read every record of a JSONL file (missing file: none). A truncated last line (a run killed
/// mid-write) is dropped; any other bad line is an error.
pub fn read_jsonl<T: DeserializeOwned>(path: &Path) -> Result<Vec<T>, ResultsError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(cause) => {
            return Err(ResultsError::Io {
                path: path.to_path_buf(),
                cause,
            });
        }
    };
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(v) => out.push(v),
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => break,
            Err(e) => {
                return Err(ResultsError::Parse {
                    path: path.to_path_buf(),
                    line: i + 1,
                    msg: e.to_string(),
                });
            }
        }
    }
    Ok(out)
}

/// Append one record as a line.
pub fn append_jsonl<T: Serialize>(path: &Path, record: &T) -> Result<(), ResultsError> {
    let io = |cause| ResultsError::Io {
        path: path.to_path_buf(),
        cause,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(io)?;
    let line = serde_json::to_string(record).expect("records serialise");
    writeln!(f, "{line}").map_err(io)
}

/// A results line that belongs to one trial.
pub trait TrialLine {
    /// The trial's index.
    fn trial(&self) -> usize;
}

/// Resume a per-trial JSONL file: read it, keep the lines of trials `keep` accepts (at most
/// one per trial, the first), and rewrite the file with exactly those — dropping a line cut
/// off by an interrupted run — through a temporary file and a rename, so a kill during the
/// rewrite loses nothing. Returns the kept lines.
pub fn resume_jsonl<T>(path: &Path, keep: impl Fn(usize) -> bool) -> Result<Vec<T>, ResultsError>
where
    T: Serialize + DeserializeOwned + TrialLine,
{
    let mut lines: Vec<T> = read_jsonl(path)?;
    let mut seen = std::collections::HashSet::new();
    lines.retain(|l| keep(l.trial()) && seen.insert(l.trial()));
    let io = |cause| ResultsError::Io {
        path: path.to_path_buf(),
        cause,
    };
    let tmp = path.with_extension("jsonl.tmp");
    let mut text = String::new();
    for l in &lines {
        text.push_str(&serde_json::to_string(l).expect("records serialise"));
        text.push('\n');
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct Line {
        trial: usize,
        v: f64,
    }

    impl TrialLine for Line {
        fn trial(&self) -> usize {
            self.trial
        }
    }

    #[test]
    fn resume_keeps_finished_trials_once_and_drops_a_cut_line() {
        let path = std::env::temp_dir().join(format!("ipso-resume-{}.jsonl", std::process::id()));
        std::fs::write(
            &path,
            "{\"trial\":0,\"v\":1.0}\n{\"trial\":2,\"v\":3.0}\n{\"trial\":0,\"v\":9.0}\n{\"trial\":5,\"v\":",
        )
        .unwrap();
        let kept: Vec<Line> = resume_jsonl(&path, |t| t < 4).unwrap();
        assert_eq!(kept, [Line { trial: 0, v: 1.0 }, Line { trial: 2, v: 3.0 }]);
        let again: Vec<Line> = read_jsonl(&path).unwrap();
        assert_eq!(again, kept, "the file holds exactly the kept lines");
        std::fs::remove_file(&path).unwrap();
    }
}
