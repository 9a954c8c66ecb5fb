//! The forward pass: input checks, batch chunks over rayon threads, and the per-chunk network.

use rayon::prelude::*;

use super::FastError;
use super::conv::{PAD, Rows, interior, padded_len};
use super::embed::Keys;
use super::norm::After;
use super::unet::{FastUnet, ResBlock, Workspace};

/// Most samples one thread runs through the network at a time.
const MAX_CHUNK: usize = 64;

/// What a chunk needs to find its FiLM rows.
struct Film<'a> {
    /// FiLM rows of the distinct pairs.
    rows: &'a [f32],
    /// Distinct-pair index of each sample of the chunk.
    of: &'a [usize],
}

impl FastUnet {
    /// ε_θ(sample, t, cond): `sample` (B, T, A), `timesteps` (B), `global_cond` (B, cond_dim),
    /// all row-major; returns (B, T, A).
    pub fn forward(
        &self,
        sample: &[f32],
        timesteps: &[f32],
        global_cond: &[f32],
    ) -> Result<Vec<f32>, FastError> {
        let mut out = vec![0.0; sample.len()];
        self.forward_into(sample, timesteps, global_cond, &mut out)?;
        Ok(out)
    }

    /// As [`FastUnet::forward`], writing (B, T, A) into `out`.
    pub fn forward_into(
        &self,
        sample: &[f32],
        timesteps: &[f32],
        global_cond: &[f32],
        out: &mut [f32],
    ) -> Result<(), FastError> {
        let nb = timesteps.len();
        self.check_inputs(nb, sample, global_cond.len(), nb * self.cfg.cond_dim, out)?;
        let keys = Keys::new(timesteps, global_cond, self.cfg.cond_dim);
        let cd = self.cfg.cond_dim;
        let ts: Vec<f32> = keys.first.iter().map(|&b| timesteps[b]).collect();
        let conds: Vec<f32> = keys
            .first
            .iter()
            .flat_map(|&b| global_cond[b * cd..(b + 1) * cd].iter().copied())
            .collect();
        let rows = self.film_rows(&ts, &conds);
        self.run_batches(sample, &rows, &keys.of, out);
        Ok(())
    }

    /// ε_θ for a batch sharing one timestep and one condition (the CEM population case):
    /// `sample` (B, T, A), `global_cond` (cond_dim); returns (B, T, A).
    pub fn forward_shared(
        &self,
        sample: &[f32],
        timestep: f32,
        global_cond: &[f32],
    ) -> Result<Vec<f32>, FastError> {
        let mut out = vec![0.0; sample.len()];
        self.forward_shared_into(sample, timestep, global_cond, &mut out)?;
        Ok(out)
    }

    /// As [`FastUnet::forward_shared`], writing (B, T, A) into `out`.
    pub fn forward_shared_into(
        &self,
        sample: &[f32],
        timestep: f32,
        global_cond: &[f32],
        out: &mut [f32],
    ) -> Result<(), FastError> {
        let per = self.cfg.horizon * self.cfg.action_dim;
        let nb = sample.len() / per.max(1);
        self.check_inputs(nb, sample, global_cond.len(), self.cfg.cond_dim, out)?;
        let rows = self.film_rows(&[timestep], global_cond);
        self.run_batches(sample, &rows, &vec![0; nb], out);
        Ok(())
    }

