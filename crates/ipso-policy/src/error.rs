//! The policy crate's error type: every failure names the file, tensor or value at fault.

use std::path::PathBuf;
use thiserror::Error;

/// Errors of loading, saving, training and sampling policies.
#[derive(Debug, Error)]
pub enum PolicyError {
    /// A file could not be read or written.
    #[error("{path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        cause: std::io::Error,
    },
    /// A safetensors file is truncated, corrupted or holds an unsupported type.
    #[error("{path}: not a valid safetensors file: {msg}")]
    Safetensors {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        msg: String,
    },
    /// A tensor the network needs is absent.
    #[error("missing tensor `{0}` (does the config match the weights?)")]
    MissingTensor(String),
    /// A tensor has another shape than the config implies.
    #[error("tensor `{name}` has shape {found:?}, the config implies {expected:?}")]
    ShapeMismatch {
        /// Tensor name.
        name: String,
        /// Shape the config implies.
        expected: Vec<usize>,
        /// Shape in the file.
        found: Vec<usize>,
    },
    /// The weights hold U-Net tensors the config does not use.
    #[error("unexpected tensors for this config: {0:?} (does the config match the weights?)")]
    UnexpectedTensors(Vec<String>),
    /// A JSON or TOML file is malformed.
    #[error("{path}: {msg}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Parser message.
        msg: String,
    },
    /// Settings that cannot work together.
    #[error("invalid configuration: {0}")]
    Config(String),
    /// NaN or infinity in an input.
    #[error("non-finite value in {0}")]
    NonFinite(String),
    /// Inputs of the wrong size.
    #[error("shape error: {0}")]
    Shape(String),
    /// The fast inference path rejected the weights or inputs.
    #[error(transparent)]
    Fast(#[from] crate::fast::FastError),
    /// The image encoder rejected its weights or inputs.
    #[error(transparent)]
    Vision(#[from] crate::vision::VisionError),
    /// A dataset problem.
    #[error(transparent)]
    Data(#[from] ipso_data::episodes::EpisodeError),
}

/// Result alias of this crate.
pub type Result<T> = std::result::Result<T, PolicyError>;

/// Wrap an I/O error with its path.
pub(crate) fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> PolicyError + '_ {
    move |cause| PolicyError::Io {
        path: path.to_path_buf(),
        cause,
    }
}

/// Write `bytes` to `path` atomically ([`ipso_data::atomic`]), naming the file on failure.
pub(crate) fn write_file(path: &std::path::Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    ipso_data::atomic::write(path, bytes).map_err(|e| PolicyError::Io {
        path: e.path,
        cause: e.source,
    })
}

/// Fail when any value is NaN or infinite.
pub fn check_finite(what: &str, values: &[f32]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(PolicyError::NonFinite(format!(
            "{what} (index {i}: {})",
            values[i]
        ))),
        None => Ok(()),
    }
}
