//! The 6 x 16 GEMM micro-kernels: an AVX2 + FMA one and a portable fallback, and AVX2 kernels
//! for short tiles of 1 to 4 rows.
//!
//! A kernel computes one tile `C[r][0..16] (+)= sum_p A_r[p] * B[p][0..16]` for six rows `r`,
//! where each row of A is read from its own pointer (rows of the zero-copy im2col view), and B is
//! a pre-packed panel of 16 columns (`B[p][j]` at `b[16 p + j]`).
//!
//! A batch-1 U-Net forward has 4 or 8 positions a layer at its deepest levels, so most of its
//! tiles are short: the 6-row kernel would spend a third of its FMAs on repeated rows there.
//! The short kernels compute each row with the same FMAs in the same order, so their rows are
//! bit-identical to the 6-row kernel's.

/// Rows of one micro-tile (positions).
pub(crate) const MR: usize = 6;
/// Columns of one micro-tile (output channels); one packed weight panel is this wide.
pub(crate) const NR: usize = 16;

/// Where the accumulators of a tile start from.
#[derive(Clone, Copy)]
pub(crate) enum Init {
    /// `C = bias + A B` (the first K chunk); the pointer holds `NR` bias values.
    Bias(*const f32),
    /// `C += A B` (later K chunks).
    Accumulate,
}

/// Signature shared by the kernels; see [`tile`].
type KernelFn = unsafe fn(usize, &[*const f32; MR], *const f32, &[*mut f32; MR], Init);

/// Pick the fastest kernel this CPU runs.
pub(crate) fn select() -> KernelFn {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return avx2::kernel;
        }
    }
    portable
}

/// The kernel for a tile of `rows` rows (1 to 6): an AVX2 short-tile kernel that reads and
/// writes only rows `0..rows` for 1 to 4 rows where the CPU has AVX2 and FMA, else the 6-row
/// kernel of [`select`] (which also writes rows past `rows`: pass scratch rows there).
pub(crate) fn select_rows(rows: usize) -> KernelFn {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            match rows {
                1 => return avx2::short::<1>,
                2 => return avx2::short::<2>,
                3 => return avx2::short::<3>,
                4 => return avx2::short::<4>,
                _ => {}
            }
        }
    }
    select()
}

/// Portable kernel (any CPU); LLVM vectorises the 16-wide inner loops.
///
/// # Safety
/// `a[r]` must be readable for `kc` floats, `b` for `16 kc` floats, `c[r]` readable and writable
/// for 16 floats, and in `Init::Bias(p)` `p` readable for 16 floats.
unsafe fn portable(kc: usize, a: &[*const f32; MR], b: *const f32, c: &[*mut f32; MR], init: Init) {
    let mut acc = [[0.0f32; NR]; MR];
    // SAFETY: the caller guarantees the extents documented above.
    unsafe {
        match init {
            Init::Bias(p) => {
                for row in acc.iter_mut() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = *p.add(j);
                    }
                }
            }
            Init::Accumulate => {
                for (r, row) in acc.iter_mut().enumerate() {
                    for (j, v) in row.iter_mut().enumerate() {
                        *v = *c[r].add(j);
                    }
                }
            }
        }
        for p in 0..kc {
            let bp = std::slice::from_raw_parts(b.add(p * NR), NR);
            for (r, row) in acc.iter_mut().enumerate() {
                let av = *a[r].add(p);
                for (v, &bv) in row.iter_mut().zip(bp) {
                    *v += av * bv;
                }
            }
        }
        for (r, row) in acc.iter().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                *c[r].add(j) = v;
            }
        }
    }
}

