//! The training forward pass of one batch chunk: the same network as `forward.rs`, keeping every
//! activation the backward pass needs (block inputs, pre-norm convolution outputs, group
//! statistics, FiLM outputs) in a [`Tape`].
//!
//! Buffers are padded and channels-last as in `conv.rs`; pad rows are zero.

use super::conv::{PAD, Rows, interior, padded_len};
use super::grad_norm::{forward as gn_forward, stats, stats_len};
use super::norm::{After, GroupNormMish};
use super::unet::{FastUnet, ResBlock};

/// Saved activations of one residual block.
pub(crate) struct BlockTape {
    /// Block input (C_in channels).
    pub(crate) x: Vec<f32>,
    /// conv1 output before GroupNorm, and its statistics.
    pub(crate) h1: Vec<f32>,
    pub(crate) st1: Vec<f32>,
    /// FiLM output = conv2 input.
    pub(crate) f1: Vec<f32>,
    /// conv2 output before GroupNorm, and its statistics.
    pub(crate) h2: Vec<f32>,
    pub(crate) st2: Vec<f32>,
    /// Input channels.
    pub(crate) c_in: usize,
    /// Positions per sample.
    pub(crate) len: usize,
}

/// Saved activations of one down or up stage.
pub(crate) struct StageTape {
    /// The two residual blocks.
    pub(crate) blocks: Vec<BlockTape>,
    /// Output of the second block (the resampling input, and a down stage's skip).
    pub(crate) out: Vec<f32>,
    /// Positions per sample inside the stage (before resampling).
    pub(crate) len: usize,
}

/// Everything the backward pass of one chunk reads.
pub(crate) struct Tape {
    /// Samples in the chunk.
    pub(crate) nb: usize,
    /// Down stages.
    pub(crate) down: Vec<StageTape>,
    /// Middle blocks.
    pub(crate) mid: Vec<BlockTape>,
    /// Up stages.
    pub(crate) up: Vec<StageTape>,
    /// Final conv block: its input, pre-norm output with statistics, and Mish output.
    pub(crate) fin_x: Vec<f32>,
    pub(crate) fin_h: Vec<f32>,
    pub(crate) fin_st: Vec<f32>,
    pub(crate) fin_m: Vec<f32>,
}

/// Statistics of every sample of `h` into a fresh buffer.
fn all_stats(gn: &GroupNormMish, h: &[f32], nb: usize, len: usize, c: usize) -> Vec<f32> {
    let sl = stats_len(gn);
    let mut st = vec![0.0; nb * sl];
    for b in 0..nb {
        let o = interior(b, len, c);
        stats(gn, &h[o..o + len * c], &mut st[b * sl..(b + 1) * sl]);
    }
    st
}

