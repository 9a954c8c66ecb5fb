//! The training step's loss and gradients: [`FastUnet::loss_and_grads`].
//!
//! The batch is split into chunks like the inference pass (`forward.rs`), and the chunks into
//! one run of consecutive chunks per rayon thread. Each chunk runs the recording forward pass
//! (`tape.rs`), the loss, and the backward pass through every layer, adding into its run's
//! gradient accumulators and writing its rows of ∂L/∂(FiLM). The runs' gradients are then summed
//! in order (deterministic for a given thread count), and the conditioning path's backward runs
//! once over the whole batch.

use rayon::prelude::*;

use super::FastError;
use super::conv::{Conv, PAD, Rows, interior, padded_len};
use super::grad_conv::{GradScratch, conv_backward};
use super::grad_norm::{NormGrads, backward as gn_backward, stats_len};
use super::grads::{BlockGrad, NetGrads};
use super::tape::{BlockTape, Tape};
use super::unet::{FastUnet, ResBlock};

/// Loss, parameter gradients (burn visit order) and ∂L/∂(global condition) (B, cond_dim).
pub type LossGradsCond = (f32, Vec<Vec<f32>>, Vec<f32>);

/// Most samples one thread runs through the network at a time.
const MAX_CHUNK: usize = 64;

impl FastUnet {
    /// The noise-prediction loss `mean((ε_θ(noisy, t, cond) − target)²)` over all elements and
    /// its gradient with respect to every parameter.
    ///
    /// `noisy`, `target_noise` (B, T, A), `timesteps` (B), `global_cond` (B, cond_dim), all
    /// row-major. Gradients come in burn's parameter visit order and layout
    /// (`ipso_policy::train::param_values`; see [`FastUnet::tensor_shapes`] for the names,
    /// with Linear weights transposed to (in, out)).
    pub fn loss_and_grads(
        &self,
        noisy: &[f32],
        timesteps: &[f32],
        global_cond: &[f32],
        target_noise: &[f32],
    ) -> Result<(f32, Vec<Vec<f32>>), FastError> {
        let (loss, grads, _) =
            self.loss_grads_and_dcond(noisy, timesteps, global_cond, target_noise)?;
        Ok((loss, grads))
    }

    /// [`FastUnet::loss_and_grads`] and also ∂L/∂`global_cond` (B, cond_dim), for an encoder
    /// that computes the condition (the image policy).
    pub fn loss_grads_and_dcond(
        &self,
        noisy: &[f32],
        timesteps: &[f32],
        global_cond: &[f32],
        target_noise: &[f32],
    ) -> Result<LossGradsCond, FastError> {
        let nb = timesteps.len();
        let per = self.cfg.horizon * self.cfg.action_dim;
        for (what, expected, found) in [
            ("sample", nb * per, noisy.len()),
            ("global_cond", nb * self.cfg.cond_dim, global_cond.len()),
            ("target_noise", nb * per, target_noise.len()),
        ] {
            if expected != found {
                return Err(FastError::Input {
                    what,
                    expected,
                    found,
                });
            }
        }
        let threads = rayon::current_num_threads().max(1);
        // Pack every Wᵀ once, in parallel, before the chunks need them.
        let mut lins = vec![&self.step2, &self.film];
        lins.extend(self.convs().into_iter().map(|c| &c.lin));
        lins.par_iter().for_each(|l| {
            l.transposed();
        });
        let ct = self.cond_forward(timesteps, global_cond, threads > 1);
        let w = self.film.n();
        let mut dfilm = vec![0.0f32; nb * w];
        let size = nb.div_ceil(threads.min(nb).max(1)).clamp(1, MAX_CHUNK);
        let chunks = nb.div_ceil(size);
        let split = chunks == 1 && threads > 1;
        let scale = 2.0 / (nb * per).max(1) as f32;
        // One task per thread, each running its run of consecutive chunks into one set of
        // accumulators.
        let group = chunks.div_ceil(threads.min(chunks).max(1)) * size;
        let work = |(gi, dfg): (usize, &mut [f32])| {
            let mut g = NetGrads::zeros(self);
            let mut loss = 0.0f64;
            for (ci, df) in dfg.chunks_mut(size * w).enumerate() {
                let lo = gi * group + ci * size;
                let n = df.len() / w;
                loss += self.chunk_grads(
                    &noisy[lo * per..(lo + n) * per],
                    &ct.film[lo * w..(lo + n) * w],
                    &target_noise[lo * per..(lo + n) * per],
                    n,
                    scale,
                    df,
                    &mut g,
                    split,
                );
            }
            (loss, g)
        };
        let mut parts: Vec<(f64, NetGrads)> = if nb <= group {
            vec![work((0, &mut dfilm[..]))]
        } else {
            dfilm
                .par_chunks_mut(group * w)
                .enumerate()
                .map(work)
                .collect()
        };
        let (mut loss, mut grads) = parts.remove(0);
        for (l, g) in &parts {
            loss += l;
            grads.add(g);
        }
        let (cg, dcond) = self.cond_backward(&ct, &dfilm, threads > 1);
        let loss = (loss / (nb * per) as f64) as f32;
        Ok((loss, self.export_grads(&grads, &cg), dcond))
    }

