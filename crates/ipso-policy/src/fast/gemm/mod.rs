//! Dense layers as GEMM over pre-packed weights: `C[row] = bias + A[row] · W`.
//!
//! A is never packed: each output row names the offset of its own K-long, contiguous row of A
//! in the input buffer. With channels-last activations padded by zero rows, the K = taps·C_in
//! values a convolution needs for one output position are such a contiguous run, so im2col is
//! free (rows of neighbouring positions overlap in memory). W is packed once, at load time, into
//! panels of 16 output columns.

use std::sync::OnceLock;

use super::kernel::{self, Init, MR, NR};

/// Cache blocking over K (a 16-wide weight panel of `KC` rows is 16 KiB, L1-resident).
const KC: usize = 256;
/// Cache blocking over rows (the A rows of one block stay in L2 while the panels stream);
/// 258 = 43 micro-tiles covers the 256 rows of a 64-sample chunk at T = 4.
const MC: usize = 258;
/// Multiply-adds above which a split product is worth two tasks.
const SPLIT_WORK: usize = 1 << 20;

/// 16 floats on one 64-byte cache line.
#[repr(C, align(64))]
#[derive(Clone, Copy)]
struct Lane([f32; NR]);

/// A linear map `y = x W + b` with `W` of shape (K, N), packed for the micro-kernel.
#[derive(Default)]
pub(crate) struct PackedLinear {
    k: usize,
    n: usize,
    /// Panel `jp` holds `W[p][16 jp .. 16 jp + 16]` at index `jp * k + p` (zero-padded).
    panels: Vec<Lane>,
    /// The bias, zero-padded to whole panels.
    bias: Vec<Lane>,
    /// `Wᵀ` packed the same way (zero bias), built on first use by the backward pass.
    t: OnceLock<Box<PackedLinear>>,
}

impl PackedLinear {
    /// Pack `W[p][j] = w(p, j)` for `p < k`, `j < n`, and the bias (length `n`). Large
    /// matrices pack their panels on the rayon threads (plain copies: the same result).
    pub(crate) fn new(
        k: usize,
        n: usize,
        w: impl Fn(usize, usize) -> f32 + Sync,
        bias: &[f32],
    ) -> Self {
        use rayon::prelude::*;
        /// Weights below which packing stays on the calling thread.
        const PARALLEL_FROM: usize = 1 << 16;
        let np = n.div_ceil(NR);
        let mut panels = vec![Lane([0.0; NR]); np * k];
        let pack = |jp: usize, panel: &mut [Lane]| {
            for (p, lane) in panel.iter_mut().enumerate() {
                for (jj, v) in lane.0.iter_mut().enumerate() {
                    let j = jp * NR + jj;
                    if j < n {
                        *v = w(p, j);
                    }
                }
            }
        };
        // A panel holds k lanes (none when k = 0).
        if k * n >= PARALLEL_FROM {
            panels
                .par_chunks_mut(k)
                .enumerate()
                .for_each(|(jp, panel)| pack(jp, panel));
        } else if k > 0 {
            for (jp, panel) in panels.chunks_mut(k).enumerate() {
                pack(jp, panel);
            }
        }
        let mut b = vec![Lane([0.0; NR]); np];
        for (j, &v) in bias.iter().enumerate().take(n) {
            b[j / NR].0[j % NR] = v;
        }
        Self {
            k,
            n,
            panels,
            bias: b,
            t: OnceLock::new(),
        }
    }

    /// Repack in place (zero bias, buffers reused) with `W[p] = src[offs[p] .. + n]`: the rows
    /// of a row-major matrix, e.g. ∂Y as the right operand of ∂W = colᵀ · ∂Y.
    pub(crate) fn repack_rows(&mut self, src: &[f32], offs: &[usize], n: usize) {
        let k = offs.len();
        let np = n.div_ceil(NR);
        self.panels.clear();
        self.panels.resize(np * k, Lane([0.0; NR]));
        for (p, &o) in offs.iter().enumerate() {
            let row = &src[o..o + n];
            for (jp, chunk) in row.chunks(NR).enumerate() {
                self.panels[jp * k + p].0[..chunk.len()].copy_from_slice(chunk);
            }
        }
        self.bias.clear();
        self.bias.resize(np, Lane([0.0; NR]));
        (self.k, self.n) = (k, n);
        self.t = OnceLock::new();
    }

