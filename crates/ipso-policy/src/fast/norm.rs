//! The fused pass after each convolution: GroupNorm → affine → Mish, then optionally FiLM
//! (`scale · y + shift`) or a residual add, in one sweep over a sample's (T, C) rows.

use super::act::{avx2, mish};

/// GroupNorm epsilon (PyTorch's default).
pub(crate) const EPS: f64 = 1e-5;

/// What follows the Mish of a [`GroupNormMish`] pass.
#[derive(Clone, Copy)]
pub(crate) enum After<'a> {
    /// Nothing: `y = mish(gn(x))`.
    Nothing,
    /// FiLM: `y = scale ⊙ mish(gn(x)) + shift`, with per-channel `scale`, `shift` (length C).
    Film { scale: &'a [f32], shift: &'a [f32] },
    /// Residual: `y = mish(gn(x)) + r`, `r` shaped like `x` (T rows of C).
    Residual(&'a [f32]),
}

/// GroupNorm(groups, C) with affine parameters, followed by Mish.
pub(crate) struct GroupNormMish {
    pub(crate) groups: usize,
    pub(crate) gamma: Vec<f32>,
    pub(crate) beta: Vec<f32>,
}

impl GroupNormMish {
    /// `gamma`, `beta` of length C, C divisible by `groups` (checked by the loader).
    pub(crate) fn new(groups: usize, gamma: Vec<f32>, beta: Vec<f32>) -> Self {
        Self {
            groups,
            gamma,
            beta,
        }
    }

    /// Normalise one sample in place: `x` holds T rows of C channels (channels-last).
    /// `coef` is scratch of at least 2·C floats.
    pub(crate) fn apply(&self, x: &mut [f32], after: After<'_>, coef: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if avx2() {
            // SAFETY: AVX2 and FMA are present (checked just above).
            unsafe { self.apply_avx2(x, after, coef) };
            return;
        }
        self.apply_impl(x, after, coef)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn apply_avx2(&self, x: &mut [f32], after: After<'_>, coef: &mut [f32]) {
        self.apply_impl(x, after, coef)
    }

    #[inline(always)]
    fn apply_impl(&self, x: &mut [f32], after: After<'_>, coef: &mut [f32]) {
        let c = self.gamma.len();
        let t = x.len() / c;
        let cg = c / self.groups;
        let (sum, sq) = coef[..2 * c].split_at_mut(c);
        // Pass 1: per-channel sums → group means.
        sum.fill(0.0);
        for row in x.chunks_exact(c) {
            for (s, &v) in sum.iter_mut().zip(row) {
                *s += v;
            }
        }
        let count = (t * cg) as f64;
        let mut mean = [0.0f32; 64];
        let mut big_mean = Vec::new();
        let means: &mut [f32] = if self.groups <= 64 {
            &mut mean[..self.groups]
        } else {
            big_mean.resize(self.groups, 0.0);
            &mut big_mean
        };
        for (g, m) in means.iter_mut().enumerate() {
            let s: f64 = sum[g * cg..(g + 1) * cg].iter().map(|&v| v as f64).sum();
            *m = (s / count) as f32;
        }
        // Pass 2: per-channel squared deviations → group variances.
        for (s, &m) in sum.chunks_exact_mut(cg).zip(means.iter()) {
            s.fill(m);
        }
        sq.fill(0.0);
        for row in x.chunks_exact(c) {
            for ((q, &v), &m) in sq.iter_mut().zip(row).zip(sum.iter()) {
                let d = v - m;
                *q += d * d;
            }
        }
        // Fold normalisation and affine into y = a x + b per channel (a in `sq`, b in `sum`).
        for g in 0..self.groups {
            let var: f64 = sq[g * cg..(g + 1) * cg]
                .iter()
                .map(|&v| v as f64)
                .sum::<f64>()
                / count;
            let rstd = (1.0 / (var + EPS).sqrt()) as f32;
            let m = means[g];
            for ch in g * cg..(g + 1) * cg {
                let a = self.gamma[ch] * rstd;
                sq[ch] = a;
                sum[ch] = self.beta[ch] - m * a;
            }
        }
        let (a, b) = (&*sq, &*sum);
        match after {
            After::Nothing => {
                for row in x.chunks_exact_mut(c) {
                    for ((v, &a), &b) in row.iter_mut().zip(a).zip(b) {
                        *v = mish(a * *v + b);
                    }
                }
            }
            After::Film { scale, shift } => {
                for row in x.chunks_exact_mut(c) {
                    let it = row.iter_mut().zip(a).zip(b).zip(scale).zip(shift);
                    for ((((v, &a), &b), &s), &f) in it {
                        *v = s * mish(a * *v + b) + f;
                    }
                }
            }
            After::Residual(r) => {
                for (row, rr) in x.chunks_exact_mut(c).zip(r.chunks_exact(c)) {
                    for (((v, &a), &b), &r) in row.iter_mut().zip(a).zip(b).zip(rr) {
                        *v = mish(a * *v + b) + r;
                    }
                }
            }
        }
    }
}
