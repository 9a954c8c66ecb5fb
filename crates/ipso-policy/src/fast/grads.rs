//! Parameter gradients of the whole network: accumulators shaped like the packed layers, their
//! sum over batch chunks, and the export to named tensor order and layout.
//!
//! The exported order is the order in which [`FastUnet`] reads its tensors
//! ([`FastUnet::tensor_shapes`]), which is also burn's module visit order of
//! `ConditionalUnet1d` (`param_values`): step encoder, down stages (res blocks: conv1 conv,
//! conv1 norm, conv2 conv, conv2 norm, cond encoder, residual conv; then the downsample), middle
//! blocks, up stages, final conv block, final 1x1 conv; weight before bias. Layouts are burn's:
//! Linear weights (in, out); Conv1d (out, in, k); ConvTranspose1d (in, out, k); GroupNorm γ, β.

use super::conv::{Conv, EVEN, ODD};
use super::grad_conv::LinGrad;
use super::norm::GroupNormMish;
use super::unet::{FastUnet, ResBlock};

/// ∂γ, ∂β of one GroupNorm.
#[derive(Clone)]
pub(crate) struct GnGrad {
    /// ∂L/∂γ.
    pub(crate) g: Vec<f32>,
    /// ∂L/∂β.
    pub(crate) b: Vec<f32>,
}

impl GnGrad {
    fn zeros(gn: &GroupNormMish) -> Self {
        let c = gn.gamma.len();
        Self {
            g: vec![0.0; c],
            b: vec![0.0; c],
        }
    }
}

/// Gradients of one residual block (its FiLM encoder's live in the combined FiLM layer's).
#[derive(Clone)]
pub(crate) struct BlockGrad {
    /// First convolution.
    pub(crate) conv1: LinGrad,
    /// First GroupNorm.
    pub(crate) gn1: GnGrad,
    /// Second convolution.
    pub(crate) conv2: LinGrad,
    /// Second GroupNorm.
    pub(crate) gn2: GnGrad,
    /// 1x1 residual convolution, when the block has one.
    pub(crate) residual: Option<LinGrad>,
}

impl BlockGrad {
    fn zeros(b: &ResBlock) -> Self {
        Self {
            conv1: LinGrad::zeros(&b.conv1.lin),
            gn1: GnGrad::zeros(&b.gn1),
            conv2: LinGrad::zeros(&b.conv2.lin),
            gn2: GnGrad::zeros(&b.gn2),
            residual: b.residual.as_ref().map(|c| LinGrad::zeros(&c.lin)),
        }
    }

    fn add(&mut self, o: &BlockGrad) {
        add(&mut self.conv1.w, &o.conv1.w);
        add(&mut self.conv1.b, &o.conv1.b);
        add(&mut self.gn1.g, &o.gn1.g);
        add(&mut self.gn1.b, &o.gn1.b);
        add(&mut self.conv2.w, &o.conv2.w);
        add(&mut self.conv2.b, &o.conv2.b);
        add(&mut self.gn2.g, &o.gn2.g);
        add(&mut self.gn2.b, &o.gn2.b);
        if let (Some(a), Some(b)) = (&mut self.residual, &o.residual) {
            add(&mut a.w, &b.w);
            add(&mut a.b, &b.b);
        }
    }
}

/// `a += b` element-wise.
fn add(a: &mut [f32], b: &[f32]) {
    for (u, &v) in a.iter_mut().zip(b) {
        *u += v;
    }
}

/// Gradients of one down or up stage.
#[derive(Clone)]
pub(crate) struct StageGrad {
    /// The two residual blocks.
    pub(crate) blocks: Vec<BlockGrad>,
    /// Downsampling or (transposed) upsampling convolution, when the stage has one.
    pub(crate) resample: Option<LinGrad>,
}

/// Gradients of every layer a batch chunk touches (all but the conditioning path).
#[derive(Clone)]
pub(crate) struct NetGrads {
    /// Down stages.
    pub(crate) down: Vec<StageGrad>,
    /// Middle blocks.
    pub(crate) mid: Vec<BlockGrad>,
    /// Up stages.
    pub(crate) up: Vec<StageGrad>,
    /// Final block's convolution.
    pub(crate) final_conv: LinGrad,
    /// Final block's GroupNorm.
    pub(crate) final_gn: GnGrad,
    /// Final 1x1 convolution.
    pub(crate) final_out: LinGrad,
}

/// Gradients of the conditioning path: the two step-encoder linears and the combined FiLM layer.
pub(crate) struct CondGrads {
    /// Step encoder Linear(d, 4d).
    pub(crate) step1: LinGrad,
    /// Step encoder Linear(4d, d).
    pub(crate) step2: LinGrad,
    /// All blocks' FiLM encoders side by side (GEMM layout (d + cond, Σ 2·C_out)).
    pub(crate) film: LinGrad,
}

impl NetGrads {
    /// Zero gradients for every layer of `net`.
    pub(crate) fn zeros(net: &FastUnet) -> Self {
        let stage = |s: &super::unet::Stage| StageGrad {
            blocks: s.blocks.iter().map(BlockGrad::zeros).collect(),
            resample: s.resample.as_ref().map(|c| LinGrad::zeros(&c.lin)),
        };
        Self {
            down: net.down.iter().map(stage).collect(),
            mid: net.mid.iter().map(BlockGrad::zeros).collect(),
            up: net.up.iter().map(stage).collect(),
            final_conv: LinGrad::zeros(&net.final_conv.lin),
            final_gn: GnGrad::zeros(&net.final_gn),
            final_out: LinGrad::zeros(&net.final_out.lin),
        }
    }