/// GFLOP/s of 12 independent chains of 8-wide FMAs (the core's FMA throughput), for reports.
#[cfg(test)]
pub(crate) fn fma_peak_gflops() -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            let n = 4_000_000;
            let best = (0..7)
                .map(|_| {
                    let t = std::time::Instant::now();
                    // SAFETY: AVX2 and FMA were detected above.
                    std::hint::black_box(unsafe { avx2::fma_chains(n) });
                    t.elapsed().as_secs_f64()
                })
                .fold(f64::INFINITY, f64::min);
            return (n * 12 * 16) as f64 / best / 1e9;
        }
    }
    f64::NAN
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Init, MR, NR};
    use std::arch::x86_64::*;

    /// AVX2 + FMA kernel: 12 ymm accumulators, two B loads and six broadcasts per step.
    ///
    /// # Safety
    /// As [`super::portable`], and the CPU must support AVX2 and FMA ([`super::select`] checks).
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn kernel(
        kc: usize,
        a: &[*const f32; MR],
        b: *const f32,
        c: &[*mut f32; MR],
        init: Init,
    ) {
        // SAFETY: extents as documented; unaligned loads/stores throughout.
        unsafe {
            let (mut c00, mut c01, mut c10, mut c11, mut c20, mut c21);
            let (mut c30, mut c31, mut c40, mut c41, mut c50, mut c51);
            match init {
                Init::Bias(p) => {
                    let b0 = _mm256_loadu_ps(p);
                    let b1 = _mm256_loadu_ps(p.add(8));
                    (c00, c01, c10, c11, c20, c21) = (b0, b1, b0, b1, b0, b1);
                    (c30, c31, c40, c41, c50, c51) = (b0, b1, b0, b1, b0, b1);
                }
                Init::Accumulate => {
                    c00 = _mm256_loadu_ps(c[0]);
                    c01 = _mm256_loadu_ps(c[0].add(8));
                    c10 = _mm256_loadu_ps(c[1]);
                    c11 = _mm256_loadu_ps(c[1].add(8));
                    c20 = _mm256_loadu_ps(c[2]);
                    c21 = _mm256_loadu_ps(c[2].add(8));
                    c30 = _mm256_loadu_ps(c[3]);
                    c31 = _mm256_loadu_ps(c[3].add(8));
                    c40 = _mm256_loadu_ps(c[4]);
                    c41 = _mm256_loadu_ps(c[4].add(8));
                    c50 = _mm256_loadu_ps(c[5]);
                    c51 = _mm256_loadu_ps(c[5].add(8));
                }
            }
            let [a0, a1, a2, a3, a4, a5] = *a;
            let mut bp = b;
            for p in 0..kc {
                let b0 = _mm256_loadu_ps(bp);
                let b1 = _mm256_loadu_ps(bp.add(8));
                bp = bp.add(NR);
                let x = _mm256_broadcast_ss(&*a0.add(p));
                c00 = _mm256_fmadd_ps(x, b0, c00);
                c01 = _mm256_fmadd_ps(x, b1, c01);
                let x = _mm256_broadcast_ss(&*a1.add(p));
                c10 = _mm256_fmadd_ps(x, b0, c10);
                c11 = _mm256_fmadd_ps(x, b1, c11);
                let x = _mm256_broadcast_ss(&*a2.add(p));
                c20 = _mm256_fmadd_ps(x, b0, c20);
                c21 = _mm256_fmadd_ps(x, b1, c21);
                let x = _mm256_broadcast_ss(&*a3.add(p));
                c30 = _mm256_fmadd_ps(x, b0, c30);
                c31 = _mm256_fmadd_ps(x, b1, c31);
                let x = _mm256_broadcast_ss(&*a4.add(p));
                c40 = _mm256_fmadd_ps(x, b0, c40);
                c41 = _mm256_fmadd_ps(x, b1, c41);
                let x = _mm256_broadcast_ss(&*a5.add(p));
                c50 = _mm256_fmadd_ps(x, b0, c50);
                c51 = _mm256_fmadd_ps(x, b1, c51);
            }
            _mm256_storeu_ps(c[0], c00);
            _mm256_storeu_ps(c[0].add(8), c01);
            _mm256_storeu_ps(c[1], c10);
            _mm256_storeu_ps(c[1].add(8), c11);
            _mm256_storeu_ps(c[2], c20);
            _mm256_storeu_ps(c[2].add(8), c21);
            _mm256_storeu_ps(c[3], c30);
            _mm256_storeu_ps(c[3].add(8), c31);
            _mm256_storeu_ps(c[4], c40);
            _mm256_storeu_ps(c[4].add(8), c41);
            _mm256_storeu_ps(c[5], c50);
            _mm256_storeu_ps(c[5].add(8), c51);
        }
    }

    /// AVX2 + FMA kernel for a tile of `R` rows (`R` ≤ 4): rows `0..R` of `a` and `c` only,
    /// each row's FMAs as in [`kernel`] (the same results, bit for bit).
    ///
    /// # Safety
    /// As [`kernel`], for the first `R` rows.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn short<const R: usize>(
        kc: usize,
        a: &[*const f32; MR],
        b: *const f32,
        c: &[*mut f32; MR],
        init: Init,
    ) {
        // SAFETY: extents as documented; unaligned loads/stores throughout.
        unsafe {
            let mut lo = [_mm256_setzero_ps(); R];
            let mut hi = [_mm256_setzero_ps(); R];
            match init {
                Init::Bias(p) => {
                    let (b0, b1) = (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8)));
                    lo = [b0; R];
                    hi = [b1; R];
                }
                Init::Accumulate => {
                    for r in 0..R {
                        lo[r] = _mm256_loadu_ps(c[r]);
                        hi[r] = _mm256_loadu_ps(c[r].add(8));
                    }
                }
            }
            let mut bp = b;
            for p in 0..kc {
                let b0 = _mm256_loadu_ps(bp);
                let b1 = _mm256_loadu_ps(bp.add(8));
                bp = bp.add(NR);
                for r in 0..R {
                    let x = _mm256_broadcast_ss(&*a[r].add(p));
                    lo[r] = _mm256_fmadd_ps(x, b0, lo[r]);
                    hi[r] = _mm256_fmadd_ps(x, b1, hi[r]);
                }
            }
            for r in 0..R {
                _mm256_storeu_ps(c[r], lo[r]);
                _mm256_storeu_ps(c[r].add(8), hi[r]);
            }
        }
    }

    /// `n` rounds of 12 independent FMAs (see [`super::fma_peak_gflops`]).
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA.
    #[cfg(test)]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn fma_chains(n: usize) -> f32 {
        let mut acc = [_mm256_setzero_ps(); 12];
        let x = _mm256_set1_ps(std::hint::black_box(0.999_999));
        let y = _mm256_set1_ps(std::hint::black_box(1e-6));
        for _ in 0..std::hint::black_box(n) {
            for v in acc.iter_mut() {
                *v = _mm256_fmadd_ps(x, *v, y);
            }
        }
        let mut s = _mm256_setzero_ps();
        for v in acc {
            s = _mm256_add_ps(s, v);
        }
        _mm256_cvtss_f32(s)
    }
}
