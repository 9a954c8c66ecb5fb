//! GroupNorm → Mish (→ FiLM or + residual) for training: a forward pass that keeps each
//! sample's group statistics, and the backward pass through normalisation, affine, Mish and FiLM.
//!
//! Statistics of one sample are stored as `groups` means followed by `groups` values of
//! 1/√(var + ε), computed as the inference pass does (f64 group sums, two passes).

use super::act::{avx2, mish_grad};
use super::norm::{After, EPS, GroupNormMish};

/// Floats of statistics per sample.
pub(crate) fn stats_len(gn: &GroupNormMish) -> usize {
    2 * gn.groups
}

/// Group means and reciprocal standard deviations of one sample `x` (T rows of C) into `st`.
pub(crate) fn stats(gn: &GroupNormMish, x: &[f32], st: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: AVX2 and FMA are present (checked just above).
        unsafe { stats_avx2(gn, x, st) };
        return;
    }
    stats_impl(gn, x, st)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn stats_avx2(gn: &GroupNormMish, x: &[f32], st: &mut [f32]) {
    stats_impl(gn, x, st)
}

#[inline(always)]
fn stats_impl(gn: &GroupNormMish, x: &[f32], st: &mut [f32]) {
    let c = gn.gamma.len();
    let g = gn.groups;
    let cg = c / g;
    let count = (x.len() / c * cg) as f64;
    let (mean, rstd) = st[..2 * g].split_at_mut(g);
    // Per-channel f32 sums (vectorised over channels), then f64 per group.
    let mut sum = vec![0.0f32; c];
    for row in x.chunks_exact(c) {
        for (s, &v) in sum.iter_mut().zip(row) {
            *s += v;
        }
    }
    let mut mc = vec![0.0f32; c];
    for (gi, m) in mean.iter_mut().enumerate() {
        let s: f64 = sum[gi * cg..(gi + 1) * cg].iter().map(|&v| v as f64).sum();
        *m = (s / count) as f32;
        mc[gi * cg..(gi + 1) * cg].fill(*m);
    }
    sum.fill(0.0);
    for row in x.chunks_exact(c) {
        for ((q, &v), &m) in sum.iter_mut().zip(row).zip(&mc) {
            let d = v - m;
            *q += d * d;
        }
    }
    for (gi, r) in rstd.iter_mut().enumerate() {
        let q: f64 = sum[gi * cg..(gi + 1) * cg].iter().map(|&v| v as f64).sum();
        *r = (1.0 / (q / count + EPS).sqrt()) as f32;
    }
}

/// Per-channel `(a, b)` with `gn(x) = a x + b` for statistics `st`, into `coef` (2C).
fn fold(gn: &GroupNormMish, st: &[f32], coef: &mut [f32]) {
    let c = gn.gamma.len();
    let cg = c / gn.groups;
    let (a, b) = coef[..2 * c].split_at_mut(c);
    for ch in 0..c {
        let (m, r) = (st[ch / cg], st[gn.groups + ch / cg]);
        a[ch] = gn.gamma[ch] * r;
        b[ch] = gn.beta[ch] - m * a[ch];
    }
}

/// `y = mish(gn(x))` followed by `after`, for one sample, `x` and `y` of T rows of C.
pub(crate) fn forward(
    gn: &GroupNormMish,
    x: &[f32],
    st: &[f32],
    after: After<'_>,
    y: &mut [f32],
    coef: &mut Vec<f32>,
) {
    let c = gn.gamma.len();
    coef.resize(2 * c, 0.0);
    fold(gn, st, coef);
    let (a, b) = coef.split_at(c);
    let mish = super::act::mish;
    match after {
        After::Nothing => {
            for (yr, xr) in y.chunks_exact_mut(c).zip(x.chunks_exact(c)) {
                for (((y, &x), &a), &b) in yr.iter_mut().zip(xr).zip(a).zip(b) {
                    *y = mish(a * x + b);
                }
            }
        }
        After::Film { scale, shift } => {
            for (yr, xr) in y.chunks_exact_mut(c).zip(x.chunks_exact(c)) {
                let it = yr.iter_mut().zip(xr).zip(a).zip(b).zip(scale).zip(shift);
                for (((((y, &x), &a), &b), &s), &f) in it {
                    *y = s * mish(a * x + b) + f;
                }
            }
        }
        After::Residual(r) => {
            let rows = y.chunks_exact_mut(c).zip(x.chunks_exact(c));
            for ((yr, xr), rr) in rows.zip(r.chunks_exact(c)) {
                for ((((y, &x), &a), &b), &r) in yr.iter_mut().zip(xr).zip(a).zip(b).zip(rr) {
                    *y = mish(a * x + b) + r;
                }
            }
        }
    }
}

/// Where the parameter gradients of one [`backward`] call go.
pub(crate) struct NormGrads<'a> {
    /// ∂L/∂γ (C), accumulated.
    pub(crate) gamma: &'a mut [f32],
    /// ∂L/∂β (C), accumulated.
    pub(crate) beta: &'a mut [f32],
    /// With FiLM: this sample's FiLM scale (C), and ∂L/∂(scale, shift) (2C), accumulated.
    pub(crate) film: Option<(&'a [f32], &'a mut [f32])>,
}

