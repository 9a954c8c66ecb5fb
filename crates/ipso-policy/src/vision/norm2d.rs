//! GroupNorm over 2-D maps, fused with the residual add and ReLU that follow it in ResNet:
//! `y = act(gn(x) + r)`, over the interior of one padded channels-last map at a time, and its
//! backward pass.
//!
//! Statistics of one map are `groups` means followed by `groups` values of 1/√(var + ε),
//! from f64 sums of f32 per-channel sums, two passes (mean, then squared deviations).

/// GroupNorm epsilon (PyTorch's default).
const EPS: f64 = 1e-5;

/// GroupNorm(groups, C) with affine parameters.
pub(crate) struct GroupNorm2d {
    /// Channel groups.
    pub(crate) groups: usize,
    /// Per-channel scale.
    pub(crate) gamma: Vec<f32>,
    /// Per-channel shift.
    pub(crate) beta: Vec<f32>,
}

/// What follows the normalisation.
#[derive(Clone, Copy)]
pub(crate) struct Post<'a> {
    /// Residual added before the activation, laid out like the normalised map.
    pub(crate) residual: Option<&'a [f32]>,
    /// Whether a ReLU follows.
    pub(crate) relu: bool,
}

impl GroupNorm2d {
    /// Floats of statistics per map.
    pub(crate) fn stats_len(&self) -> usize {
        2 * self.groups
    }

    /// Channels.
    pub(crate) fn channels(&self) -> usize {
        self.gamma.len()
    }

    /// Statistics of one map whose interior rows (each `row_len` = W · C floats) start at
    /// `rows`, into `st`.
    pub(crate) fn stats(&self, x: &[f32], rows: &[usize], row_len: usize, st: &mut [f32]) {
        let c = self.channels();
        let cg = c / self.groups;
        let count = ((row_len / c) * rows.len() * cg) as f64;
        let mut sum = vec![0.0f32; c];
        let mut acc = vec![0.0f64; c];
        for &o in rows {
            sum.fill(0.0);
            for px in x[o..o + row_len].chunks_exact(c) {
                sum.iter_mut().zip(px).for_each(|(s, &v)| *s += v);
            }
            acc.iter_mut().zip(&sum).for_each(|(a, &s)| *a += s as f64);
        }
        let (mean, rstd) = st[..2 * self.groups].split_at_mut(self.groups);
        let mut mc = vec![0.0f32; c];
        for (g, m) in mean.iter_mut().enumerate() {
            let s: f64 = acc[g * cg..(g + 1) * cg].iter().sum();
            *m = (s / count) as f32;
            mc[g * cg..(g + 1) * cg].fill(*m);
        }
        acc.fill(0.0);
        for &o in rows {
            sum.fill(0.0);
            for px in x[o..o + row_len].chunks_exact(c) {
                for ((q, &v), &m) in sum.iter_mut().zip(px).zip(&mc) {
                    let d = v - m;
                    *q += d * d;
                }
            }
            acc.iter_mut().zip(&sum).for_each(|(a, &s)| *a += s as f64);
        }
        for (g, r) in rstd.iter_mut().enumerate() {
            let q: f64 = acc[g * cg..(g + 1) * cg].iter().sum();
            *r = (1.0 / (q / count + EPS).sqrt()) as f32;
        }
    }

    /// Per-channel `(a, b)` with `gn(x) = a x + b` for statistics `st`.
    fn fold(&self, st: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let cg = self.channels() / self.groups;
        let a: Vec<f32> = (0..self.channels())
            .map(|ch| self.gamma[ch] * st[self.groups + ch / cg])
            .collect();
        let b = (0..self.channels())
            .map(|ch| self.beta[ch] - st[ch / cg] * a[ch])
            .collect();
        (a, b)
    }

    /// `x ← post(gn(x))` in place on one map (rows as in [`GroupNorm2d::stats`]).
    pub(crate) fn apply(&self, x: &mut [f32], rows: &[usize], row_len: usize, post: Post<'_>) {
        let mut st = vec![0.0; self.stats_len()];
        self.stats(x, rows, row_len, &mut st);
        self.apply_with(x, rows, row_len, &st, post);
    }

    /// As [`GroupNorm2d::apply`] with the statistics `st` given.
    pub(crate) fn apply_with(
        &self,
        x: &mut [f32],
        rows: &[usize],
        row_len: usize,
        st: &[f32],
        post: Post<'_>,
    ) {
        let (a, b) = self.fold(st);
        let c = self.channels();
        avx2_or_not(|| {
            for &o in rows {
                let row = &mut x[o..o + row_len];
                match post.residual {
                    Some(r) => {
                        let r = &r[o..o + row_len];
                        for (px, rp) in row.chunks_exact_mut(c).zip(r.chunks_exact(c)) {
                            for (((v, &a), &b), &r) in px.iter_mut().zip(&a).zip(&b).zip(rp) {
                                let z = a * *v + b + r;
                                *v = if post.relu { z.max(0.0) } else { z };
                            }
                        }
                    }
                    None => {
                        for px in row.chunks_exact_mut(c) {
                            for ((v, &a), &b) in px.iter_mut().zip(&a).zip(&b) {
                                let z = a * *v + b;
                                *v = if post.relu { z.max(0.0) } else { z };
                            }
                        }
                    }
                }
            }
        })
    }