    /// Input width K.
    pub(crate) fn k(&self) -> usize {
        self.k
    }

    /// The weight `W[p][j]`.
    pub(crate) fn get(&self, p: usize, j: usize) -> f32 {
        self.panels[(j / NR) * self.k + p].0[j % NR]
    }

    /// `Wᵀ` (N, K) with zero bias, packed once on first call and kept.
    pub(crate) fn transposed(&self) -> &PackedLinear {
        self.t.get_or_init(|| {
            Box::new(PackedLinear::new(
                self.n,
                self.k,
                |p, j| self.get(j, p),
                &vec![0.0; self.k],
            ))
        })
    }

    /// Output width N.
    pub(crate) fn n(&self) -> usize {
        self.n
    }

    /// For each row `i < a_offs.len()`: `c[c_offs[i] .. + N] = bias + a[a_offs[i] .. + K] · W`.
    ///
    /// Output rows must not overlap one another. Panics if any row lies outside its buffer
    /// (an internal invariant: the callers derive offsets from validated shapes). With `split`,
    /// a large product is shared by two rayon tasks, each computing half of the columns.
    pub(crate) fn run(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
    ) {
        self.run_impl(a, a_offs, c, c_offs, split, false, 0..self.k, None)
    }

    /// As [`PackedLinear::run`] with only rows `ks` of W (A columns `ks`, the rest taken as
    /// zero; `a_offs` still name each A row's column 0), and, with `cols = Some(range)`, only the
    /// weight panels `range` (output columns `16·range`, the others left untouched).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn run_part(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
        ks: std::ops::Range<usize>,
        cols: Option<std::ops::Range<usize>>,
    ) {
        self.run_impl(a, a_offs, c, c_offs, split, false, ks, cols)
    }

    /// As [`PackedLinear::run`] but `c[c_offs[i] .. + N] += a[a_offs[i] .. + K] · W` (no bias).
    pub(crate) fn run_accumulate(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
    ) {
        self.run_impl(a, a_offs, c, c_offs, split, true, 0..self.k, None)
    }

    /// As [`PackedLinear::run_accumulate`] with only rows `ks` of W (see [`Self::run_part`]).
    pub(crate) fn run_accumulate_part(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
        ks: std::ops::Range<usize>,
    ) {
        self.run_impl(a, a_offs, c, c_offs, split, true, ks, None)
    }

    #[allow(clippy::too_many_arguments)]
    fn run_impl(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
        acc: bool,
        ks: std::ops::Range<usize>,
        cols: Option<std::ops::Range<usize>>,
    ) {
        let np = self.n.div_ceil(NR);
        let cols = cols.unwrap_or(0..np);
        assert!(
            ks.start <= ks.end && ks.end <= self.k,
            "K range out of bounds"
        );
        assert!(
            cols.start <= cols.end && cols.end <= np,
            "panel range out of bounds"
        );
        let m = a_offs.len();
        assert_eq!(m, c_offs.len(), "row tables differ in length");
        assert!(
            a_offs.iter().all(|&o| o + ks.end <= a.len()),
            "A row out of bounds"
        );
        assert!(
            c_offs.iter().all(|&o| o + self.n <= c.len()),
            "C row out of bounds"
        );
        let kl = ks.end - ks.start;
        if m == 0 || cols.is_empty() {
            return;
        }
        if kl == 0 {
            if acc {
                return;
            }
            for &o in c_offs {
                for j in cols.start * NR..(cols.end * NR).min(self.n) {
                    c[o + j] = self.bias[j / NR].0[j % NR];
                }
            }
            return;
        }
        let out = OutPtr(c.as_mut_ptr());
        let width = cols.len();
        if split && width >= 2 && m * kl * width * NR >= SPLIT_WORK {
            let half = cols.start + width / 2;
            let (k0, k1) = (ks.clone(), ks);
            // SAFETY (both tasks): the row offsets were bounds-checked above; the two tasks write
            // disjoint column ranges (panels [start, half) and [half, end)) of the same rows,
            // and nothing else touches `c` until both return.
            rayon::join(
                || unsafe { self.panels_range(cols.start..half, a, a_offs, out, c_offs, acc, k0) },
                || unsafe { self.panels_range(half..cols.end, a, a_offs, out, c_offs, acc, k1) },
            );
        } else {
            // SAFETY: as above, one task owning all columns.
            unsafe { self.panels_range(cols, a, a_offs, out, c_offs, acc, ks) };
        }
    }

    /// The product for weight panels `panels` (columns `16·panels`) over W rows `ks`; with
    /// `acc`, added to C.
    ///
    /// # Safety
    /// Every `a_offs[i] + ks.end <= a.len()` and `c_offs[i] + N` is within the buffer `out`
    /// points to; output rows do not overlap; no one else accesses these columns meanwhile.
    #[allow(clippy::too_many_arguments)]
    unsafe fn panels_range(
        &self,
        panels: std::ops::Range<usize>,
        a: &[f32],
        a_offs: &[usize],
        out: OutPtr,
        c_offs: &[usize],
        acc: bool,
        ks: std::ops::Range<usize>,
    ) {
        let m = a_offs.len();
        let kern = kernel::select();
        // Short tiles (the last of a block, or all of a batch-1 layer at T = 4) by row count.
        let short: [_; MR] = std::array::from_fn(|i| kernel::select_rows(i + 1));
        let ap = a.as_ptr();
        let cp = out.0;
        let mut scratch = [[0.0f32; NR]; MR];
        for pc in ks.clone().step_by(KC) {
            let kc = KC.min(ks.end - pc);
            for ic in (0..m).step_by(MC) {
                let mc = MC.min(m - ic);
                for jp in panels.clone() {
                    let b = self.panels[jp * self.k + pc].0.as_ptr();
                    let init = if pc == ks.start && !acc {
                        Init::Bias(self.bias[jp].0.as_ptr())
                    } else {
                        Init::Accumulate
                    };
                    let nr = NR.min(self.n - jp * NR);
                    for ir in (ic..ic + mc).step_by(MR) {
                        let mr = MR.min(ic + mc - ir);
                        // SAFETY: offsets are in bounds (the caller's contract, with column
                        // `jp * NR + nr <= N`); rows past `mr` repeat row `ir` for reading and
                        // write to `scratch` only.
                        unsafe {
                            let arow = |r: usize| ap.add(a_offs[ir + r.min(mr - 1)] + pc);
                            let rows = [arow(0), arow(1), arow(2), arow(3), arow(4), arow(5)];
                            if mr == MR && nr == NR {
                                let crow = |r: usize| cp.add(c_offs[ir + r] + jp * NR);
                                let out = [crow(0), crow(1), crow(2), crow(3), crow(4), crow(5)];
                                kern(kc, &rows, b, &out, init);
                            } else {
                                if matches!(init, Init::Accumulate) {
                                    for (r, s) in scratch.iter_mut().enumerate().take(mr) {
                                        let src = cp.add(c_offs[ir + r] + jp * NR);
                                        std::ptr::copy_nonoverlapping(src, s.as_mut_ptr(), nr);
                                    }
                                }
                                let sp = scratch.as_mut_ptr();
                                let srow = |r: usize| (*sp.add(r)).as_mut_ptr();
                                let out = [srow(0), srow(1), srow(2), srow(3), srow(4), srow(5)];
                                short[mr - 1](kc, &rows, b, &out, init);
                                for (r, s) in scratch.iter().enumerate().take(mr) {
                                    let dst = cp.add(c_offs[ir + r] + jp * NR);
                                    std::ptr::copy_nonoverlapping(s.as_ptr(), dst, nr);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// The output buffer's base pointer, shared by the tasks of a split product.
#[derive(Clone, Copy)]
struct OutPtr(*mut f32);

// SAFETY: tasks given an `OutPtr` write disjoint columns (see `PackedLinear::run`).
unsafe impl Send for OutPtr {}
// SAFETY: as above.
unsafe impl Sync for OutPtr {}

#[cfg(test)]
mod tests;