/// Backward of [`forward`] for one sample: given `dy` = ∂L/∂y, write ∂L/∂x into `dx` and add the
/// parameter gradients to `g`. (The residual branch's gradient is `dy` itself, handled by the
/// caller.) `scratch` is resized as needed.
pub(crate) fn backward(
    gn: &GroupNormMish,
    x: &[f32],
    st: &[f32],
    dy: &[f32],
    dx: &mut [f32],
    g: NormGrads<'_>,
    scratch: &mut Vec<f32>,
) {
    #[cfg(target_arch = "x86_64")]
    if avx2() {
        // SAFETY: AVX2 and FMA are present (checked just above).
        unsafe { backward_avx2(gn, x, st, dy, dx, g, scratch) };
        return;
    }
    backward_impl(gn, x, st, dy, dx, g, scratch)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn backward_avx2(
    gn: &GroupNormMish,
    x: &[f32],
    st: &[f32],
    dy: &[f32],
    dx: &mut [f32],
    g: NormGrads<'_>,
    scratch: &mut Vec<f32>,
) {
    backward_impl(gn, x, st, dy, dx, g, scratch)
}

#[inline(always)]
fn backward_impl(
    gn: &GroupNormMish,
    x: &[f32],
    st: &[f32],
    dy: &[f32],
    dx: &mut [f32],
    g: NormGrads<'_>,
    scratch: &mut Vec<f32>,
) {
    let c = gn.gamma.len();
    let groups = gn.groups;
    let cg = c / groups;
    let t = x.len() / c;
    // Per channel: mean, rstd, Σ dx̂, Σ dx̂·x̂.
    scratch.clear();
    scratch.resize(4 * c, 0.0);
    let (mean, rest) = scratch.split_at_mut(c);
    let (rstd, rest) = rest.split_at_mut(c);
    let (s1, s2) = rest.split_at_mut(c);
    for ch in 0..c {
        mean[ch] = st[ch / cg];
        rstd[ch] = st[groups + ch / cg];
    }
    let gamma = &gn.gamma[..c];
    let beta = &gn.beta[..c];
    let rows = x.chunks_exact(c).zip(dy.chunks_exact(c));
    match g.film {
        Some((scale, df)) => {
            let (dscale, dshift) = df[..2 * c].split_at_mut(c);
            for ((xr, dyr), dxr) in rows.zip(dx.chunks_exact_mut(c)) {
                let it = xr
                    .iter()
                    .zip(dyr)
                    .zip(dxr.iter_mut())
                    .zip(mean.iter().zip(&*rstd));
                let it = it.zip(gamma.iter().zip(beta)).zip(scale);
                let it = it.zip(dscale.iter_mut().zip(dshift.iter_mut()));
                let it = it.zip(g.gamma.iter_mut().zip(g.beta.iter_mut()));
                let it = it.zip(s1.iter_mut().zip(s2.iter_mut()));
                for (
                    (((((((&x, &d), dx), (&m, &r)), (&ga, &be)), &sc), (ds, dsh)), (dg, db)),
                    (a1, a2),
                ) in it
                {
                    let xh = (x - m) * r;
                    let (mi, dm) = mish_grad(ga * xh + be);
                    *ds += d * mi;
                    *dsh += d;
                    let du = d * sc * dm;
                    *dg += du * xh;
                    *db += du;
                    let dxh = du * ga;
                    *a1 += dxh;
                    *a2 += dxh * xh;
                    *dx = dxh;
                }
            }
        }
        None => {
            for ((xr, dyr), dxr) in rows.zip(dx.chunks_exact_mut(c)) {
                let it = xr
                    .iter()
                    .zip(dyr)
                    .zip(dxr.iter_mut())
                    .zip(mean.iter().zip(&*rstd));
                let it = it.zip(gamma.iter().zip(beta));
                let it = it.zip(g.gamma.iter_mut().zip(g.beta.iter_mut()));
                let it = it.zip(s1.iter_mut().zip(s2.iter_mut()));
                for ((((((&x, &d), dx), (&m, &r)), (&ga, &be)), (dg, db)), (a1, a2)) in it {
                    let xh = (x - m) * r;
                    let du = d * mish_grad(ga * xh + be).1;
                    *dg += du * xh;
                    *db += du;
                    let dxh = du * ga;
                    *a1 += dxh;
                    *a2 += dxh * xh;
                    *dx = dxh;
                }
            }
        }
    }
    // Group sums, divided by the group's element count.
    let n = (t * cg) as f32;
    for gi in 0..groups {
        let r = gi * cg..(gi + 1) * cg;
        let a: f32 = s1[r.clone()].iter().sum::<f32>() / n;
        let b: f32 = s2[r.clone()].iter().sum::<f32>() / n;
        s1[r.clone()].fill(a);
        s2[r].fill(b);
    }
    for (xr, dxr) in x.chunks_exact(c).zip(dx.chunks_exact_mut(c)) {
        let it = xr.iter().zip(dxr.iter_mut()).zip(mean.iter().zip(&*rstd));
        for (((&x, dx), (&m, &r)), (&a, &b)) in it.zip(s1.iter().zip(&*s2)) {
            let xh = (x - m) * r;
            *dx = r * (*dx - a - xh * b);
        }
    }
}