    /// Every convolution of the network.
    fn convs(&self) -> Vec<&Conv> {
        fn block<'a>(b: &'a ResBlock, out: &mut Vec<&'a Conv>) {
            out.extend([&b.conv1, &b.conv2]);
            out.extend(b.residual.as_ref());
        }
        let mut out = Vec::new();
        for s in self.down.iter().chain(&self.up) {
            for b in &s.blocks {
                block(b, &mut out);
            }
            out.extend(s.resample.as_ref());
        }
        for b in &self.mid {
            block(b, &mut out);
        }
        out.extend([&self.final_conv, &self.final_out]);
        out
    }

    /// Loss sum (not yet averaged) of one chunk of `nb` samples, adding its gradients to `g`
    /// and writing its ∂L/∂(FiLM rows) into `dfilm`. `scale` = ∂(mean)/∂(squared error).
    #[allow(clippy::too_many_arguments)]
    fn chunk_grads(
        &self,
        sample: &[f32],
        film: &[f32],
        target: &[f32],
        nb: usize,
        scale: f32,
        dfilm: &mut [f32],
        g: &mut NetGrads,
        split: bool,
    ) -> f64 {
        let (t, a) = (self.cfg.horizon, self.cfg.action_dim);
        let mut rows = Rows::default();
        rows.split = split;
        let mut coef = Vec::new();
        let (tape, out) = self.forward_tape(sample, film, nb, &mut rows, &mut coef);
        let mut dout = vec![0.0f32; out.len()];
        let mut loss = 0.0f64;
        for b in 0..nb {
            let o = interior(b, t, a);
            let tg = &target[b * t * a..(b + 1) * t * a];
            for ((d, &y), &e) in dout[o..o + t * a].iter_mut().zip(&out[o..]).zip(tg) {
                let r = y - e;
                loss += (r as f64) * (r as f64);
                *d = scale * r;
            }
        }
        let mut s = GradScratch::default();
        s.split = split;
        self.backward_tape(&tape, film, &dout, g, dfilm, &mut s);
        loss
    }

    /// Backward pass of one chunk from ∂L/∂(output) `dout` (padded (nb, T, A)).
    fn backward_tape(
        &self,
        tape: &Tape,
        film: &[f32],
        dout: &[f32],
        g: &mut NetGrads,
        dfilm: &mut [f32],
        s: &mut GradScratch,
    ) {
        let nb = tape.nb;
        let len = self.cfg.horizon;
        let d0 = self.final_gn.gamma.len();
        let mut nscr = Vec::new();
        let mut dm = vec![0.0f32; padded_len(nb, len, d0)];
        let (fx, fm) = (&tape.fin_x, &tape.fin_m);
        conv_backward(
            &self.final_out,
            fm,
            nb,
            len,
            dout,
            &mut g.final_out,
            Some(&mut dm),
            s,
        );
        let mut dh = vec![0.0f32; dm.len()];
        let sl = stats_len(&self.final_gn);
        for b in 0..nb {
            let r = interior(b, len, d0)..interior(b, len, d0) + len * d0;
            let ng = NormGrads {
                gamma: &mut g.final_gn.g,
                beta: &mut g.final_gn.b,
                film: None,
            };
            let st = &tape.fin_st[b * sl..(b + 1) * sl];
            let (x, dy) = (&tape.fin_h[r.clone()], &dm[r.clone()]);
            gn_backward(&self.final_gn, x, st, dy, &mut dh[r], ng, &mut nscr);
        }
        let mut d = vec![0.0f32; dm.len()];
        conv_backward(
            &self.final_conv,
            fx,
            nb,
            len,
            &dh,
            &mut g.final_conv,
            Some(&mut d),
            s,
        );
        let levels = self.down.len();
        let mut dskips: Vec<Vec<f32>> = vec![Vec::new(); levels];
        for (i, stage) in self.up.iter().enumerate().rev() {
            let (st, sg) = (&tape.up[i], &mut g.up[i]);
            let conv = stage.resample.as_ref().expect("up stages resample");
            let c = stage.blocks[1].c_out;
            let mut dd = vec![0.0f32; padded_len(nb, st.len, c)];
            let rg = sg.resample.as_mut().expect("up stages resample");
            conv_backward(conv, &st.out, nb, st.len, &d, rg, Some(&mut dd), s);
            d = dd;
            for j in (0..2).rev() {
                let (blk, bt, bg) = (&stage.blocks[j], &st.blocks[j], &mut sg.blocks[j]);
                d = self
                    .block_backward(blk, bt, nb, &d, bg, film, dfilm, true, s, &mut nscr)
                    .expect("dx requested");
            }
            // Split ∂(concat) into the upper path's and the skip's channels.
            let cc = st.blocks[0].c_in;
            let half = cc / 2;
            let rows = nb * (st.len + 2 * PAD);
            let (mut dx, mut ds) = (vec![0.0f32; rows * half], vec![0.0f32; rows * half]);
            for ((src, x), sk) in d
                .chunks_exact(cc)
                .zip(dx.chunks_exact_mut(half))
                .zip(ds.chunks_exact_mut(half))
            {
                x.copy_from_slice(&src[..half]);
                sk.copy_from_slice(&src[half..]);
            }
            dskips[levels - 1 - i] = ds;
            d = dx;
        }
        for (j, blk) in self.mid.iter().enumerate().rev() {
            let (bt, bg) = (&tape.mid[j], &mut g.mid[j]);
            d = self
                .block_backward(blk, bt, nb, &d, bg, film, dfilm, true, s, &mut nscr)
                .expect("dx requested");
        }
        for (i, stage) in self.down.iter().enumerate().rev() {
            let (st, sg) = (&tape.down[i], &mut g.down[i]);
            if let (Some(conv), Some(rg)) = (&stage.resample, sg.resample.as_mut()) {
                let c = stage.blocks[1].c_out;
                let mut dd = vec![0.0f32; padded_len(nb, st.len, c)];
                conv_backward(conv, &st.out, nb, st.len, &d, rg, Some(&mut dd), s);
                d = dd;
            }
            if !dskips[i].is_empty() {
                for (x, &v) in d.iter_mut().zip(&dskips[i]) {
                    *x += v;
                }
            }
            for j in (0..2).rev() {
                let (blk, bt, bg) = (&stage.blocks[j], &st.blocks[j], &mut sg.blocks[j]);
                let need = !(i == 0 && j == 0);
                let dx = self.block_backward(blk, bt, nb, &d, bg, film, dfilm, need, s, &mut nscr);
                if let Some(dx) = dx {
                    d = dx;
                }
            }
        }
    }

    /// Backward of one residual block given `dy`; returns ∂L/∂(block input) when `need_dx`.
    #[allow(clippy::too_many_arguments)]
    fn block_backward(
        &self,
        blk: &ResBlock,
        t: &BlockTape,
        nb: usize,
        dy: &[f32],
        g: &mut BlockGrad,
        film: &[f32],
        dfilm: &mut [f32],
        need_dx: bool,
        s: &mut GradScratch,
        nscr: &mut Vec<f32>,
    ) -> Option<Vec<f32>> {
        let (co, len) = (blk.c_out, t.len);
        let w = self.film.n();
        let sl = stats_len(&blk.gn2);
        let ranges = |b: usize| interior(b, len, co)..interior(b, len, co) + len * co;
        let mut dh = vec![0.0f32; padded_len(nb, len, co)];
        for b in 0..nb {
            let r = ranges(b);
            let ng = NormGrads {
                gamma: &mut g.gn2.g,
                beta: &mut g.gn2.b,
                film: None,
            };
            let st = &t.st2[b * sl..(b + 1) * sl];
            let (x, d) = (&t.h2[r.clone()], &dy[r.clone()]);
            gn_backward(&blk.gn2, x, st, d, &mut dh[r], ng, nscr);
        }
        let mut df1 = vec![0.0f32; dh.len()];
        conv_backward(
            &blk.conv2,
            &t.f1,
            nb,
            len,
            &dh,
            &mut g.conv2,
            Some(&mut df1),
            s,
        );
        for b in 0..nb {
            let r = ranges(b);
            let off = b * w + blk.film_offset;
            let ng = NormGrads {
                gamma: &mut g.gn1.g,
                beta: &mut g.gn1.b,
                film: Some((&film[off..off + co], &mut dfilm[off..off + 2 * co])),
            };
            let st = &t.st1[b * sl..(b + 1) * sl];
            let (x, d) = (&t.h1[r.clone()], &df1[r.clone()]);
            gn_backward(&blk.gn1, x, st, d, &mut dh[r], ng, nscr);
        }
        let mut dx = need_dx.then(|| vec![0.0f32; padded_len(nb, len, t.c_in)]);
        conv_backward(
            &blk.conv1,
            &t.x,
            nb,
            len,
            &dh,
            &mut g.conv1,
            dx.as_deref_mut(),
            s,
        );
        match (&blk.residual, g.residual.as_mut()) {
            (Some(conv), Some(rg)) => {
                conv_backward(conv, &t.x, nb, len, dy, rg, dx.as_deref_mut(), s);
            }
            _ => {
                if let Some(dx) = dx.as_mut() {
                    for (x, &v) in dx.iter_mut().zip(dy) {
                        *x += v;
                    }
                }
            }
        }
        dx
    }
}