    /// Backward of `y = post(gn(x))` for one map: `x` the input, `y` the output (for the ReLU
    /// mask), `dy` ∂L/∂y, all read at the same row offsets `rows`. Adds ∂γ, ∂β into `dgamma`,
    /// `dbeta`; writes ∂L/∂x at `rows` of `dx`; when `dres` is given, writes ∂L/∂(residual)
    /// there at `rows` (the same layout).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn backward(
        &self,
        io: (&[f32], &[f32], &[f32]),
        rows: &[usize],
        row_len: usize,
        st: &[f32],
        relu: bool,
        (dgamma, dbeta): (&mut [f32], &mut [f32]),
        dx: &mut [f32],
        mut dres: Option<&mut [f32]>,
    ) {
        let (x, y, dy) = io;
        let c = self.channels();
        let g = self.groups;
        let cg = c / g;
        let (mean, rstd) = st.split_at(g);
        let mc: Vec<f32> = (0..c).map(|ch| mean[ch / cg]).collect();
        let rc: Vec<f32> = (0..c).map(|ch| rstd[ch / cg]).collect();
        // dz = ∂L/∂(gn(x) + r), the ReLU's mask applied, one row at a time.
        let mut dz = vec![0.0f32; row_len];
        let fill = |dz: &mut [f32], o: usize| {
            let (d, yy) = (&dy[o..o + row_len], &y[o..o + row_len]);
            for ((z, &d), &yv) in dz.iter_mut().zip(d).zip(yy) {
                *z = if relu && yv <= 0.0 { 0.0 } else { d };
            }
        };
        // Pass 1: per-channel Σ dz and Σ dz·x̂.
        let (mut s1, mut s2) = (vec![0.0f64; c], vec![0.0f64; c]);
        let (mut r1, mut r2) = (vec![0.0f32; c], vec![0.0f32; c]);
        avx2_or_not(|| {
            for &o in rows {
                fill(&mut dz, o);
                r1.fill(0.0);
                r2.fill(0.0);
                let xr = &x[o..o + row_len];
                for (dp, xp) in dz.chunks_exact(c).zip(xr.chunks_exact(c)) {
                    let it = r1.iter_mut().zip(r2.iter_mut()).zip(dp).zip(xp);
                    for ((((a1, a2), &d), &xv), (&m, &r)) in it.zip(mc.iter().zip(&rc)) {
                        *a1 += d;
                        *a2 += d * (xv - m) * r;
                    }
                }
                s1.iter_mut().zip(&r1).for_each(|(a, &v)| *a += v as f64);
                s2.iter_mut().zip(&r2).for_each(|(a, &v)| *a += v as f64);
            }
        });
        let count = ((row_len / c) * rows.len() * cg) as f64;
        for ch in 0..c {
            dgamma[ch] += s2[ch] as f32;
            dbeta[ch] += s1[ch] as f32;
        }
        // ∂x = rstd · (γ dz − mean(γ dz) − x̂ · mean(γ dz x̂)) = p dz + q x + s per channel.
        let (mut p, mut q, mut sh) = (vec![0.0f32; c], vec![0.0f32; c], vec![0.0f32; c]);
        for gi in 0..g {
            let chans = gi * cg..(gi + 1) * cg;
            let a: f64 = chans.clone().map(|ch| self.gamma[ch] as f64 * s1[ch]).sum();
            let b: f64 = chans.clone().map(|ch| self.gamma[ch] as f64 * s2[ch]).sum();
            let (ga, gb) = (a / count, b / count);
            let r = rstd[gi] as f64;
            for ch in chans {
                p[ch] = (r * self.gamma[ch] as f64) as f32;
                q[ch] = (-r * r * gb) as f32;
                sh[ch] = (-r * ga + r * r * gb * mean[gi] as f64) as f32;
            }
        }
        // Pass 2.
        avx2_or_not(|| {
            for &o in rows {
                fill(&mut dz, o);
                let (xr, dxr) = (&x[o..o + row_len], &mut dx[o..o + row_len]);
                for ((dp, xp), dxp) in dz
                    .chunks_exact(c)
                    .zip(xr.chunks_exact(c))
                    .zip(dxr.chunks_exact_mut(c))
                {
                    let it = dxp.iter_mut().zip(dp).zip(xp).zip(&p);
                    for ((((v, &d), &xv), &p), (&q, &s)) in it.zip(q.iter().zip(&sh)) {
                        *v = p * d + q * xv + s;
                    }
                }
                if let Some(r) = dres.as_deref_mut() {
                    r[o..o + row_len].copy_from_slice(&dz);
                }
            }
        });
    }
}

/// Run `f`, compiled for AVX2 + FMA when the CPU has them (the loops above vectorise 8-wide).
#[inline(always)]
fn avx2_or_not<R>(f: impl FnOnce() -> R) -> R {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        /// `f` inlined into a function compiled with AVX2 + FMA.
        #[target_feature(enable = "avx2,fma")]
        fn run<R>(f: impl FnOnce() -> R) -> R {
            f()
        }
        // SAFETY: the CPU supports AVX2 and FMA (checked just above).
        return unsafe { run(f) };
    }
    f()
}
