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
        let c = self.channels();
        let (a, b) = self.fold(st);
        for &o in rows {
            let res = post.residual.map(|r| &r[o..o + row_len]);
            let row = &mut x[o..o + row_len];
            for (j, px) in row.chunks_exact_mut(c).enumerate() {
                for (ch, v) in px.iter_mut().enumerate() {
                    let mut z = a[ch] * *v + b[ch];
                    if let Some(r) = res {
                        z += r[j * c + ch];
                    }
                    *v = if post.relu { z.max(0.0) } else { z };
                }
            }
        }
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
        let dz = |o: usize| -> f32 { if relu && y[o] <= 0.0 { 0.0 } else { dy[o] } };
        // Pass 1: per-channel Σ dz and Σ dz·x̂.
        let (mut s1, mut s2) = (vec![0.0f64; c], vec![0.0f64; c]);
        let (mut r1, mut r2) = (vec![0.0f32; c], vec![0.0f32; c]);
        for &o in rows {
            r1.fill(0.0);
            r2.fill(0.0);
            for j in 0..row_len / c {
                for ch in 0..c {
                    let i = o + j * c + ch;
                    let d = dz(i);
                    r1[ch] += d;
                    r2[ch] += d * (x[i] - mc[ch]) * rc[ch];
                }
            }
            s1.iter_mut().zip(&r1).for_each(|(a, &v)| *a += v as f64);
            s2.iter_mut().zip(&r2).for_each(|(a, &v)| *a += v as f64);
        }
        let count = ((row_len / c) * rows.len() * cg) as f64;
        let (mut ga, mut gb) = (vec![0.0f32; g], vec![0.0f32; g]);
        for ch in 0..c {
            dgamma[ch] += s2[ch] as f32;
            dbeta[ch] += s1[ch] as f32;
        }
        for gi in 0..g {
            let chans = gi * cg..(gi + 1) * cg;
            let a: f64 = chans.clone().map(|ch| self.gamma[ch] as f64 * s1[ch]).sum();
            let b: f64 = chans.map(|ch| self.gamma[ch] as f64 * s2[ch]).sum();
            ga[gi] = (a / count) as f32;
            gb[gi] = (b / count) as f32;
        }
        // Pass 2: ∂x = rstd · (γ dz − mean(γ dz) − x̂ · mean(γ dz x̂)).
        for &o in rows {
            for j in 0..row_len / c {
                for ch in 0..c {
                    let i = o + j * c + ch;
                    let d = dz(i);
                    let xh = (x[i] - mc[ch]) * rc[ch];
                    let gi = ch / cg;
                    dx[i] = rc[ch] * (self.gamma[ch] * d - ga[gi] - xh * gb[gi]);
                    if let Some(r) = dres.as_deref_mut() {
                        r[i] = d;
                    }
                }
            }
        }
    }
}
