//! The U-Net's building blocks: Conv1d → GroupNorm → Mish, and the FiLM-conditioned
//! residual block.

use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig};
use burn::nn::{GroupNorm, GroupNormConfig, Linear, LinearConfig, PaddingConfig1d};
use burn::tensor::activation::mish;
use burn::tensor::{Device, Tensor};

/// Conv1d(k, padding k/2) → GroupNorm(groups) → Mish.
#[derive(Module, Debug)]
pub struct ConvBlock {
    /// The convolution, weight (out, in, k).
    pub conv: Conv1d,
    /// Group normalisation over `out` channels.
    pub norm: GroupNorm,
}

impl ConvBlock {
    /// Build a block with default (unseeded) parameters; `init::reset_parameters` seeds them.
    pub fn new(c_in: usize, c_out: usize, kernel: usize, groups: usize, device: &Device) -> Self {
        Self {
            conv: Conv1dConfig::new(c_in, c_out, kernel)
                .with_padding(PaddingConfig1d::Explicit(kernel / 2, kernel / 2))
                .init(device),
            norm: GroupNormConfig::new(groups, c_out).init(device),
        }
    }

    /// x (B, C_in, T) → (B, C_out, T).
    pub fn forward(&self, x: Tensor<3>) -> Tensor<3> {
        mish(self.norm.forward(self.conv.forward(x)))
    }
}

/// Residual block: h = conv2(scale ⊙ conv1(x) + bias) + res(x), with (scale, bias) from
/// a linear map of Mish(cond) (FiLM, no "1 +" on the scale).
#[derive(Module, Debug)]
pub struct ResBlock {
    /// First conv block (in → out).
    pub conv1: ConvBlock,
    /// Second conv block (out → out).
    pub conv2: ConvBlock,
    /// FiLM generator: Linear(film_dim → 2·out) applied to Mish(cond).
    pub cond: Linear,
    /// 1×1 convolution on the skip path when in ≠ out.
    pub residual: Option<Conv1d>,
    /// Output channels.
    pub out_channels: usize,
}

impl ResBlock {
    /// Build a block for `c_in → c_out` conditioned on a `film_dim`-wide vector.
    pub fn new(
        c_in: usize,
        c_out: usize,
        film_dim: usize,
        kernel: usize,
        groups: usize,
        device: &Device,
    ) -> Self {
        Self {
            conv1: ConvBlock::new(c_in, c_out, kernel, groups, device),
            conv2: ConvBlock::new(c_out, c_out, kernel, groups, device),
            cond: LinearConfig::new(film_dim, 2 * c_out).init(device),
            residual: (c_in != c_out).then(|| Conv1dConfig::new(c_in, c_out, 1).init(device)),
            out_channels: c_out,
        }
    }

    /// x (B, C_in, T), `mish_cond` = Mish(cond) (B, F) → (B, C_out, T).
    pub fn forward(&self, x: Tensor<3>, mish_cond: Tensor<2>) -> Tensor<3> {
        let h = self.conv1.forward(x.clone());
        let film = self.cond.forward(mish_cond);
        let scale = film
            .clone()
            .narrow(1, 0, self.out_channels)
            .unsqueeze_dim::<3>(2);
        let bias = film
            .narrow(1, self.out_channels, self.out_channels)
            .unsqueeze_dim::<3>(2);
        let h = self.conv2.forward(h * scale + bias);
        let skip = match &self.residual {
            Some(r) => r.forward(x),
            None => x,
        };
        h + skip
    }
}
