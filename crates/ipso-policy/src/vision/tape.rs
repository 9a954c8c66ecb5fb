//! The recording forward pass for training: the same layers as `resnet.rs`, keeping every
//! value the backward pass (`backward.rs`) reads — each GroupNorm's input, statistics and
//! output, the pool's argmax, the softmax probabilities and the keypoints.

use super::map::Dims;
use super::norm2d::{GroupNorm2d, Post};
use super::resnet::{Block, Net, dense_rows, rows_of};
use super::{pool, softmax};

/// One GroupNorm → (+ residual) → (ReLU) step as recorded.
pub(crate) struct NormTape {
    /// The GroupNorm's input (the convolution's output).
    pub(crate) pre: Vec<f32>,
    /// Statistics of every map, `stats_len` each.
    pub(crate) st: Vec<f32>,
    /// The step's output.
    pub(crate) post: Vec<f32>,
}

/// One BasicBlock as recorded.
pub(crate) struct BlockTape {
    /// Dims of the block's input.
    pub(crate) xd: Dims,
    /// Dims of its inner and output maps.
    pub(crate) hd: Dims,
    /// conv1 → GN → ReLU.
    pub(crate) h: NormTape,
    /// conv2 → GN → + residual → ReLU (the block's output is `y.post`).
    pub(crate) y: NormTape,
    /// The downsample's conv → GN.
    pub(crate) down: Option<NormTape>,
}

/// Everything one chunk's backward pass needs.
pub(crate) struct ChunkTape {
    /// The cropped frames (border 3) and their dims.
    pub(crate) x0: Vec<f32>,
    pub(crate) d0: Dims,
    /// Stem conv → GN → ReLU, dims `d1`.
    pub(crate) stem: NormTape,
    pub(crate) d1: Dims,
    /// The pool's output (dims `dp`) and the input offset each value came from.
    pub(crate) pooled: Vec<f32>,
    pub(crate) dp: Dims,
    pub(crate) argmax: Vec<u32>,
    pub(crate) blocks: Vec<BlockTape>,
    /// Keypoint softmax probabilities (dims `dk`, no border).
    pub(crate) probs: Vec<f32>,
    pub(crate) dk: Dims,
    /// Keypoints (n, 2K).
    pub(crate) kp: Vec<f32>,
    /// Features after the ReLU (n, F).
    pub(crate) feat: Vec<f32>,
}

/// Normalise the conv output `pre` (dims `d`) and record the step.
pub(crate) fn norm_step(
    gn: &GroupNorm2d,
    pre: Vec<f32>,
    d: Dims,
    residual: Option<&[f32]>,
    relu: bool,
) -> NormTape {
    let sl = gn.stats_len();
    let mut st = vec![0.0; d.n * sl];
    let mut post = pre.clone();
    for b in 0..d.n {
        let (rows, len) = rows_of(d, b);
        let s = &mut st[b * sl..(b + 1) * sl];
        gn.stats(&pre, &rows, len, s);
        gn.apply_with(&mut post, &rows, len, s, Post { residual, relu });
    }
    NormTape { pre, st, post }
}

impl Block {
    /// Recording forward of the block for input `x` (dims `xd`).
    fn forward_tape(&self, x: &[f32], xd: Dims, split: bool) -> BlockTape {
        let hd = self.conv1.out_dims(xd, 1);
        let mut pre = hd.zeros();
        self.conv1.forward(x, xd, &mut pre, hd, split);
        let h = norm_step(&self.gn1, pre, hd, None, true);
        let down = self.down.as_ref().map(|(conv, gn)| {
            let mut pre = hd.zeros();
            conv.forward(x, xd, &mut pre, hd, split);
            norm_step(gn, pre, hd, None, false)
        });
        let mut pre = hd.zeros();
        self.conv2.forward(&h.post, hd, &mut pre, hd, split);
        let res = down.as_ref().map_or(x, |t| &t.post[..]);
        let y = norm_step(&self.gn2, pre, hd, Some(res), true);
        BlockTape { xd, hd, h, y, down }
    }
}

impl Net {
    /// Recording forward of a chunk of cropped frames `x0` (dims `d0`, border 3).
    pub(crate) fn forward_tape(&self, x0: Vec<f32>, d0: Dims, split: bool) -> ChunkTape {
        let d1 = self.stem.out_dims(d0, 0);
        let mut pre = d1.zeros();
        self.stem.forward(&x0, d0, &mut pre, d1, split);
        let stem = norm_step(&self.stem_gn, pre, d1, None, true);
        let (ph, pw) = pool::out_size(d1.h, d1.w);
        let dp = Dims::new(d1.n, ph, pw, d1.c, 1);
        let mut pooled = dp.zeros();
        let mut argmax = vec![0u32; dp.n * dp.h * dp.w * dp.c];
        pool::forward(&stem.post, d1, &mut pooled, dp, Some(&mut argmax));
        let mut blocks: Vec<BlockTape> = Vec::with_capacity(self.blocks.len());
        for blk in &self.blocks {
            let t = match blocks.last() {
                Some(prev) => blk.forward_tape(&prev.y.post, prev.hd, split),
                None => blk.forward_tape(&pooled, dp, split),
            };
            blocks.push(t);
        }
        let (x, xd) = match blocks.last() {
            Some(t) => (&t.y.post[..], t.hd),
            None => (&pooled[..], dp),
        };
        let n = d0.n;
        let k = self.keypoints();
        let dk = self.kp.out_dims(xd, 0);
        let mut logits = dk.zeros();
        self.kp.forward(x, xd, &mut logits, dk, split);
        let hw = dk.h * dk.w;
        let mut probs = vec![0.0; logits.len()];
        let mut kp = vec![0.0; n * 2 * k];
        let per = logits
            .chunks_exact(hw * k)
            .zip(probs.chunks_exact_mut(hw * k));
        for ((lg, p), o) in per.zip(kp.chunks_exact_mut(2 * k)) {
            softmax::forward(lg, k, &self.pos, o, Some(p));
        }
        let f = self.out.n();
        let mut feat = vec![0.0; n * f];
        let (ar, cr) = (dense_rows(n, 2 * k), dense_rows(n, f));
        self.out.run(&kp, &ar, &mut feat, &cr, split);
        feat.iter_mut().for_each(|v| *v = v.max(0.0));
        ChunkTape {
            x0,
            d0,
            stem,
            d1,
            pooled,
            dp,
            argmax,
            blocks,
            probs,
            dk,
            kp,
            feat,
        }
    }
}
