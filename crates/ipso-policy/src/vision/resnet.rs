//! The encoder network's layers — the ResNet-18-shaped GroupNorm backbone (stem conv 7x7 s2,
//! GroupNorm, ReLU, max pool, four stages of two BasicBlocks), the SpatialSoftmax head and the
//! output Linear + ReLU — and its inference pass over one chunk of frames.
//!
//! Every map between layers has a 1-pixel zero border (what the 3x3 convolutions read), except
//! the stem's output (read only by the pool, which clips its windows) and the keypoint logits.

use super::conv2d::Conv2d;
use super::map::Dims;
use super::norm2d::{GroupNorm2d, Post};
use super::{pool, softmax};
use crate::fast::gemm::PackedLinear;

/// A BasicBlock: conv3x3(s) → GN → ReLU → conv3x3 → GN, plus the identity or a
/// conv1x1(s) → GN downsample, then ReLU.
pub(crate) struct Block {
    pub(crate) conv1: Conv2d,
    pub(crate) gn1: GroupNorm2d,
    pub(crate) conv2: Conv2d,
    pub(crate) gn2: GroupNorm2d,
    pub(crate) down: Option<(Conv2d, GroupNorm2d)>,
}

/// The whole encoder's packed layers.
pub(crate) struct Net {
    /// Conv2d(C, w₀, 7, stride 2, padding 3), no bias.
    pub(crate) stem: Conv2d,
    pub(crate) stem_gn: GroupNorm2d,
    /// The eight BasicBlocks, stage by stage.
    pub(crate) blocks: Vec<Block>,
    /// SpatialSoftmax's Conv2d(w₃, K, 1) with bias.
    pub(crate) kp: Conv2d,
    /// (H · W, 2) keypoint coordinates of the last map's pixels.
    pub(crate) pos: Vec<f32>,
    /// Linear(2K, 2K), `y = x W + b`.
    pub(crate) out: PackedLinear,
}

/// Offsets of the interior rows of map `b` and their length.
pub(crate) fn rows_of(d: Dims, b: usize) -> (Vec<usize>, usize) {
    (d.rows(b).collect(), d.w * d.c)
}

/// `x ← post(gn(x))` on every map of the batch `x` (dims `d`).
pub(crate) fn norm_all(gn: &GroupNorm2d, x: &mut [f32], d: Dims, post: Post<'_>) {
    for b in 0..d.n {
        let (rows, len) = rows_of(d, b);
        gn.apply(x, &rows, len, post);
    }
}

/// Row offsets `i · width` for `n` rows.
pub(crate) fn dense_rows(n: usize, width: usize) -> Vec<usize> {
    (0..n).map(|i| i * width).collect()
}

impl Block {
    /// The block's output (dims with a 1-pixel border) for input `x` (dims `xd`).
    pub(crate) fn forward(&self, x: &[f32], xd: Dims, split: bool) -> (Vec<f32>, Dims) {
        let hd = self.conv1.out_dims(xd, 1);
        let mut h = hd.zeros();
        self.conv1.forward(x, xd, &mut h, hd, split);
        let relu = Post {
            residual: None,
            relu: true,
        };
        norm_all(&self.gn1, &mut h, hd, relu);
        let mut y = hd.zeros();
        self.conv2.forward(&h, hd, &mut y, hd, split);
        drop(h);
        let down;
        let res: &[f32] = match &self.down {
            Some((conv, gn)) => {
                let mut r = hd.zeros();
                conv.forward(x, xd, &mut r, hd, split);
                let plain = Post {
                    residual: None,
                    relu: false,
                };
                norm_all(gn, &mut r, hd, plain);
                down = r;
                &down
            }
            None => x,
        };
        let post = Post {
            residual: Some(res),
            relu: true,
        };
        norm_all(&self.gn2, &mut y, hd, post);
        (y, hd)
    }
}

impl Net {
    /// Pack every layer's Wᵀ for the backward pass, in parallel, before the chunks need them.
    pub(crate) fn prepare_backward(&self) {
        use rayon::prelude::*;
        let mut convs = vec![&self.stem, &self.kp];
        for b in &self.blocks {
            convs.extend([&b.conv1, &b.conv2]);
            convs.extend(b.down.as_ref().map(|(c, _)| c));
        }
        convs.par_iter().for_each(|c| c.prepare_backward());
        self.out.transposed();
    }

    /// Keypoints K.
    pub(crate) fn keypoints(&self) -> usize {
        self.kp.c_out
    }

    /// Stem conv → GN → ReLU (no border), then the max pool (1-pixel border).
    pub(crate) fn stem_forward(&self, x0: &[f32], d0: Dims, split: bool) -> (Vec<f32>, Dims) {
        let d1 = self.stem.out_dims(d0, 0);
        let mut s = d1.zeros();
        self.stem.forward(x0, d0, &mut s, d1, split);
        let relu = Post {
            residual: None,
            relu: true,
        };
        norm_all(&self.stem_gn, &mut s, d1, relu);
        let (ph, pw) = pool::out_size(d1.h, d1.w);
        let dp = Dims::new(d1.n, ph, pw, d1.c, 1);
        let mut x = dp.zeros();
        pool::forward(&s, d1, &mut x, dp, None);
        (x, dp)
    }

    /// Features (n, 2K) of a chunk of cropped frames `x0` (dims `d0`, border 3), into `out`.
    pub(crate) fn forward(&self, x0: &[f32], d0: Dims, split: bool, out: &mut [f32]) {
        let (mut x, mut xd) = self.stem_forward(x0, d0, split);
        for blk in &self.blocks {
            (x, xd) = blk.forward(&x, xd, split);
        }
        let n = d0.n;
        let k = self.keypoints();
        let dk = self.kp.out_dims(xd, 0);
        let mut logits = dk.zeros();
        self.kp.forward(&x, xd, &mut logits, dk, split);
        let hw = dk.h * dk.w;
        let mut kp = vec![0.0; n * 2 * k];
        for (lg, o) in logits.chunks_exact(hw * k).zip(kp.chunks_exact_mut(2 * k)) {
            softmax::forward(lg, k, &self.pos, o, None);
        }
        let f = self.out.n();
        self.out
            .run(&kp, &dense_rows(n, 2 * k), out, &dense_rows(n, f), split);
        out.iter_mut().for_each(|v| *v = v.max(0.0));
    }
}
