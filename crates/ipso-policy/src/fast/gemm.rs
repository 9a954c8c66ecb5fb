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
    /// Pack `W[p][j] = w(p, j)` for `p < k`, `j < n`, and the bias (length `n`).
    pub(crate) fn new(k: usize, n: usize, w: impl Fn(usize, usize) -> f32, bias: &[f32]) -> Self {
        let np = n.div_ceil(NR);
        let mut panels = vec![Lane([0.0; NR]); np * k];
        for jp in 0..np {
            for p in 0..k {
                let lane = &mut panels[jp * k + p].0;
                for (jj, v) in lane.iter_mut().enumerate() {
                    let j = jp * NR + jj;
                    if j < n {
                        *v = w(p, j);
                    }
                }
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
        self.run_impl(a, a_offs, c, c_offs, split, false)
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
        self.run_impl(a, a_offs, c, c_offs, split, true)
    }

    fn run_impl(
        &self,
        a: &[f32],
        a_offs: &[usize],
        c: &mut [f32],
        c_offs: &[usize],
        split: bool,
        acc: bool,
    ) {
        let m = a_offs.len();
        assert_eq!(m, c_offs.len(), "row tables differ in length");
        assert!(
            a_offs.iter().all(|&o| o + self.k <= a.len()),
            "A row out of bounds"
        );
        assert!(
            c_offs.iter().all(|&o| o + self.n <= c.len()),
            "C row out of bounds"
        );
        if m == 0 || self.n == 0 {
            return;
        }
        if self.k == 0 {
            if acc {
                return;
            }
            for &o in c_offs {
                for j in 0..self.n {
                    c[o + j] = self.bias[j / NR].0[j % NR];
                }
            }
            return;
        }
        let np = self.n.div_ceil(NR);
        let out = OutPtr(c.as_mut_ptr());
        if split && np >= 2 && m * self.k * self.n >= SPLIT_WORK {
            let half = np / 2;
            // SAFETY (both tasks): the row offsets were bounds-checked above; the two tasks write
            // disjoint column ranges (panels [0, half) and [half, np)) of the same rows, and
            // nothing else touches `c` until both return.
            rayon::join(
                || unsafe { self.panels_range(0..half, a, a_offs, out, c_offs, acc) },
                || unsafe { self.panels_range(half..np, a, a_offs, out, c_offs, acc) },
            );
        } else {
            // SAFETY: as above, one task owning all columns.
            unsafe { self.panels_range(0..np, a, a_offs, out, c_offs, acc) };
        }
    }

    /// The product for weight panels `panels` (columns `16·panels`); with `acc`, added to C.
    ///
    /// # Safety
    /// Every `a_offs[i] + K <= a.len()` and `c_offs[i] + N` is within the buffer `out` points
    /// to; output rows do not overlap; no one else accesses these columns meanwhile.
    unsafe fn panels_range(
        &self,
        panels: std::ops::Range<usize>,
        a: &[f32],
        a_offs: &[usize],
        out: OutPtr,
        c_offs: &[usize],
        acc: bool,
    ) {
        let m = a_offs.len();
        let kern = kernel::select();
        let ap = a.as_ptr();
        let cp = out.0;
        let mut scratch = [[0.0f32; NR]; MR];
        for pc in (0..self.k).step_by(KC) {
            let kc = KC.min(self.k - pc);
            for ic in (0..m).step_by(MC) {
                let mc = MC.min(m - ic);
                for jp in panels.clone() {
                    let b = self.panels[jp * self.k + pc].0.as_ptr();
                    let init = if pc == 0 && !acc {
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
                                kern(kc, &rows, b, &out, init);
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
mod tests {
    use super::PackedLinear;

    fn naive(m: usize, k: usize, n: usize, a: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
        let mut c = vec![0.0f32; m * n];
        for i in 0..m {
            for j in 0..n {
                let s: f64 = (0..k)
                    .map(|p| a[i * k + p] as f64 * w[p * n + j] as f64)
                    .sum();
                c[i * n + j] = s as f32 + b[j];
            }
        }
        c
    }

    #[test]
    fn matches_naive_on_ragged_shapes() {
        for &(m, k, n) in &[
            (1, 1, 1),
            (7, 300, 33),
            (13, 257, 16),
            (6, 512, 2),
            (200, 40, 70),
        ] {
            let a: Vec<f32> = (0..m * k)
                .map(|i| ((i * 7 % 13) as f32 - 6.0) / 7.0)
                .collect();
            let w: Vec<f32> = (0..k * n)
                .map(|i| ((i * 5 % 11) as f32 - 5.0) / 9.0)
                .collect();
            let b: Vec<f32> = (0..n).map(|j| j as f32 * 0.1).collect();
            let lin = PackedLinear::new(k, n, |p, j| w[p * n + j], &b);
            let want = naive(m, k, n, &a, &w, &b);
            for split in [false, true] {
                let mut c = vec![f32::NAN; m * n];
                let ao: Vec<usize> = (0..m).map(|i| i * k).collect();
                let co: Vec<usize> = (0..m).map(|i| i * n).collect();
                lin.run(&a, &ao, &mut c, &co, split);
                for (x, y) in c.iter().zip(&want) {
                    assert!(
                        (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                        "{m}x{k}x{n}: {x} vs {y}"
                    );
                }
            }
        }
    }

    /// `cargo test --release -p ipso-policy --lib gemm_rate -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn gemm_rate() {
        let (m, k, n) = (1024, 1280, 256);
        let a = vec![0.5f32; m * k];
        let lin = PackedLinear::new(k, n, |p, j| ((p + j) % 7) as f32, &vec![0.0; n]);
        let ao: Vec<usize> = (0..m).map(|i| i * k).collect();
        let co: Vec<usize> = (0..m).map(|i| i * n).collect();
        let mut c = vec![0.0f32; m * n];
        for _ in 0..3 {
            let t = std::time::Instant::now();
            for _ in 0..20 {
                lin.run(&a, &ao, &mut c, &co, false);
            }
            let s = t.elapsed().as_secs_f64() / 20.0;
            println!(
                "{m}x{k}x{n}: {:.2} ms, {:.1} GFLOP/s",
                s * 1e3,
                2.0 * (m * k * n) as f64 / s / 1e9
            );
        }
    }
}
