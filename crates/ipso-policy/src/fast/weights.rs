//! Reading named f32 tensors (LeRobot names) into packed layers, checking every shape.

use std::path::Path;

use super::FastError;
use super::conv::{Conv, EVEN, ODD};
use super::gemm::PackedLinear;
use super::norm::GroupNormMish;

/// Prefix of the U-Net's tensors in a LeRobot `DiffusionPolicy` checkpoint.
pub const LEROBOT_PREFIX: &str = "diffusion.unet.";

/// A tensor as (shape, row-major values).
pub(crate) type Tensor = (Vec<usize>, Vec<f32>);

/// A source of named tensors, told the expected shape: `Ok(None)` when absent.
pub(crate) type Source<'a> = dyn FnMut(&str, &[usize]) -> Result<Option<Tensor>, FastError> + 'a;

/// Fetches tensors under a prefix and checks them against expected shapes.
pub(crate) struct Loader<'a> {
    prefix: &'a str,
    source: &'a mut Source<'a>,
}

impl<'a> Loader<'a> {
    /// Read tensors named `prefix + name` from `source`.
    pub(crate) fn new(prefix: &'a str, source: &'a mut Source<'a>) -> Self {
        Self { prefix, source }
    }

    /// The tensor `name` with exactly the shape `expected`, row-major.
    pub(crate) fn tensor(&mut self, name: &str, expected: &[usize]) -> Result<Vec<f32>, FastError> {
        let full = format!("{}{name}", self.prefix);
        let Some((shape, data)) = (self.source)(&full, expected)? else {
            return Err(FastError::Missing {
                name: full,
                expected: expected.to_vec(),
            });
        };
        if shape != expected {
            return Err(FastError::Shape {
                name: full,
                expected: expected.to_vec(),
                found: shape,
            });
        }
        let need: usize = shape.iter().product();
        if data.len() != need {
            return Err(FastError::Length {
                name: full,
                shape,
                len: data.len(),
                need,
            });
        }
        Ok(data)
    }

    /// `nn.Linear(k_in, n_out)` at `name`: weight (n_out, k_in), bias (n_out).
    pub(crate) fn linear(
        &mut self,
        name: &str,
        n_out: usize,
        k_in: usize,
    ) -> Result<(Vec<f32>, Vec<f32>), FastError> {
        let w = self.tensor(&format!("{name}.weight"), &[n_out, k_in])?;
        let b = self.tensor(&format!("{name}.bias"), &[n_out])?;
        Ok((w, b))
    }

    /// `nn.Linear` packed as `y = x W^T + b`.
    pub(crate) fn packed_linear(
        &mut self,
        name: &str,
        n_out: usize,
        k_in: usize,
    ) -> Result<PackedLinear, FastError> {
        let (w, b) = self.linear(name, n_out, k_in)?;
        Ok(PackedLinear::new(k_in, n_out, |p, j| w[j * k_in + p], &b))
    }

    /// `nn.Conv1d(c_in, c_out, k, stride, padding)` at `name`: weight (c_out, c_in, k).
    pub(crate) fn conv(
        &mut self,
        name: &str,
        c_in: usize,
        c_out: usize,
        k: usize,
        stride: usize,
        pad: usize,
    ) -> Result<Conv, FastError> {
        let w = self.tensor(&format!("{name}.weight"), &[c_out, c_in, k])?;
        let b = self.tensor(&format!("{name}.bias"), &[c_out])?;
        // GEMM row p = tap j, channel ci (tap-major, matching channels-last input rows).
        let lin = PackedLinear::new(
            k * c_in,
            c_out,
            |p, co| w[(co * c_in + p % c_in) * k + p / c_in],
            &b,
        );
        Ok(Conv {
            lin,
            c_in,
            taps: k,
            stride,
            pad,
            out_per_row: 1,
        })
    }

    /// `nn.ConvTranspose1d(c, c, 4, stride 2, padding 1)` at `name`: weight (c_in, c_out, 4).
    pub(crate) fn conv_transpose(&mut self, name: &str, c: usize) -> Result<Conv, FastError> {
        let w = self.tensor(&format!("{name}.weight"), &[c, c, 4])?;
        let b = self.tensor(&format!("{name}.bias"), &[c])?;
        // Output 2t gets x[t-1]·w[..3] + x[t]·w[..1]; output 2t+1 gets x[t]·w[..2] + x[t+1]·w[..0].
        let weight = |p: usize, col: usize| {
            let (tap, ci) = (p / c, p % c);
            let (odd, co) = (col / c, col % c);
            let k = if odd == 1 { ODD[tap] } else { EVEN[tap] };
            k.map_or(0.0, |k| w[(ci * c + co) * 4 + k])
        };
        let bias: Vec<f32> = b.iter().chain(b.iter()).copied().collect();
        Ok(Conv {
            lin: PackedLinear::new(3 * c, 2 * c, weight, &bias),
            c_in: c,
            taps: 3,
            stride: 1,
            pad: 1,
            out_per_row: 2,
        })
    }

    /// `nn.GroupNorm(groups, c)` at `name`, fused with the Mish after it.
    pub(crate) fn group_norm(
        &mut self,
        name: &str,
        groups: usize,
        c: usize,
    ) -> Result<GroupNormMish, FastError> {
        let gamma = self.tensor(&format!("{name}.weight"), &[c])?;
        let beta = self.tensor(&format!("{name}.bias"), &[c])?;
        Ok(GroupNormMish::new(groups, gamma, beta))
    }
}

/// Named f32 tensors of a safetensors file, as a [`Source`].
pub(crate) fn read_safetensors(path: &Path) -> Result<Vec<u8>, FastError> {
    std::fs::read(path).map_err(|cause| FastError::Io {
        path: path.to_path_buf(),
        cause,
    })
}

/// Look `name` up in parsed safetensors; non-f32 tensors are an error.
pub(crate) fn safetensors_get(
    st: &safetensors::SafeTensors<'_>,
    name: &str,
) -> Result<Option<Tensor>, FastError> {
    let Ok(view) = st.tensor(name) else {
        return Ok(None);
    };
    if view.dtype() != safetensors::Dtype::F32 {
        return Err(FastError::Dtype {
            name: name.to_string(),
            dtype: format!("{:?}", view.dtype()),
        });
    }
    let data = view
        .data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    Ok(Some((view.shape().to_vec(), data)))
}
