//! The conditioning path for training: step embedding → Linear → Mish → Linear, concat with the
//! global condition, Mish, and every block's FiLM layer — once per sample, keeping the
//! activations — and its backward pass from ∂L/∂(FiLM rows) to the three layers' gradients
//! and ∂L/∂(global condition) (what an image encoder upstream of the condition needs).

use super::act::{mish, mish_grad};
use super::embed::sinusoidal;
use super::grad_conv::{GradScratch, LinGrad, linear_backward};
use super::grads::CondGrads;
use super::unet::FastUnet;

/// Activations of the conditioning path, one row per sample.
pub(crate) struct CondTape {
    n: usize,
    /// Sinusoidal embeddings (n, d).
    emb: Vec<f32>,
    /// First linear's output before / after Mish (n, 4d).
    hid_pre: Vec<f32>,
    hid: Vec<f32>,
    /// concat(step features, cond) before / after Mish (n, d + cond_dim).
    full_pre: Vec<f32>,
    full: Vec<f32>,
    /// FiLM rows (n, film width).
    pub(crate) film: Vec<f32>,
}

fn offs(n: usize, w: usize) -> Vec<usize> {
    (0..n).map(|i| i * w).collect()
}

impl FastUnet {
    /// Conditioning path of every sample: `timesteps` (n), `cond` (n, cond_dim).
    pub(crate) fn cond_forward(&self, timesteps: &[f32], cond: &[f32], split: bool) -> CondTape {
        let n = timesteps.len();
        let d = self.cfg.step_embed_dim;
        let cd = self.cfg.cond_dim;
        let fd = d + cd;
        let mut emb = vec![0.0f32; n * d];
        for (i, &t) in timesteps.iter().enumerate() {
            sinusoidal(t, d, &mut emb[i * d..(i + 1) * d]);
        }
        let mut hid_pre = vec![0.0f32; n * 4 * d];
        self.step1
            .run(&emb, &offs(n, d), &mut hid_pre, &offs(n, 4 * d), split);
        let hid: Vec<f32> = hid_pre.iter().map(|&v| mish(v)).collect();
        let mut full_pre = vec![0.0f32; n * fd];
        self.step2
            .run(&hid, &offs(n, 4 * d), &mut full_pre, &offs(n, fd), split);
        for i in 0..n {
            full_pre[i * fd + d..(i + 1) * fd].copy_from_slice(&cond[i * cd..(i + 1) * cd]);
        }
        let full: Vec<f32> = full_pre.iter().map(|&v| mish(v)).collect();
        let w = self.film.n();
        let mut film = vec![0.0f32; n * w];
        self.film
            .run(&full, &offs(n, fd), &mut film, &offs(n, w), split);
        CondTape {
            n,
            emb,
            hid_pre,
            hid,
            full_pre,
            full,
            film,
        }
    }

    /// Gradients of the conditioning path's layers given `dfilm` = ∂L/∂(FiLM rows), and
    /// ∂L/∂cond (n, cond_dim).
    pub(crate) fn cond_backward(
        &self,
        t: &CondTape,
        dfilm: &[f32],
        split: bool,
    ) -> (CondGrads, Vec<f32>) {
        let n = t.n;
        let d = self.cfg.step_embed_dim;
        let cd = self.cfg.cond_dim;
        let fd = d + cd;
        let w = self.film.n();
        let mut s = GradScratch::default();
        s.split = split;
        let mut film = LinGrad::zeros(&self.film);
        let mut dfull = vec![0.0f32; n * fd];
        let (of, ow) = (offs(n, fd), offs(n, w));
        linear_backward(
            &self.film,
            &t.full,
            &of,
            dfilm,
            &ow,
            &mut film,
            Some(&mut dfull),
            &mut s,
        );
        // The step features (the first d columns) lead back to parameters, the rest to the
        // condition.
        let mut dstep = vec![0.0f32; n * d];
        let mut dcond = vec![0.0f32; n * cd];
        for i in 0..n {
            for j in 0..fd {
                let k = i * fd + j;
                let g = dfull[k] * mish_grad(t.full_pre[k]).1;
                match j < d {
                    true => dstep[i * d + j] = g,
                    false => dcond[i * cd + j - d] = g,
                }
            }
        }
        let mut step2 = LinGrad::zeros(&self.step2);
        let mut dhid = vec![0.0f32; n * 4 * d];
        let (oh, od) = (offs(n, 4 * d), offs(n, d));
        linear_backward(
            &self.step2,
            &t.hid,
            &oh,
            &dstep,
            &od,
            &mut step2,
            Some(&mut dhid),
            &mut s,
        );
        for (g, &x) in dhid.iter_mut().zip(&t.hid_pre) {
            *g *= mish_grad(x).1;
        }
        let mut step1 = LinGrad::zeros(&self.step1);
        linear_backward(
            &self.step1,
            &t.emb,
            &od,
            &dhid,
            &oh,
            &mut step1,
            None,
            &mut s,
        );
        (CondGrads { step1, step2, film }, dcond)
    }
}