impl FastUnet {
    /// Forward pass of `nb` samples (`sample` (nb, T, A)) with their FiLM rows `film`
    /// (nb × film width); returns the tape and the padded output (nb, T, A).
    pub(crate) fn forward_tape(
        &self,
        sample: &[f32],
        film: &[f32],
        nb: usize,
        rows: &mut Rows,
        coef: &mut Vec<f32>,
    ) -> (Tape, Vec<f32>) {
        let (t, a) = (self.cfg.horizon, self.cfg.action_dim);
        let mut cur = vec![0.0; padded_len(nb, t, a)];
        for b in 0..nb {
            let o = interior(b, t, a);
            cur[o..o + t * a].copy_from_slice(&sample[b * t * a..(b + 1) * t * a]);
        }
        let (mut len, mut c) = (t, a);
        let mut down = Vec::with_capacity(self.down.len());
        for stage in &self.down {
            let mut blocks = Vec::with_capacity(2);
            for blk in &stage.blocks {
                let (tape, y) = self.block_forward(blk, cur, c, nb, len, film, rows, coef);
                blocks.push(tape);
                cur = y;
                c = blk.c_out;
            }
            let out = cur;
            cur = Vec::new();
            match &stage.resample {
                Some(conv) => conv.run(&out, nb, len, &mut cur, rows),
                None => cur.clone_from(&out),
            }
            down.push(StageTape { blocks, out, len });
            if let Some(conv) = &stage.resample {
                len = conv.t_out(len);
            }
        }
        let mut mid = Vec::with_capacity(self.mid.len());
        for blk in &self.mid {
            let (tape, y) = self.block_forward(blk, cur, c, nb, len, film, rows, coef);
            mid.push(tape);
            cur = y;
            c = blk.c_out;
        }
        let mut up = Vec::with_capacity(self.up.len());
        for (i, stage) in self.up.iter().enumerate() {
            let skip = &down[self.down.len() - 1 - i].out;
            let cs = c;
            let mut cat = vec![0.0; padded_len(nb, len, c + cs)];
            for ((dst, x), s) in cat
                .chunks_exact_mut(c + cs)
                .zip(cur.chunks_exact(c))
                .zip(skip.chunks_exact(cs))
                .take(nb * (len + 2 * PAD))
            {
                dst[..c].copy_from_slice(x);
                dst[c..].copy_from_slice(s);
            }
            cur = cat;
            c += cs;
            let mut blocks = Vec::with_capacity(2);
            for blk in &stage.blocks {
                let (tape, y) = self.block_forward(blk, cur, c, nb, len, film, rows, coef);
                blocks.push(tape);
                cur = y;
                c = blk.c_out;
            }
            let out = cur;
            cur = Vec::new();
            let conv = stage.resample.as_ref().expect("up stages resample");
            conv.run(&out, nb, len, &mut cur, rows);
            up.push(StageTape { blocks, out, len });
            len = conv.t_out(len);
        }
        let fin_x = cur;
        let mut fin_h = Vec::new();
        self.final_conv.run(&fin_x, nb, len, &mut fin_h, rows);
        let fin_st = all_stats(&self.final_gn, &fin_h, nb, len, c);
        let mut fin_m = vec![0.0; fin_h.len()];
        let sl = stats_len(&self.final_gn);
        for b in 0..nb {
            let r = interior(b, len, c)..interior(b, len, c) + len * c;
            let st = &fin_st[b * sl..(b + 1) * sl];
            let (h, m) = (&fin_h[r.clone()], &mut fin_m[r]);
            gn_forward(&self.final_gn, h, st, After::Nothing, m, coef);
        }
        let mut out = Vec::new();
        self.final_out.run(&fin_m, nb, len, &mut out, rows);
        let tape = Tape {
            nb,
            down,
            mid,
            up,
            fin_x,
            fin_h,
            fin_st,
            fin_m,
        };
        (tape, out)
    }

    /// One residual block on `x` (C_in = `c_in`), recording its tape; returns (tape, output).
    #[allow(clippy::too_many_arguments)]
    fn block_forward(
        &self,
        blk: &ResBlock,
        x: Vec<f32>,
        c_in: usize,
        nb: usize,
        len: usize,
        film: &[f32],
        rows: &mut Rows,
        coef: &mut Vec<f32>,
    ) -> (BlockTape, Vec<f32>) {
        let co = blk.c_out;
        let w = self.film.n();
        let mut h1 = Vec::new();
        blk.conv1.run(&x, nb, len, &mut h1, rows);
        let st1 = all_stats(&blk.gn1, &h1, nb, len, co);
        let sl = stats_len(&blk.gn1);
        let mut f1 = vec![0.0; h1.len()];
        for b in 0..nb {
            let r = interior(b, len, co)..interior(b, len, co) + len * co;
            let f = &film[b * w + blk.film_offset..];
            let after = After::Film {
                scale: &f[..co],
                shift: &f[co..2 * co],
            };
            let st = &st1[b * sl..(b + 1) * sl];
            gn_forward(&blk.gn1, &h1[r.clone()], st, after, &mut f1[r], coef);
        }
        let mut h2 = Vec::new();
        blk.conv2.run(&f1, nb, len, &mut h2, rows);
        let st2 = all_stats(&blk.gn2, &h2, nb, len, co);
        let mut res = Vec::new();
        if let Some(conv) = &blk.residual {
            conv.run(&x, nb, len, &mut res, rows);
        }
        let res: &[f32] = if blk.residual.is_some() { &res } else { &x };
        let mut y = vec![0.0; h2.len()];
        for b in 0..nb {
            let r = interior(b, len, co)..interior(b, len, co) + len * co;
            let st = &st2[b * sl..(b + 1) * sl];
            let after = After::Residual(&res[r.clone()]);
            gn_forward(&blk.gn2, &h2[r.clone()], st, after, &mut y[r], coef);
        }
        let tape = BlockTape {
            x,
            h1,
            st1,
            f1,
            h2,
            st2,
            c_in,
            len,
        };
        (tape, y)
    }
}
