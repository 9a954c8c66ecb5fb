//! Backward pass of the GEMM layers (convolutions over padded channels-last activations, and
//! linear maps): for `Y[row] = b + A[row] · W` with A rows read at offsets of the input,
//!
//! * ∂b = Σ_rows ∂Y[row];
//! * ∂W = im2col(X)ᵀ · ∂Y, a GEMM with ∂Y packed as the right operand and im2col(X)ᵀ gathered
//!   into contiguous rows;
//! * ∂X = col2im(∂Y · Wᵀ): a GEMM against the packed `Wᵀ`, then each row scatter-added back to
//!   the input positions it was read from (overlapping rows accumulate).
//!
//! Gradients are kept in the GEMM layout (K, N) of the forward weights; the mapping to tensor
//! layouts lives in `grads.rs`.

use super::conv::Conv;
use super::gemm::PackedLinear;

/// Gradient of one GEMM layer in its GEMM layout: `w` (K, N) row-major, `b` (N).
#[derive(Clone)]
pub(crate) struct LinGrad {
    /// ∂L/∂W, (K, N).
    pub(crate) w: Vec<f32>,
    /// ∂L/∂b, (N).
    pub(crate) b: Vec<f32>,
}

impl LinGrad {
    /// Zero gradient shaped like `lin`.
    pub(crate) fn zeros(lin: &PackedLinear) -> Self {
        Self {
            w: vec![0.0; lin.k() * lin.n()],
            b: vec![0.0; lin.n()],
        }
    }
}

/// Buffers reused across backward calls.
#[derive(Default)]
pub(crate) struct GradScratch {
    a: Vec<usize>,
    c: Vec<usize>,
    offs: Vec<usize>,
    offs2: Vec<usize>,
    buf: Vec<f32>,
    /// Whether GEMMs may split their columns over two threads.
    pub(crate) split: bool,
}

/// Backward of `y = conv(x)` for `nb` samples of input length `t_in`: adds ∂W, ∂b to `g` and,
/// when `dx` is given, scatter-adds ∂L/∂x into it (padded like `x`; its pad rows receive junk
/// that nothing reads).
#[allow(clippy::too_many_arguments)]
pub(crate) fn conv_backward(
    conv: &Conv,
    x: &[f32],
    nb: usize,
    t_in: usize,
    dy: &[f32],
    g: &mut LinGrad,
    dx: Option<&mut [f32]>,
    s: &mut GradScratch,
) {
    let (mut a, mut c) = (std::mem::take(&mut s.a), std::mem::take(&mut s.c));
    conv.offsets(nb, t_in, &mut a, &mut c);
    linear_backward(&conv.lin, x, &a, dy, &c, g, dx, s);
    (s.a, s.c) = (a, c);
}

/// Backward of `Y[i] = b + X[a_offs[i] ..] · W` (output rows at `c_offs`): see the module doc.
#[allow(clippy::too_many_arguments)]
pub(crate) fn linear_backward(
    lin: &PackedLinear,
    x: &[f32],
    a_offs: &[usize],
    dy: &[f32],
    c_offs: &[usize],
    g: &mut LinGrad,
    dx: Option<&mut [f32]>,
    s: &mut GradScratch,
) {
    let (k, n) = (lin.k(), lin.n());
    let m = a_offs.len();
    if m == 0 {
        return;
    }
    for &o in c_offs {
        for (b, &d) in g.b.iter_mut().zip(&dy[o..o + n]) {
            *b += d;
        }
    }
    // ∂W += colᵀ · ∂Y with colᵀ (K, M) gathered from the input rows.
    let packed_dy = PackedLinear::new(m, n, |i, j| dy[c_offs[i] + j], &[]);
    s.buf.clear();
    s.buf.resize(k * m, 0.0);
    const BLOCK: usize = 16;
    for i0 in (0..m).step_by(BLOCK) {
        let i1 = (i0 + BLOCK).min(m);
        for p in 0..k {
            let dst = &mut s.buf[p * m + i0..p * m + i1];
            for (d, &o) in dst.iter_mut().zip(&a_offs[i0..i1]) {
                *d = x[o + p];
            }
        }
    }
    s.offs.clear();
    s.offs.extend((0..k).map(|p| p * m));
    s.offs2.clear();
    s.offs2.extend((0..k).map(|p| p * n));
    packed_dy.run_accumulate(&s.buf, &s.offs, &mut g.w, &s.offs2, s.split);
    // ∂X: rows of ∂Y · Wᵀ, scattered back.
    let Some(dx) = dx else {
        return;
    };
    let wt = lin.transposed();
    s.buf.clear();
    s.buf.resize(m * k, 0.0);
    s.offs.clear();
    s.offs.extend((0..m).map(|i| i * k));
    wt.run(dy, c_offs, &mut s.buf, &s.offs, s.split);
    for (row, &o) in s.buf.chunks_exact(k).zip(a_offs) {
        for (d, &v) in dx[o..o + k].iter_mut().zip(row) {
            *d += v;
        }
    }
}
