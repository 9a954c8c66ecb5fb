//! Errors of the image encoder: building it from named tensors and checking its inputs.

/// Why an [`super::RgbEncoder`] could not be built or run.
#[derive(Debug, thiserror::Error)]
pub enum VisionError {
    /// The configuration does not describe a buildable encoder.
    #[error("invalid image encoder config: {0}")]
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
    /// A tensor holds NaN or infinity, or fewer/more values than its shape needs.
    #[error("tensor `{name}`: {msg}")]
    BadValues {
        /// Full tensor name.
        name: String,
        /// What is wrong (e.g. the first non-finite value and its index).
        msg: String,
    },
    /// An observation image of the wrong size or channel count.
    #[error(
        "image batch has shape {found:?} (N, C, H, W), the encoder expects (N, {channels}, {height}, {width})"
    )]
    Image {
        /// Shape given, (N, C, H, W).
        found: [usize; 4],
        /// Channels the encoder reads.
        channels: usize,
        /// Image height, pixels.
        height: usize,
        /// Image width, pixels.
        width: usize,
    },
    /// A buffer length disagrees with the shape it is said to have, or a crop is out of range.
    #[error("input `{what}`: {msg}")]
    Input {
        /// Which argument.
        what: &'static str,
        /// What is wrong.
        msg: String,
    },
    /// NaN or infinity in an input.
    #[error("non-finite value in {what} (index {index})")]
    NonFinite {
        /// Which argument.
        what: &'static str,
        /// Index of the first bad value.
        index: usize,
    },
}

/// Fail with [`VisionError::NonFinite`] when a value of `values` is NaN or infinite.
pub(crate) fn check_finite(what: &'static str, values: &[f32]) -> Result<(), VisionError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(VisionError::NonFinite { what, index }),
        None => Ok(()),
    }
}
