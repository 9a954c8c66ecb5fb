//! Element-wise maths: a vectorisable `exp`, Mish, and CPU-feature dispatch for the passes that
//! use them.
//!
//! The functions here are `#[inline(always)]` and branch-free so that LLVM vectorises the loops
//! that call them; [`avx2`] tells whether those loops may be compiled for AVX2 + FMA.

/// Whether this CPU has AVX2 and FMA (checked once, then cached by std).
#[inline]
pub(crate) fn avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// 1.5 · 2^23: adding it rounds an f32 of magnitude < 2^22 to an integer held in the low bits.
const MAGIC: f32 = 12_582_912.0;

/// `e^x` to about 2 ulp on [-87, 88] (inputs are clamped to that range).
#[inline(always)]
pub(crate) fn exp(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    let x = x.clamp(-87.0, 88.0);
    let t = x * LOG2E + MAGIC;
    let n = t - MAGIC;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    // Taylor series of e^r for |r| <= ln2/2, Horner form.
    let p = 1.0 / 5040.0;
    let p = p * r + 1.0 / 720.0;
    let p = p * r + 1.0 / 120.0;
    let p = p * r + 1.0 / 24.0;
    let p = p * r + 1.0 / 6.0;
    let p = p * r + 0.5;
    let p = p * r + 1.0;
    let p = p * r + 1.0;
    let ni = t.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    let scale = f32::from_bits((ni.wrapping_add(127) << 23) as u32);
    p * scale
}

/// Mish(x) = x · tanh(softplus(x)) = x · n / (n + 2) with n = e^x (e^x + 2).
#[inline(always)]
pub(crate) fn mish(x: f32) -> f32 {
    // Past 20, tanh(softplus(x)) is 1 in f32; the clamp also keeps n finite.
    let e = exp(x.min(20.0));
    let n = e * (e + 2.0);
    x * (n / (n + 2.0))
}

/// `(mish(x), mish'(x))`, with mish'(x) = tanh(sp) + x · sech²(sp) · σ(x), sp = softplus(x).
#[inline(always)]
pub(crate) fn mish_grad(x: f32) -> (f32, f32) {
    let e = exp(x.min(20.0));
    let n = e * (e + 2.0);
    let th = n / (n + 2.0);
    let sig = e / (1.0 + e);
    (x * th, th + x * (1.0 - th * th) * sig)
}

#[inline(always)]
fn mish_slice_impl(v: &mut [f32]) {
    for x in v.iter_mut() {
        *x = mish(*x);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn mish_slice_avx2(v: &mut [f32]) {
    mish_slice_impl(v)
}

/// Apply Mish to every element in place.
pub(crate) fn mish_slice(v: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: AVX2 and FMA are present (checked just above).
        unsafe { mish_slice_avx2(v) };
        return;
    }
    mish_slice_impl(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_matches_std() {
        let mut worst = 0.0f64;
        let mut x = -87.0f32;
        while x < 88.0 {
            let want = (x as f64).exp();
            let rel = ((exp(x) as f64 - want) / want).abs();
            worst = worst.max(rel);
            x += 0.0137;
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
    }

    #[test]
    fn mish_matches_definition() {
        for i in -4000..4000 {
            let x = i as f64 * 0.01;
            let want = x * (x.exp().ln_1p()).tanh();
            let got = mish(x as f32) as f64;
            assert!(
                (got - want).abs() <= 1e-6 * (1.0 + want.abs()),
                "x {x}: {got} vs {want}"
            );
        }
        assert_eq!(mish(100.0), 100.0);
        for i in -3000..3000 {
            let x = i as f64 * 0.01;
            let f = |x: f64| x * (x.exp().ln_1p()).tanh();
            let want = (f(x + 1e-4) - f(x - 1e-4)) / 2e-4;
            let (m, d) = mish_grad(x as f32);
            assert!((m - mish(x as f32)).abs() <= 1e-6 * (1.0 + m.abs()));
            assert!((d as f64 - want).abs() <= 1e-5, "x {x}: {d} vs {want}");
        }
        assert!(mish(-100.0).abs() < 1e-30);
    }
}
