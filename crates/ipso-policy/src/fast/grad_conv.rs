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
//!
//! For convolutions planned in position groups (`conv.rs`), the terms of taps on pad rows are
//! skipped: ∂W of tap `j` sums only over the (contiguous) rows where `j` is live, and ∂X computes
//! only the live taps' columns of each group.

use super::conv::{Conv, Group};
use super::gemm::PackedLinear;
use super::kernel::NR;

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
    groups: Vec<Group>,
    buf: Vec<f32>,
    /// ∂Y packed as the right operand of the ∂W product.
    dy: PackedLinear,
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
    let mut groups = std::mem::take(&mut s.groups);
    conv.plan(nb, t_in, &mut a, &mut c, &mut groups);
    if groups.len() == 1 && groups[0].taps == (0..conv.taps) {
        linear_backward(&conv.lin, x, &a, dy, &c, g, dx, s);
    } else {
        grouped_backward(conv, x, &a, dy, &c, &groups, g, dx, s);
    }
    (s.a, s.c, s.groups) = (a, c, groups);
}

/// ∂b += Σ_rows ∂Y[row].
fn bias_grad(b: &mut [f32], dy: &[f32], c_offs: &[usize]) {
    let n = b.len();
    for &o in c_offs {
        for (b, &d) in b.iter_mut().zip(&dy[o..o + n]) {
            *b += d;
        }
    }
}

/// colᵀ (K, M) into `buf`: row `p` holds `x[a_offs[i] + p]` for every row `i`.
fn gather_cols(x: &[f32], a_offs: &[usize], k: usize, buf: &mut Vec<f32>) {
    let m = a_offs.len();
    buf.clear();
    buf.resize(k * m, 0.0);
    const BLOCK: usize = 16;
    for i0 in (0..m).step_by(BLOCK) {
        let i1 = (i0 + BLOCK).min(m);
        for p in 0..k {
            let dst = &mut buf[p * m + i0..p * m + i1];
            for (d, &o) in dst.iter_mut().zip(&a_offs[i0..i1]) {
                *d = x[o + p];
            }
        }
    }
}

/// The ∂W set-up of both backward paths: ∂b accumulated, ∂Y packed as the right operand
/// (`s.dy`), colᵀ (K, M) gathered into `s.buf`, and the row offsets of colᵀ (`s.offs`) and of
/// ∂W (`s.offs2`).
#[allow(clippy::too_many_arguments)]
fn dw_setup(
    x: &[f32],
    a_offs: &[usize],
    dy: &[f32],
    c_offs: &[usize],
    k: usize,
    n: usize,
    g: &mut LinGrad,
    s: &mut GradScratch,
) {
    let m = a_offs.len();
    bias_grad(&mut g.b, dy, c_offs);
    s.dy.repack_rows(dy, c_offs, n);
    gather_cols(x, a_offs, k, &mut s.buf);
    s.offs.clear();
    s.offs.extend((0..k).map(|p| p * m));
    s.offs2.clear();
    s.offs2.extend((0..k).map(|p| p * n));
}

/// The ∂X set-up of both backward paths: `s.buf` zeroed to (M, K) and `s.offs` its row offsets.
fn dx_setup(m: usize, k: usize, s: &mut GradScratch) {
    s.buf.clear();
    s.buf.resize(m * k, 0.0);
    s.offs.clear();
    s.offs.extend((0..m).map(|i| i * k));
}

/// [`linear_backward`] for a convolution whose rows are planned in `groups`, skipping the
/// terms of taps outside each group's live range.
#[allow(clippy::too_many_arguments)]
fn grouped_backward(
    conv: &Conv,
    x: &[f32],
    a_offs: &[usize],
    dy: &[f32],
    c_offs: &[usize],
    groups: &[Group],
    g: &mut LinGrad,
    dx: Option<&mut [f32]>,
    s: &mut GradScratch,
) {
    let lin = &conv.lin;
    let (k, n, ci) = (lin.k(), lin.n(), conv.c_in);
    let m = a_offs.len();
    dw_setup(x, a_offs, dy, c_offs, k, n, g, s);
    for j in 0..conv.taps {
        let mut live = groups.iter().filter(|gr| gr.taps.contains(&j));
        let Some(first) = live.next() else { continue };
        let end = live.next_back().map_or(first.rows.end, |gr| gr.rows.end);
        let (p, q) = (
            &s.offs[j * ci..(j + 1) * ci],
            &s.offs2[j * ci..(j + 1) * ci],
        );
        let rows = first.rows.start..end;
        s.dy.run_accumulate_part(&s.buf, p, &mut g.w, q, s.split, rows);
    }
    let Some(dx) = dx else {
        return;
    };
    let wt = lin.transposed();
    dx_setup(m, k, s);
    for gr in groups {
        let cols = gr.taps.start * ci..gr.taps.end * ci;
        let panels = (ci % NR == 0).then_some(cols.start / NR..cols.end / NR);
        let (co, oo) = (&c_offs[gr.rows.clone()], &s.offs[gr.rows.clone()]);
        wt.run_part(dy, co, &mut s.buf, oo, s.split, 0..n, panels);
        for i in gr.rows.clone() {
            let (src, o) = (&s.buf[i * k + cols.start..i * k + cols.end], a_offs[i]);
            for (d, &v) in dx[o + cols.start..o + cols.end].iter_mut().zip(src) {
                *d += v;
            }
        }
    }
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
    // ∂W += colᵀ · ∂Y with colᵀ (K, M) gathered from the input rows.
    dw_setup(x, a_offs, dy, c_offs, k, n, g, s);
    s.dy.run_accumulate(&s.buf, &s.offs, &mut g.w, &s.offs2, s.split);
    // ∂X: rows of ∂Y · Wᵀ, scattered back.
    let Some(dx) = dx else {
        return;
    };
    let wt = lin.transposed();
    dx_setup(m, k, s);
    wt.run(dy, c_offs, &mut s.buf, &s.offs, s.split);
    for (row, &o) in s.buf.chunks_exact(k).zip(a_offs) {
        for (d, &v) in dx[o..o + k].iter_mut().zip(row) {
            *d += v;
        }
    }
}
