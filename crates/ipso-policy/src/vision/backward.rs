//! The backward pass of one recorded chunk (`tape.rs`): from ∂L/∂features to every
//! parameter's gradient, layer by layer in reverse (Linear + ReLU, SpatialSoftmax, its 1x1
//! conv, the blocks — GN/ReLU/residual, convolutions, downsample — the pool and the stem).
//! ∂L/∂image is not formed (nothing upstream learns).

use super::grads::{BlockGrad, NetGrad, NormGrad};
use super::map::Dims;
use super::norm2d::GroupNorm2d;
use super::pool;
use super::resnet::{Block, Net, dense_rows, rows_of};
use super::softmax;
use super::tape::{BlockTape, ChunkTape, NormTape};
use crate::fast::grad_conv::{GradScratch, linear_backward};

/// Backward of a recorded GN step (dims `d`) from ∂L/∂output `dy`: adds ∂γ, ∂β to `g`,
/// returns ∂L/∂(GN input) and, with `want_res`, ∂L/∂(residual).
fn norm_backward(
    gn: &GroupNorm2d,
    t: &NormTape,
    d: Dims,
    relu: bool,
    dy: &[f32],
    g: &mut NormGrad,
    want_res: bool,
) -> (Vec<f32>, Option<Vec<f32>>) {
    let sl = gn.stats_len();
    let mut dx = d.zeros();
    let mut dres = want_res.then(|| d.zeros());
    for b in 0..d.n {
        let (rows, len) = rows_of(d, b);
        gn.backward(
            (&t.pre, &t.post, dy),
            &rows,
            len,
            &t.st[b * sl..(b + 1) * sl],
            relu,
            (&mut g.gamma, &mut g.beta),
            &mut dx,
            dres.as_deref_mut(),
        );
    }
    (dx, dres)
}

impl Block {
    /// Backward of the block from ∂L/∂output `dy`; returns ∂L/∂input (dims `t.xd`).
    fn backward(
        &self,
        x: &[f32],
        t: &BlockTape,
        dy: &[f32],
        g: &mut BlockGrad,
        s: &mut GradScratch,
    ) -> Vec<f32> {
        let (xd, hd) = (t.xd, t.hd);
        let (dy2, dres) = norm_backward(&self.gn2, &t.y, hd, true, dy, &mut g.gn2, true);
        let dres = dres.unwrap_or_default();
        let mut dh = hd.zeros();
        self.conv2
            .backward(&t.h.post, hd, &dy2, hd, &mut g.conv2, Some(&mut dh), s);
        drop(dy2);
        let (dh1, _) = norm_backward(&self.gn1, &t.h, hd, true, &dh, &mut g.gn1, false);
        drop(dh);
        let mut dx = xd.zeros();
        self.conv1
            .backward(x, xd, &dh1, hd, &mut g.conv1, Some(&mut dx), s);
        match (&self.down, &t.down, &mut g.down) {
            (Some((conv, gn)), Some(dt), Some((gc, gg))) => {
                let (dd, _) = norm_backward(gn, dt, hd, false, &dres, gg, false);
                conv.backward(x, xd, &dd, hd, gc, Some(&mut dx), s);
            }
            _ => {
                // Identity: same dims; add ∂residual on the interior.
                for b in 0..hd.n {
                    let (rows, len) = rows_of(hd, b);
                    for o in rows {
                        let (d, r) = (&mut dx[o..o + len], &dres[o..o + len]);
                        d.iter_mut().zip(r).for_each(|(a, &v)| *a += v);
                    }
                }
            }
        }
        dx
    }
}

impl Net {
    /// Backward of chunk `t` from ∂L/∂features `dfeat` (n, F), adding into `g`.
    pub(crate) fn backward_tape(
        &self,
        t: &ChunkTape,
        dfeat: &[f32],
        g: &mut NetGrad,
        s: &mut GradScratch,
    ) {
        let n = t.d0.n;
        let k = self.keypoints();
        let f = self.out.n();
        // Linear + ReLU.
        let dz: Vec<f32> = dfeat
            .iter()
            .zip(&t.feat)
            .map(|(&d, &y)| if y > 0.0 { d } else { 0.0 })
            .collect();
        let mut dkp = vec![0.0; n * 2 * k];
        let (ar, cr) = (dense_rows(n, 2 * k), dense_rows(n, f));
        linear_backward(
            &self.out,
            &t.kp,
            &ar,
            &dz,
            &cr,
            &mut g.out,
            Some(&mut dkp),
            s,
        );
        // SpatialSoftmax.
        let dk = t.dk;
        let hw = dk.h * dk.w;
        let mut dlogits = dk.zeros();
        let per = t
            .probs
            .chunks_exact(hw * k)
            .zip(dlogits.chunks_exact_mut(hw * k));
        for ((p, dl), dout) in per.zip(dkp.chunks_exact(2 * k)) {
            softmax::backward(p, k, &self.pos, dout, dl);
        }
        // Its 1x1 convolution.
        let (x, xd) = match t.blocks.last() {
            Some(bt) => (&bt.y.post[..], bt.hd),
            None => (&t.pooled[..], t.dp),
        };
        let mut dx = xd.zeros();
        self.kp
            .backward(x, xd, &dlogits, dk, &mut g.kp, Some(&mut dx), s);
        drop(dlogits);
        // The blocks, last first.
        for i in (0..self.blocks.len()).rev() {
            let input = if i == 0 {
                &t.pooled[..]
            } else {
                &t.blocks[i - 1].y.post[..]
            };
            dx = self.blocks[i].backward(input, &t.blocks[i], &dx, &mut g.blocks[i], s);
        }
        // Max pool, stem GN + ReLU, stem conv.
        let mut ds = t.d1.zeros();
        pool::backward(&dx, t.dp, &t.argmax, &mut ds);
        drop(dx);
        let (dpre, _) = norm_backward(
            &self.stem_gn,
            &t.stem,
            t.d1,
            true,
            &ds,
            &mut g.stem_gn,
            false,
        );
        self.stem
            .backward(&t.x0, t.d0, &dpre, t.d1, &mut g.stem, None, s);
    }
}