    fn check_inputs(
        &self,
        nb: usize,
        sample: &[f32],
        cond_len: usize,
        cond_want: usize,
        out: &[f32],
    ) -> Result<(), FastError> {
        let per = self.cfg.horizon * self.cfg.action_dim;
        let check = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(FastError::Input {
                    what,
                    expected,
                    found,
                })
            }
        };
        check("sample", nb * per, sample.len())?;
        check("global_cond", cond_want, cond_len)?;
        check("out", nb * per, out.len())
    }

    /// Split the batch into one chunk per thread and run the network on each.
    fn run_batches(&self, sample: &[f32], film: &[f32], of: &[usize], out: &mut [f32]) {
        let nb = of.len();
        if nb == 0 {
            return;
        }
        let per = self.cfg.horizon * self.cfg.action_dim;
        let threads = rayon::current_num_threads().max(1);
        // One chunk per thread, but at most MAX_CHUNK samples so that a chunk's activations stay
        // in cache; more chunks than threads also balance the load when cores are shared.
        let size = nb.div_ceil(threads.min(nb)).min(MAX_CHUNK);
        let chunks = nb.div_ceil(size);
        let work = |(i, out): (usize, &mut [f32])| {
            let lo = i * size;
            let n = out.len() / per;
            let mut ws = self
                .pool
                .lock()
                .map(|mut p| p.pop())
                .ok()
                .flatten()
                .unwrap_or_default();
            let f = Film {
                rows: film,
                of: &of[lo..lo + n],
            };
            ws.rows.split = chunks == 1 && threads > 1;
            self.run_chunk(&mut ws, &sample[lo * per..(lo + n) * per], &f, out);
            if let Ok(mut p) = self.pool.lock() {
                p.push(ws);
            }
        };
        if chunks == 1 {
            work((0, out));
        } else {
            out.par_chunks_mut(size * per).enumerate().for_each(work);
        }
    }

    /// The network on one chunk of `n` samples, single-threaded.
    fn run_chunk(&self, ws: &mut Workspace, sample: &[f32], film: &Film<'_>, out: &mut [f32]) {
        let (t, a) = (self.cfg.horizon, self.cfg.action_dim);
        let nb = film.of.len();
        let Workspace {
            bufs,
            skips,
            rows,
            coef,
        } = ws;
        let [cur, nxt, h, r, cat] = bufs;
        let widest = self.cfg.down_dims.iter().max().copied().unwrap_or(0) * 2;
        coef.resize(2 * widest.max(a), 0.0);
        skips.resize_with(self.down.len(), Vec::new);
        // Input (B, T, A) → padded.
        cur.clear();
        cur.resize(padded_len(nb, t, a), 0.0);
        for b in 0..nb {
            let o = interior(b, t, a);
            cur[o..o + t * a].copy_from_slice(&sample[b * t * a..(b + 1) * t * a]);
        }
        let mut len = t;
        let mut c = a;
        for (i, stage) in self.down.iter().enumerate() {
            for blk in &stage.blocks {
                self.res_block(blk, cur, c, nb, len, nxt, h, r, film, rows, coef);
                std::mem::swap(cur, nxt);
                c = blk.c_out;
            }
            if i > 0 {
                skips[i].clone_from(cur);
            }
            if let Some(conv) = &stage.resample {
                conv.run(cur, nb, len, nxt, rows);
                std::mem::swap(cur, nxt);
                len = conv.t_out(len);
            }
        }
        for blk in &self.mid {
            self.res_block(blk, cur, c, nb, len, nxt, h, r, film, rows, coef);
            std::mem::swap(cur, nxt);
            c = blk.c_out;
        }
        for (i, stage) in self.up.iter().enumerate() {
            let skip = &skips[self.down.len() - 1 - i];
            // concat(x, skip) along channels, pads included (both are zero there).
            let cs = c;
            cat.resize(padded_len(nb, len, c + cs), 0.0);
            for ((dst, x), s) in cat
                .chunks_exact_mut(c + cs)
                .zip(cur.chunks_exact(c))
                .zip(skip.chunks_exact(cs))
                .take(nb * (len + 2 * PAD))
            {
                dst[..c].copy_from_slice(x);
                dst[c..].copy_from_slice(s);
            }
            std::mem::swap(cur, cat);
            c += cs;
            for blk in &stage.blocks {
                self.res_block(blk, cur, c, nb, len, nxt, h, r, film, rows, coef);
                std::mem::swap(cur, nxt);
                c = blk.c_out;
            }
            if let Some(conv) = &stage.resample {
                conv.run(cur, nb, len, nxt, rows);
                std::mem::swap(cur, nxt);
                len = conv.t_out(len);
            }
        }
        self.final_conv.run(cur, nb, len, nxt, rows);
        for b in 0..nb {
            let o = interior(b, len, c);
            self.final_gn
                .apply(&mut nxt[o..o + len * c], After::Nothing, coef);
        }
        self.final_out.run(nxt, nb, len, cur, rows);
        for b in 0..nb {
            let o = interior(b, len, a);
            out[b * t * a..(b + 1) * t * a].copy_from_slice(&cur[o..o + t * a]);
        }
    }

    /// One residual block from `x` (C_in = `c` channels) into `y`; `h`, `r` are scratch.
    #[allow(clippy::too_many_arguments)]
    fn res_block(
        &self,
        blk: &ResBlock,
        x: &[f32],
        c: usize,
        nb: usize,
        len: usize,
        y: &mut Vec<f32>,
        h: &mut Vec<f32>,
        r: &mut Vec<f32>,
        film: &Film<'_>,
        rows: &mut Rows,
        coef: &mut [f32],
    ) {
        let co = blk.c_out;
        let w = self.film.n();
        blk.conv1.run(x, nb, len, h, rows);
        for b in 0..nb {
            let o = interior(b, len, co);
            let f = &film.rows[film.of[b] * w + blk.film_offset..];
            let after = After::Film {
                scale: &f[..co],
                shift: &f[co..2 * co],
            };
            blk.gn1.apply(&mut h[o..o + len * co], after, coef);
        }
        blk.conv2.run(h, nb, len, y, rows);
        let res: &[f32] = match &blk.residual {
            Some(conv) => {
                conv.run(x, nb, len, r, rows);
                r
            }
            None => {
                debug_assert_eq!(c, co);
                x
            }
        };
        for b in 0..nb {
            let o = interior(b, len, co);
            blk.gn2.apply(
                &mut y[o..o + len * co],
                After::Residual(&res[o..o + len * co]),
                coef,
            );
        }
    }
}
