//! The dense f32 kernels of the MLP: blocked row-times-matrix products and weight-gradient
//! outer products (four rows per pass over the matrix, additions in plain-loop order so every
//! result is bit-identical to the naive loop), and the sigmoid.

/// Logistic sigmoid.
#[inline(always)]
pub(super) fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// Output columns a register tile of [`mat_acc`] holds (4 rows × 16: eight AVX2 registers).
const TILE: usize = 16;

/// `out[r, :] += Σ_k a[r, k] m[k, :]` for rows of `a` (width `k`) and `m` (k × n), four
/// rows at a time. Each 4 × 16 block of `out` stays in registers over the whole sum (columns
/// past the last full block: one row of `m` read once per four rows); the per-element order
/// of the additions is still k = 0, 1, …, with a separate multiply and add, as in the plain
/// loop, so the results are bit-identical to it.
#[inline(always)]
pub(super) fn mat_acc(a: &[f32], k: usize, m: &[f32], n: usize, out: &mut [f32]) {
    let rows = a.len() / k;
    let full = rows / 4 * 4;
    let tiled = n / TILE * TILE;
    for (ab, ob) in a[..full * k]
        .chunks_exact(4 * k)
        .zip(out.chunks_exact_mut(4 * n))
    {
        let (a0, rest) = ab.split_at(k);
        let (a1, rest) = rest.split_at(k);
        let (a2, a3) = rest.split_at(k);
        for j0 in (0..tiled).step_by(TILE) {
            let mut acc = [[0f32; TILE]; 4];
            for (r, t) in acc.iter_mut().enumerate() {
                t.copy_from_slice(&ob[r * n + j0..r * n + j0 + TILE]);
            }
            for (kk, wrow) in m.chunks_exact(n).enumerate() {
                let w: &[f32; TILE] = wrow[j0..j0 + TILE].try_into().expect("a full tile");
                let c = [a0[kk], a1[kk], a2[kk], a3[kk]];
                for (t, c) in acc.iter_mut().zip(c) {
                    for (x, wv) in t.iter_mut().zip(w) {
                        *x += c * wv;
                    }
                }
            }
            for (r, t) in acc.iter().enumerate() {
                ob[r * n + j0..r * n + j0 + TILE].copy_from_slice(t);
            }
        }
        if tiled < n {
            let (o0, rest) = ob.split_at_mut(n);
            let (o1, rest) = rest.split_at_mut(n);
            let (o2, o3) = rest.split_at_mut(n);
            for (kk, w) in m.chunks_exact(n).enumerate() {
                let (c0, c1, c2, c3) = (a0[kk], a1[kk], a2[kk], a3[kk]);
                for ((((x0, x1), x2), x3), wv) in o0[tiled..]
                    .iter_mut()
                    .zip(o1[tiled..].iter_mut())
                    .zip(o2[tiled..].iter_mut())
                    .zip(o3[tiled..].iter_mut())
                    .zip(&w[tiled..])
                {
                    *x0 += c0 * wv;
                    *x1 += c1 * wv;
                    *x2 += c2 * wv;
                    *x3 += c3 * wv;
                }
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

#[cfg(test)]
mod tests {
    use super::mat_acc;

    /// The plain loop: out[r][j] += a[r][kk] * m[kk][j] for kk in order.
    fn plain(a: &[f32], k: usize, m: &[f32], n: usize, out: &mut [f32]) {
        for (ar, or) in a.chunks_exact(k).zip(out.chunks_exact_mut(n)) {
            for (kk, &c) in ar.iter().enumerate() {
                for (j, x) in or.iter_mut().enumerate() {
                    *x += c * m[kk * n + j];
                }
            }
        }
    }

    /// The register-tiled product equals the plain loop bit for bit, on the MLP's shapes
    /// (42 → 256 → 20) and ragged ones (rows not a multiple of 4, columns not of 16).
    #[test]
    fn mat_acc_is_bit_identical_to_the_plain_loop() {
        for &(rows, k, n) in &[
            (9, 42, 256),
            (8, 256, 20),
            (5, 256, 256),
            (3, 7, 33),
            (12, 5, 16),
        ] {
            let a: Vec<f32> = (0..rows * k)
                .map(|i| ((i * 7919 % 1013) as f32 - 506.0) / 97.0)
                .collect();
            let m: Vec<f32> = (0..k * n)
                .map(|i| ((i * 104_729 % 2039) as f32 - 1019.0) / 313.0)
                .collect();
            let start: Vec<f32> = (0..rows * n).map(|i| (i % 17) as f32 * 0.3 - 2.0).collect();
            let (mut want, mut got) = (start.clone(), start);
            plain(&a, k, &m, n, &mut want);
            mat_acc(&a, k, &m, n, &mut got);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "{rows} x {k} x {n}");
        }
    }
}
