//! The U-Net itself: step embedding, down stages, middle, up stages with skips, final conv.

use super::blocks::{ConvBlock, ResBlock};
use crate::config::UnetConfig;
use burn::module::Module;
use burn::nn::conv::{Conv1d, Conv1dConfig, ConvTranspose1d, ConvTranspose1dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig1d};
use burn::tensor::activation::mish;
use burn::tensor::{Device, Tensor, TensorData};

/// One down stage: two residual blocks, then a stride-2 convolution except on the last stage.
#[derive(Module, Debug)]
pub struct DownStage {
    /// Res(in → out).
    pub res1: ResBlock,
    /// Res(out → out).
    pub res2: ResBlock,
    /// Conv1d(out, out, 3, stride 2, padding 1), absent on the last stage.
    pub downsample: Option<Conv1d>,
}

/// One up stage: concat skip, two residual blocks, then a stride-2 transposed convolution.
#[derive(Module, Debug)]
pub struct UpStage {
    /// Res(2·out → in).
    pub res1: ResBlock,
    /// Res(in → in).
    pub res2: ResBlock,
    /// ConvTranspose1d(in, in, 4, stride 2, padding 1).
    pub upsample: Option<ConvTranspose1d>,
}

/// The conditional U-Net1D: predicts the noise of a noisy action sequence.
#[derive(Module, Debug)]
pub struct ConditionalUnet1d {
    /// Step encoder Linear(d, 4d).
    pub step_lin1: Linear,
    /// Step encoder Linear(4d, d).
    pub step_lin2: Linear,
    /// Down stages.
    pub down: Vec<DownStage>,
    /// Two middle residual blocks.
    pub mid: Vec<ResBlock>,
    /// Up stages.
    pub up: Vec<UpStage>,
    /// Final Conv1dBlock(d0, d0, k).
    pub final_block: ConvBlock,
    /// Final Conv1d(d0, A, 1).
    pub final_conv: Conv1d,
    /// Width of the sinusoidal step embedding.
    pub step_embed_dim: usize,
}

/// Sinusoidal embedding of diffusion steps (sin first), (B,) → (B, dim) row-major.
pub fn step_embedding(timesteps: &[f32], dim: usize) -> Vec<f32> {
    let half = dim / 2;
    let scale = (10000f64).ln() / (half as f64 - 1.0);
    let freqs: Vec<f64> = (0..half).map(|i| (-(i as f64) * scale).exp()).collect();
    let mut out = Vec::with_capacity(timesteps.len() * dim);
    for &t in timesteps {
        // Computed like the reference in f32: t * f rounded to f32 before sin/cos.
        let args: Vec<f32> = freqs.iter().map(|&f| t * f as f32).collect();
        out.extend(args.iter().map(|a| a.sin()));
        out.extend(args.iter().map(|a| a.cos()));
    }
    out
}

impl ConditionalUnet1d {
    /// Build the network for `cfg` with default parameters (seed them with
    /// [`super::reset_parameters`]).
    pub fn new(cfg: &UnetConfig, device: &Device) -> Self {
        let d = cfg.step_embed_dim;
        let film = cfg.film_dim();
        let (k, g) = (cfg.kernel_size, cfg.n_groups);
        let mut dims = vec![cfg.action_dim];
        dims.extend(&cfg.down_dims);
        let pairs: Vec<(usize, usize)> = dims.windows(2).map(|w| (w[0], w[1])).collect();
        let n = pairs.len();
        let down = pairs
            .iter()
            .enumerate()
            .map(|(i, &(ci, co))| DownStage {
                res1: ResBlock::new(ci, co, film, k, g, device),
                res2: ResBlock::new(co, co, film, k, g, device),
                downsample: (i + 1 < n).then(|| {
                    Conv1dConfig::new(co, co, 3)
                        .with_stride(2)
                        .with_padding(PaddingConfig1d::Explicit(1, 1))
                        .init(device)
                }),
            })
            .collect();
        let last = *cfg.down_dims.last().expect("validated config");
        let mid = (0..2)
            .map(|_| ResBlock::new(last, last, film, k, g, device))
            .collect();
        let up = pairs[1..]
            .iter()
            .rev()
            .map(|&(ci, co)| UpStage {
                res1: ResBlock::new(2 * co, ci, film, k, g, device),
                res2: ResBlock::new(ci, ci, film, k, g, device),
                upsample: Some(
                    ConvTranspose1dConfig::new([ci, ci], 4)
                        .with_stride(2)
                        .with_padding(1)
                        .init(device),
                ),
            })
            .collect();
        let d0 = cfg.down_dims[0];
        Self {
            step_lin1: LinearConfig::new(d, 4 * d).init(device),
            step_lin2: LinearConfig::new(4 * d, d).init(device),
            down,
            mid,
            up,
            final_block: ConvBlock::new(d0, d0, k, g, device),
            final_conv: Conv1dConfig::new(d0, cfg.action_dim, 1).init(device),
            step_embed_dim: d,
        }
    }

    /// ε̂ for `sample` (B, T, A), diffusion steps `timesteps` (B values) and `global_cond`
    /// (B, C) → (B, T, A).
    pub fn forward(
        &self,
        sample: Tensor<3>,
        timesteps: &[f32],
        global_cond: Tensor<2>,
    ) -> Tensor<3> {
        let device = sample.device();
        let b = timesteps.len();
        let emb = Tensor::<2>::from_data(
            TensorData::new(
                step_embedding(timesteps, self.step_embed_dim),
                [b, self.step_embed_dim],
            ),
            &device,
        );
        let emb = self.step_lin2.forward(mish(self.step_lin1.forward(emb)));
        let cond = mish(Tensor::cat(vec![emb, global_cond], 1));
        let mut x = sample.swap_dims(1, 2);
        let mut skips = Vec::with_capacity(self.down.len());
        for stage in &self.down {
            x = stage.res1.forward(x, cond.clone());
            x = stage.res2.forward(x, cond.clone());
            skips.push(x.clone());
            if let Some(ds) = &stage.downsample {
                x = ds.forward(x);
            }
        }
        for block in &self.mid {
            x = block.forward(x, cond.clone());
        }
        for stage in &self.up {
            let skip = skips.pop().expect("one skip per down stage");
            x = Tensor::cat(vec![x, skip], 1);
            x = stage.res1.forward(x, cond.clone());
            x = stage.res2.forward(x, cond.clone());
            if let Some(us) = &stage.upsample {
                x = us.forward(x);
            }
        }
        let x = self.final_conv.forward(self.final_block.forward(x));
        x.swap_dims(1, 2)
    }
}
