//! 2-D convolutions over padded channels-last maps (`map.rs`) as packed GEMMs, and their
//! backward pass.
//!
//! A k x k convolution is split by kernel row: for kernel row `r`, output pixel (y, x) reads
//! the `k · C_in` contiguous values of input row `s·y + r - pad` starting at column `s·x - pad`
//! (border pixels included), so each kernel row is one GEMM of K = k · C_in against its own
//! packed (K, C_out) weight slice; the first writes (with the bias), the others accumulate.
//! The backward pass runs the shared GEMM backward of `fast/grad_conv.rs` per kernel row:
//! ∂W_r = colᵀ · ∂Y, ∂X += col2im(∂Y · W_rᵀ) (border pixels of ∂X receive values nobody reads).

use super::map::Dims;
use crate::fast::gemm::PackedLinear;
use crate::fast::grad_conv::{GradScratch, LinGrad, linear_backward};

/// A Conv2d(C_in, C_out, k, stride, pad) with its weights packed per kernel row.
pub(crate) struct Conv2d {
    /// Kernel row `r`: `W_r[(dx · C_in + c), o] = w[o, c, r, dx]`; row 0 carries the bias.
    pub(crate) rows: Vec<PackedLinear>,
    /// Input channels.
    pub(crate) c_in: usize,
    /// Output channels.
    pub(crate) c_out: usize,
    /// Kernel size (square).
    pub(crate) k: usize,
    /// Stride (both axes).
    pub(crate) stride: usize,
    /// Zero padding (both axes).
    pub(crate) pad: usize,
}

impl Conv2d {
    /// Pack a torch-layout weight (C_out, C_in, k, k) and optional bias (C_out).
    pub(crate) fn new(
        w: &[f32],
        bias: Option<&[f32]>,
        [c_out, c_in, k]: [usize; 3],
        stride: usize,
        pad: usize,
    ) -> Self {
        let zero = vec![0.0; c_out];
        let rows = (0..k)
            .map(|r| {
                let b = if r == 0 { bias.unwrap_or(&zero) } else { &zero };
                PackedLinear::new(
                    k * c_in,
                    c_out,
                    |p, o| w[((o * c_in + p % c_in) * k + r) * k + p / c_in],
                    b,
                )
            })
            .collect();
        Self {
            rows,
            c_in,
            c_out,
            k,
            stride,
            pad,
        }
    }

    /// Output (height, width) for an input of `h` x `w` pixels.
    pub(crate) fn out_size(&self, h: usize, w: usize) -> (usize, usize) {
        let o = |n: usize| (n + 2 * self.pad - self.k) / self.stride + 1;
        (o(h), o(w))
    }

    /// A-row offsets of kernel row 0 (`a`) and output offsets (`c`) of every output pixel;
    /// kernel row `r` reads `a[i] + r · wp · C_in`.
    fn offsets(&self, xd: Dims, yd: Dims) -> (Vec<usize>, Vec<usize>) {
        debug_assert!(xd.p >= self.pad, "input border narrower than the padding");
        let shift = xd.p - self.pad;
        let m = yd.n * yd.h * yd.w;
        let (mut a, mut c) = (Vec::with_capacity(m), Vec::with_capacity(m));
        for b in 0..yd.n {
            for oy in 0..yd.h {
                for ox in 0..yd.w {
                    let (iy, ix) = (oy * self.stride + shift, ox * self.stride + shift);
                    a.push(xd.padded_at(b, iy, ix));
                    c.push(yd.at(b, oy, ox));
                }
            }
        }
        (a, c)
    }

    /// Dims of the output for input dims `xd`, with border `p`.
    pub(crate) fn out_dims(&self, xd: Dims, p: usize) -> Dims {
        let (h, w) = self.out_size(xd.h, xd.w);
        Dims::new(xd.n, h, w, self.c_out, p)
    }

    /// `y = conv(x)` into the interior of `y` (dims `yd`, border untouched). With `split`, large
    /// GEMMs share their columns between two threads.
    pub(crate) fn forward(&self, x: &[f32], xd: Dims, y: &mut [f32], yd: Dims, split: bool) {
        let (mut a, c) = self.offsets(xd, yd);
        let step = xd.wp() * xd.c;
        for (r, lin) in self.rows.iter().enumerate() {
            if r == 0 {
                lin.run(x, &a, y, &c, split);
            } else {
                a.iter_mut().for_each(|o| *o += step);
                lin.run_accumulate(x, &a, y, &c, split);
            }
        }
    }

    /// Backward of [`Conv2d::forward`]: adds ∂W, ∂b to `g` and, when `dx` is given, adds ∂L/∂x
    /// into it (laid out like `x`).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward(
        &self,
        x: &[f32],
        xd: Dims,
        dy: &[f32],
        yd: Dims,
        g: &mut ConvGrad,
        mut dx: Option<&mut [f32]>,
        s: &mut GradScratch,
    ) {
        let (mut a, c) = self.offsets(xd, yd);
        let step = xd.wp() * xd.c;
        for (r, (lin, gr)) in self.rows.iter().zip(&mut g.rows).enumerate() {
            if r > 0 {
                a.iter_mut().for_each(|o| *o += step);
            }
            linear_backward(lin, x, &a, dy, &c, gr, dx.as_deref_mut(), s);
        }
    }

    /// Pack every kernel row's Wᵀ now (the backward pass needs them), not on first use.
    pub(crate) fn prepare_backward(&self) {
        for lin in &self.rows {
            lin.transposed();
        }
    }
}

/// Gradient of one [`Conv2d`], kept per kernel row in the GEMM layout.
#[derive(Clone)]
pub(crate) struct ConvGrad {
    /// ∂W_r (k · C_in, C_out) and ∂b (every row's ∂b is the same sum; row 0's is used).
    pub(crate) rows: Vec<LinGrad>,
}

impl ConvGrad {
    /// Zero gradient shaped like `conv`.
    pub(crate) fn zeros(conv: &Conv2d) -> Self {
        Self {
            rows: conv.rows.iter().map(LinGrad::zeros).collect(),
        }
    }

    /// `self += other`.
    pub(crate) fn add(&mut self, other: &ConvGrad) {
        for (a, b) in self.rows.iter_mut().zip(&other.rows) {
            a.w.iter_mut().zip(&b.w).for_each(|(x, y)| *x += y);
            a.b.iter_mut().zip(&b.b).for_each(|(x, y)| *x += y);
        }
    }

    /// ∂W in torch layout (C_out, C_in, k, k) for `conv`.
    pub(crate) fn weight(&self, conv: &Conv2d) -> Vec<f32> {
        let (ci, co, k) = (conv.c_in, conv.c_out, conv.k);
        let mut out = vec![0.0; co * ci * k * k];
        for (r, gr) in self.rows.iter().enumerate() {
            for dx in 0..k {
                for c in 0..ci {
                    let src = &gr.w[(dx * ci + c) * co..(dx * ci + c + 1) * co];
                    for (o, &v) in src.iter().enumerate() {
                        out[((o * ci + c) * k + r) * k + dx] = v;
                    }
                }
            }
        }
        out
    }

    /// ∂b (C_out).
    pub(crate) fn bias(&self) -> Vec<f32> {
        self.rows[0].b.clone()
    }
}
