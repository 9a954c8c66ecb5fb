//! The GEMM micro-kernels: one AVX2 + FMA kernel for tiles of 1 to 6 rows × 16 columns
//! (`avx2::tile::<R>`) and a portable 6-row fallback.
//!
//! A kernel computes one tile `C[r][0..16] (+)= sum_p A_r[p] * B[p][0..16]` for six rows `r`,
//! where each row of A is read from its own pointer (rows of the zero-copy im2col view), and B is
//! a pre-packed panel of 16 columns (`B[p][j]` at `b[16 p + j]`).
//!
//! A batch-1 U-Net forward has 4 or 8 positions a layer at its deepest levels, so most of its
//! tiles are short: the 6-row kernel would spend a third of its FMAs on repeated rows there.
//! A short tile runs the same kernel at its own row count: each row gets the same FMAs in the
//! same order, so its rows are bit-identical to a 6-row tile's.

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
            return avx2::tile::<MR>;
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
                1 => return avx2::tile::<1>,
                2 => return avx2::tile::<2>,
                3 => return avx2::tile::<3>,
                4 => return avx2::tile::<4>,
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

    /// AVX2 + FMA kernel for a tile of `R` rows (`R` ≤ 6): rows `0..R` of `a` and `c` only,
    /// two B loads and `R` broadcasts per step into `2 R` ymm accumulators; a row's FMAs do
    /// not depend on `R`, so a short tile's rows equal a full tile's bit for bit.
    ///
    /// # Safety
    /// As [`super::portable`], for the first `R` rows, and the CPU must support AVX2 and FMA
    /// ([`super::select`] checks).
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn tile<const R: usize>(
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
