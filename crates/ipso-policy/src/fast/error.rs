//! Errors of the fast inference path: loading weights and checking inputs.

use std::path::PathBuf;

/// Why a [`super::FastUnet`] could not be built or run.
#[derive(Debug, thiserror::Error)]
pub enum FastError {
    /// The configuration does not describe a buildable network.
    #[error("invalid U-Net config: {0}")]
    Config(String),
    /// A tensor the configuration needs is absent.
    #[error("missing tensor `{name}` (expected shape {expected:?})")]
    Missing {
        /// Full tensor name.
        name: String,
        /// Shape the configuration implies.
        expected: Vec<usize>,
    },
    /// A tensor has another shape than the configuration implies.
    #[error("tensor `{name}` has shape {found:?}, expected {expected:?}")]
    Shape {
        /// Full tensor name.
        name: String,
        /// Shape the configuration implies.
        expected: Vec<usize>,
        /// Shape in the weights.
        found: Vec<usize>,
    },
    /// A tensor's data length disagrees with its own shape.
    #[error("tensor `{name}` holds {len} values, but its shape {shape:?} needs {need}")]
    Length {
        /// Full tensor name.
        name: String,
        /// Declared shape.
        shape: Vec<usize>,
        /// Number of values present.
        len: usize,
        /// Number of values the shape needs.
        need: usize,
    },
    /// A tensor is not stored as f32.
    #[error("tensor `{name}` has dtype {dtype}, expected F32")]
    Dtype {
        /// Full tensor name.
        name: String,
        /// The dtype found, as safetensors names it.
        dtype: String,
    },
    /// The weights file could not be read.
    #[error("reading {path}: {cause}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        cause: std::io::Error,
    },
    /// The weights file is not valid safetensors.
    #[error("parsing safetensors file {path}: {message}")]
    Format {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// A forward input has the wrong number of values for the batch.
    #[error("input `{what}` has {found} values, expected {expected}")]
    Input {
        /// Which argument.
        what: &'static str,
        /// Values expected for the batch and config.
        expected: usize,
        /// Values given.
        found: usize,
    },
}
