//! The dense f32 kernels of the MLP: blocked row-times-matrix products and weight-gradient
//! outer products (four rows per pass over the matrix, additions in plain-loop order so every
//! result is bit-identical to the naive loop), and the sigmoid.

/// Logistic sigmoid.
#[inline(always)]
pub(super) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `out[r, :] += Σ_k a[r, k] m[k, :]` for rows of `a` (width `k`) and `m` (k × n), four
/// rows at a time so each row of `m` is read once per four rows (the per-element order of
/// the additions is still k = 0, 1, …, as in the plain loop).
#[inline(always)]
pub(super) fn mat_acc(a: &[f32], k: usize, m: &[f32], n: usize, out: &mut [f32]) {
    let rows = a.len() / k;
    let full = rows / 4 * 4;
    for (ab, ob) in a[..full * k]
        .chunks_exact(4 * k)
        .zip(out.chunks_exact_mut(4 * n))
    {
        let (o0, rest) = ob.split_at_mut(n);
        let (o1, rest) = rest.split_at_mut(n);
        let (o2, o3) = rest.split_at_mut(n);
        for (kk, w) in m.chunks_exact(n).enumerate() {
            let (c0, c1, c2, c3) = (ab[kk], ab[k + kk], ab[2 * k + kk], ab[3 * k + kk]);
            for ((((x0, x1), x2), x3), wv) in o0
                .iter_mut()
                .zip(o1.iter_mut())
                .zip(o2.iter_mut())
                .zip(o3.iter_mut())
                .zip(w)
            {
                *x0 += c0 * wv;
                *x1 += c1 * wv;
                *x2 += c2 * wv;
                *x3 += c3 * wv;
            }
        }
    }
    for (ar, or) in a[full * k..]
        .chunks_exact(k)
        .zip(out[full * n..].chunks_exact_mut(n))
    {
        for (c, w) in ar.iter().zip(m.chunks_exact(n)) {
            for (x, wv) in or.iter_mut().zip(w) {
                *x += c * wv;
            }
        }
    }
}

/// `g[k, :] += Σ_r x[r, k] d[r, :]` (the weight gradient), rows r in order, four at a time.
#[inline(always)]
pub(super) fn outer_acc(g: &mut [f32], x: &[f32], k: usize, d: &[f32], n: usize) {
    let rows = x.len() / k;
    let full = rows / 4 * 4;
    for (xb, db) in x[..full * k].chunks_exact(4 * k).zip(d.chunks_exact(4 * n)) {
        let (d0, rest) = db.split_at(n);
        let (d1, rest) = rest.split_at(n);
        let (d2, d3) = rest.split_at(n);
        for (kk, gr) in g.chunks_exact_mut(n).enumerate() {
            let (c0, c1, c2, c3) = (xb[kk], xb[k + kk], xb[2 * k + kk], xb[3 * k + kk]);
            for ((((gv, e0), e1), e2), e3) in gr.iter_mut().zip(d0).zip(d1).zip(d2).zip(d3) {
                let mut v = *gv;
                v += c0 * e0;
                v += c1 * e1;
                v += c2 * e2;
                v += c3 * e3;
                *gv = v;
            }
        }
    }
    for (xr, dr) in x[full * k..]
        .chunks_exact(k)
        .zip(d[full * n..].chunks_exact(n))
    {
        for (c, gr) in xr.iter().zip(g.chunks_exact_mut(n)) {
            for (gv, e) in gr.iter_mut().zip(dr) {
                *gv += c * e;
            }
        }
    }
}

/// `out[b, :] = bias + x[b, :] · W` for a batch of rows.
#[inline(always)]
pub(super) fn affine(x: &[f32], w: &[f32], bias: &[f32], n_in: usize, out: &mut Vec<f32>) {
    let n_out = bias.len();
    let rows = x.len() / n_in;
    out.clear();
    out.reserve(rows * n_out);
    for _ in 0..rows {
        out.extend_from_slice(bias);
    }
    mat_acc(x, n_in, w, n_out, out);
}
