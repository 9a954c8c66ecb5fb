//! Gradient accumulators shaped like the encoder's layers, their sum over chunks, and their
//! export in the order and torch layout of [`super::EncoderConfig::param_specs`].

use super::conv2d::ConvGrad;
use super::norm2d::GroupNorm2d;
use super::resnet::{Block, Net};
use crate::fast::grad_conv::LinGrad;

/// ∂γ and ∂β of one GroupNorm.
#[derive(Clone)]
pub(crate) struct NormGrad {
    pub(crate) gamma: Vec<f32>,
    pub(crate) beta: Vec<f32>,
}

impl NormGrad {
    /// Zero gradient for `gn`.
    pub(crate) fn zeros(gn: &GroupNorm2d) -> Self {
        let c = gn.channels();
        Self {
            gamma: vec![0.0; c],
            beta: vec![0.0; c],
        }
    }

    fn add(&mut self, o: &NormGrad) {
        add(&mut self.gamma, &o.gamma);
        add(&mut self.beta, &o.beta);
    }
}

/// Gradients of one BasicBlock.
#[derive(Clone)]
pub(crate) struct BlockGrad {
    pub(crate) conv1: ConvGrad,
    pub(crate) gn1: NormGrad,
    pub(crate) conv2: ConvGrad,
    pub(crate) gn2: NormGrad,
    pub(crate) down: Option<(ConvGrad, NormGrad)>,
}

/// Gradients of every encoder parameter.
#[derive(Clone)]
pub(crate) struct NetGrad {
    pub(crate) stem: ConvGrad,
    pub(crate) stem_gn: NormGrad,
    pub(crate) blocks: Vec<BlockGrad>,
    pub(crate) kp: ConvGrad,
    pub(crate) out: LinGrad,
}

fn add(a: &mut [f32], b: &[f32]) {
    a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
}

impl BlockGrad {
    fn zeros(b: &Block) -> Self {
        Self {
            conv1: ConvGrad::zeros(&b.conv1),
            gn1: NormGrad::zeros(&b.gn1),
            conv2: ConvGrad::zeros(&b.conv2),
            gn2: NormGrad::zeros(&b.gn2),
            down: b
                .down
                .as_ref()
                .map(|(c, g)| (ConvGrad::zeros(c), NormGrad::zeros(g))),
        }
    }
}

impl NetGrad {
    /// Zero gradients for `net`.
    pub(crate) fn zeros(net: &Net) -> Self {
        Self {
            stem: ConvGrad::zeros(&net.stem),
            stem_gn: NormGrad::zeros(&net.stem_gn),
            blocks: net.blocks.iter().map(BlockGrad::zeros).collect(),
            kp: ConvGrad::zeros(&net.kp),
            out: LinGrad::zeros(&net.out),
        }
    }

    /// `self += o`.
    pub(crate) fn add(&mut self, o: &NetGrad) {
        self.stem.add(&o.stem);
        self.stem_gn.add(&o.stem_gn);
        for (a, b) in self.blocks.iter_mut().zip(&o.blocks) {
            a.conv1.add(&b.conv1);
            a.gn1.add(&b.gn1);
            a.conv2.add(&b.conv2);
            a.gn2.add(&b.gn2);
            if let (Some((ac, ag)), Some((bc, bg))) = (&mut a.down, &b.down) {
                ac.add(bc);
                ag.add(bg);
            }
        }
        self.kp.add(&o.kp);
        add(&mut self.out.w, &o.out.w);
        add(&mut self.out.b, &o.out.b);
    }

    /// Every parameter's gradient in `param_specs` order and torch layout (the `pos_grid`
    /// buffer, last there, has none).
    pub(crate) fn export(&self, net: &Net) -> Vec<Vec<f32>> {
        let mut out = vec![self.stem.weight(&net.stem)];
        let norm = |out: &mut Vec<Vec<f32>>, g: &NormGrad| {
            out.push(g.gamma.clone());
            out.push(g.beta.clone());
        };
        norm(&mut out, &self.stem_gn);
        for (g, b) in self.blocks.iter().zip(&net.blocks) {
            out.push(g.conv1.weight(&b.conv1));
            norm(&mut out, &g.gn1);
            out.push(g.conv2.weight(&b.conv2));
            norm(&mut out, &g.gn2);
            if let (Some((gc, gg)), Some((c, _))) = (&g.down, &b.down) {
                out.push(gc.weight(c));
                norm(&mut out, gg);
            }
        }
        out.push(self.kp.weight(&net.kp));
        out.push(self.kp.bias());
        // y = x W + b with W (in, out) in the GEMM layout; torch stores (out, in).
        let (k, n) = (net.out.k(), net.out.n());
        out.push(
            (0..n * k)
                .map(|q| self.out.w[(q % k) * n + q / k])
                .collect(),
        );
        out.push(self.out.b.clone());
        out
    }
}
