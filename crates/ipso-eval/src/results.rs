//! Results files: one JSON object per line, appended as trials finish, so an interrupted run
//! resumes without redoing or losing finished trials.

use serde::Serialize;
use serde::de::DeserializeOwned;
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
    /// Two records of one trial disagree (two runs wrote into one folder).
    #[error(
        "{path}: trial {trial} is recorded twice with different results; \
         two runs wrote into this folder: remove it or choose another --out"
    )]
    Conflict {
        /// The file.
        path: PathBuf,
        /// The trial.
        trial: usize,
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

/// Append one record as a line, flushed and synced (see [`ipso_envs::atomic::append_line`]).
pub fn append_jsonl<T: Serialize>(path: &Path, record: &T) -> Result<(), ResultsError> {
    let line = serde_json::to_string(record).expect("records serialise");
    ipso_envs::atomic::append_line(path, &line).map_err(|e| ResultsError::Io {
        path: path.to_path_buf(),
        cause: e.source,
    })
}

/// A results line that belongs to one trial.
pub trait TrialLine {
    /// The trial's index.
    fn trial(&self) -> usize;
}

/// What a resume does with two records of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Duplicates {
    /// Keep one if they are equal; refuse ([`ResultsError::Conflict`]) if they differ.
    Refuse,
    /// Keep the first (for records that legitimately differ between runs, such as timings).
    KeepFirst,
}

/// Resume a per-trial JSONL file: read it, keep the lines of trials `keep` accepts (one per
/// trial; two that disagree are refused), and rewrite the file with exactly those — dropping
/// a line cut off by an interrupted run — atomically, so a kill during the rewrite loses
/// nothing. Returns the kept lines.
pub fn resume_jsonl<T>(path: &Path, keep: impl Fn(usize) -> bool) -> Result<Vec<T>, ResultsError>
where
    T: Serialize + DeserializeOwned + TrialLine,
{
    resume_jsonl_with(path, keep, Duplicates::Refuse)
}

/// [`resume_jsonl`] with a choice of what to do with duplicates.
pub fn resume_jsonl_with<T>(
    path: &Path,
    keep: impl Fn(usize) -> bool,
    duplicates: Duplicates,
) -> Result<Vec<T>, ResultsError>
where
    T: Serialize + DeserializeOwned + TrialLine,
{
    let lines: Vec<T> = read_jsonl(path)?;
    let mut seen = std::collections::HashMap::new();
    let mut kept = Vec::new();
    for l in lines {
        if !keep(l.trial()) {
            continue;
        }
        let text = serde_json::to_string(&l).expect("records serialise");
        match seen.get(&l.trial()) {
            None => {
                seen.insert(l.trial(), text);
                kept.push(l);
            }
            Some(first) if *first != text && duplicates == Duplicates::Refuse => {
                return Err(ResultsError::Conflict {
                    path: path.to_path_buf(),
                    trial: l.trial(),
                });
            }
            Some(_) => {}
        }
    }
    let mut text = String::new();
    for l in &kept {
        text.push_str(&seen[&l.trial()]);
        text.push('\n');
    }
    ipso_envs::atomic::write(path, text).map_err(|e| ResultsError::Io {
        path: path.to_path_buf(),
        cause: e.source,
    })?;
    Ok(kept)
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
        let text = "{\"trial\":0,\"v\":1.0}\n{\"trial\":2,\"v\":3.0}\n{\"trial\":0,\"v\":9.0}\n{\"trial\":5,\"v\":";
        std::fs::write(&path, text).unwrap();
        // Two disagreeing records of trial 0: refused, naming the trial, the file untouched.
        let err = resume_jsonl::<Line>(&path, |t| t < 4).unwrap_err();
        assert!(
            err.to_string().contains("trial 0 is recorded twice"),
            "{err}"
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
        // Timings may differ between runs: the first is kept.
        let kept: Vec<Line> = resume_jsonl_with(&path, |t| t < 4, Duplicates::KeepFirst).unwrap();
        assert_eq!(kept, [Line { trial: 0, v: 1.0 }, Line { trial: 2, v: 3.0 }]);
        // An equal duplicate is kept once.
        std::fs::write(&path, "{\"trial\":1,\"v\":2.0}\n{\"trial\":1,\"v\":2.0}\n").unwrap();
        let once: Vec<Line> = resume_jsonl(&path, |_| true).unwrap();
        assert_eq!(once, [Line { trial: 1, v: 2.0 }]);
        std::fs::write(&path, text).unwrap();
        let kept: Vec<Line> = resume_jsonl_with(&path, |t| t < 4, Duplicates::KeepFirst).unwrap();
        assert_eq!(kept, [Line { trial: 0, v: 1.0 }, Line { trial: 2, v: 3.0 }]);
        let again: Vec<Line> = read_jsonl(&path).unwrap();
        assert_eq!(again, kept, "the file holds exactly the kept lines");
        std::fs::remove_file(&path).unwrap();
    }
}