    /// `self += other` (both built for the same network).
    pub(crate) fn add(&mut self, o: &NetGrads) {
        let stages = self.down.iter_mut().zip(&o.down);
        for (a, b) in stages.chain(self.up.iter_mut().zip(&o.up)) {
            for (x, y) in a.blocks.iter_mut().zip(&b.blocks) {
                x.add(y);
            }
            if let (Some(x), Some(y)) = (&mut a.resample, &b.resample) {
                add(&mut x.w, &y.w);
                add(&mut x.b, &y.b);
            }
        }
        for (x, y) in self.mid.iter_mut().zip(&o.mid) {
            x.add(y);
        }
        add(&mut self.final_conv.w, &o.final_conv.w);
        add(&mut self.final_conv.b, &o.final_conv.b);
        add(&mut self.final_gn.g, &o.final_gn.g);
        add(&mut self.final_gn.b, &o.final_gn.b);
        add(&mut self.final_out.w, &o.final_out.w);
        add(&mut self.final_out.b, &o.final_out.b);
    }
}

/// A convolution's weight gradient in torch/burn layout, and its bias gradient.
fn conv_tensors(conv: &Conv, g: &LinGrad, out: &mut Vec<Vec<f32>>) {
    let n = conv.lin.n();
    let ci = conv.c_in;
    if conv.out_per_row == 2 {
        // ConvTranspose1d (C, C, 4), see `conv::EVEN`.
        let c = ci;
        let mut w = vec![0.0; c * c * 4];
        for tap in 0..3 {
            for (half, map) in [EVEN, ODD].iter().enumerate() {
                let Some(k) = map[tap] else { continue };
                for i in 0..c {
                    for o in 0..c {
                        w[(i * c + o) * 4 + k] += g.w[(tap * c + i) * n + half * c + o];
                    }
                }
            }
        }
        out.push(w);
        out.push((0..c).map(|o| g.b[o] + g.b[c + o]).collect());
    } else {
        let k = conv.taps;
        let mut w = vec![0.0; n * ci * k];
        for tap in 0..k {
            for i in 0..ci {
                for o in 0..n {
                    w[(o * ci + i) * k + tap] = g.w[(tap * ci + i) * n + o];
                }
            }
        }
        out.push(w);
        out.push(g.b.clone());
    }
}

fn block_tensors(
    blk: &ResBlock,
    g: &BlockGrad,
    film: &LinGrad,
    fw: usize,
    out: &mut Vec<Vec<f32>>,
) {
    conv_tensors(&blk.conv1, &g.conv1, out);
    out.push(g.gn1.g.clone());
    out.push(g.gn1.b.clone());
    conv_tensors(&blk.conv2, &g.conv2, out);
    out.push(g.gn2.g.clone());
    out.push(g.gn2.b.clone());
    let (off, w2) = (blk.film_offset, 2 * blk.c_out);
    let k = film.w.len() / fw;
    let mut w = Vec::with_capacity(k * w2);
    for p in 0..k {
        w.extend_from_slice(&film.w[p * fw + off..p * fw + off + w2]);
    }
    out.push(w);
    out.push(film.b[off..off + w2].to_vec());
    if let (Some(conv), Some(gr)) = (&blk.residual, &g.residual) {
        conv_tensors(conv, gr, out);
    }
}

/// A piece of the network whose gradients export on their own: a residual block, or a
/// resampling convolution.
enum Part<'a> {
    Block(&'a ResBlock, &'a BlockGrad),
    Conv(&'a Conv, &'a LinGrad),
}

impl FastUnet {
    /// All gradients as tensors in burn's visit order and layout (see the module doc). The
    /// blocks and resampling convolutions convert in parallel (plain copies, so the result
    /// does not depend on the threads) and join in order.
    pub(crate) fn export_grads(&self, g: &NetGrads, cg: &CondGrads) -> Vec<Vec<f32>> {
        use rayon::prelude::*;
        let fw = self.film.n();
        let mut out = Vec::new();
        for lin in [&cg.step1, &cg.step2] {
            // GEMM layout (in, out) is burn's Linear layout.
            out.push(lin.w.clone());
            out.push(lin.b.clone());
        }
        let mut parts = Vec::new();
        for (s, sg) in self.down.iter().zip(&g.down) {
            parts.extend(
                s.blocks
                    .iter()
                    .zip(&sg.blocks)
                    .map(|(b, bg)| Part::Block(b, bg)),
            );
            if let (Some(c), Some(cgr)) = (&s.resample, &sg.resample) {
                parts.push(Part::Conv(c, cgr));
            }
        }
        parts.extend(
            self.mid
                .iter()
                .zip(&g.mid)
                .map(|(b, bg)| Part::Block(b, bg)),
        );
        for (s, sg) in self.up.iter().zip(&g.up) {
            parts.extend(
                s.blocks
                    .iter()
                    .zip(&sg.blocks)
                    .map(|(b, bg)| Part::Block(b, bg)),
            );
            if let (Some(c), Some(cgr)) = (&s.resample, &sg.resample) {
                parts.push(Part::Conv(c, cgr));
            }
        }
        let pieces: Vec<Vec<Vec<f32>>> = parts
            .par_iter()
            .map(|part| {
                let mut piece = Vec::new();
                match part {
                    Part::Block(b, bg) => block_tensors(b, bg, &cg.film, fw, &mut piece),
                    Part::Conv(c, cgr) => conv_tensors(c, cgr, &mut piece),
                }
                piece
            })
            .collect();
        out.extend(pieces.into_iter().flatten());
        conv_tensors(&self.final_conv, &g.final_conv, &mut out);
        out.push(g.final_gn.g.clone());
        out.push(g.final_gn.b.clone());
        conv_tensors(&self.final_out, &g.final_out, &mut out);
        out
    }
}
