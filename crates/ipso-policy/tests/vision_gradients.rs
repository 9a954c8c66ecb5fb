//! Backward passes of the image encoder's layers — conv2d, 2-D GroupNorm (+ ReLU) and
//! SpatialSoftmax — against central differences of independent f64 implementations and
//! against burn autodiff. A deliberately wrong gradient must fail the same check.

use burn::tensor::activation::{relu, softmax};
use burn::tensor::module::conv2d;
use burn::tensor::ops::ConvOptions;
use burn::tensor::{Device, Tensor, TensorData};
use ipso_policy::vision::ops;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn draw(rng: &mut ChaCha8Rng, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(-1.0f32..1.0)).collect()
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

/// Central differences of `f` at `at` for every entry (step `h`).
fn numeric(f: impl Fn(&[f64]) -> f64, at: &[f64], h: f64) -> Vec<f64> {
    let mut p = at.to_vec();
    (0..at.len())
        .map(|i| {
            p[i] = at[i] + h;
            let up = f(&p);
            p[i] = at[i] - h;
            let down = f(&p);
            p[i] = at[i];
            (up - down) / (2.0 * h)
        })
        .collect()
}

/// Largest |analytic − reference| over the tolerance 1e-4 · max |reference| + 1e-5; the check
/// passes when this is ≤ 1.
fn excess(analytic: &[f32], reference: &[f64]) -> f64 {
    assert_eq!(analytic.len(), reference.len());
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-4 * scale + 1e-5;
    analytic
        .iter()
        .zip(reference)
        .map(|(&a, &r)| (a as f64 - r).abs() / tol)
        .fold(0.0, f64::max)
}

/// Deliberately wrong versions of a gradient: one entry off by 1% of the gradient's scale,
/// and two entries swapped.
fn mutants(g: &[f32]) -> Vec<Vec<f32>> {
    let scale = g.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let mut off = g.to_vec();
    off[g.len() / 2] += 0.01 * scale;
    let mut swapped = g.to_vec();
    let arg = |better: fn(f32, f32) -> bool| {
        (0..g.len()).fold(0, |b, i| if better(g[i], g[b]) { i } else { b })
    };
    let (i, j) = (arg(|a, b| a > b), arg(|a, b| a < b));
    swapped.swap(i, j);
    vec![off, swapped]
}

/// `name` passes against `reference` and each mutant fails.
fn assert_checked(name: &str, analytic: &[f32], reference: &[f64]) {
    let e = excess(analytic, reference);
    assert!(e <= 1.0, "{name}: analytic gradient off ({e})");
    let caught: Vec<f64> = mutants(analytic)
        .iter()
        .map(|bad| excess(bad, reference))
        .collect();
    println!("{name}: error / tolerance {e:.1e}; mutants {caught:.1?} (> 1 = caught)");
    for (m, e) in caught.iter().enumerate() {
        assert!(*e > 1.0, "{name}: mutant {m} not caught ({e})");
    }
}

// ---- f64 references (plain loops on (N, H, W, C) arrays) ----

#[allow(clippy::too_many_arguments)]
fn conv_ref(
    x: &[f64],
    [n, h, w, ci]: [usize; 4],
    wt: &[f64],
    [co, _, k, _]: [usize; 4],
    b: &[f64],
    s: usize,
    p: usize,
) -> (Vec<f64>, [usize; 4]) {
    let (ho, wo) = ((h + 2 * p - k) / s + 1, (w + 2 * p - k) / s + 1);
    let mut y = vec![0.0; n * ho * wo * co];
    for bb in 0..n {
        for oy in 0..ho {
            for ox in 0..wo {
                for o in 0..co {
                    let mut acc = b[o];
                    for dy in 0..k {
                        for dx in 0..k {
                            let (iy, ix) = (
                                (oy * s + dy) as isize - p as isize,
                                (ox * s + dx) as isize - p as isize,
                            );
                            if iy < 0 || ix < 0 || iy >= h as isize || ix >= w as isize {
                                continue;
                            }
                            for c in 0..ci {
                                let xv = x[((bb * h + iy as usize) * w + ix as usize) * ci + c];
                                acc += xv * wt[((o * ci + c) * k + dy) * k + dx];
                            }
                        }
                    }
                    y[((bb * ho + oy) * wo + ox) * co + o] = acc;
                }
            }
        }
    }
    (y, [n, ho, wo, co])
}

fn gn_ref(
    x: &[f64],
    [n, h, w, c]: [usize; 4],
    g: usize,
    gamma: &[f64],
    beta: &[f64],
    act: bool,
) -> Vec<f64> {
    let cg = c / g;
    let mut y = vec![0.0; x.len()];
    for b in 0..n {
        for gi in 0..g {
            let idx: Vec<usize> = (0..h * w)
                .flat_map(|px| (gi * cg..(gi + 1) * cg).map(move |ch| (b * h * w + px) * c + ch))
                .collect();
            let m = idx.iter().map(|&i| x[i]).sum::<f64>() / idx.len() as f64;
            let v = idx.iter().map(|&i| (x[i] - m).powi(2)).sum::<f64>() / idx.len() as f64;
            for &i in &idx {
                let z = gamma[i % c] * (x[i] - m) / (v + 1e-5).sqrt() + beta[i % c];
                y[i] = if act { z.max(0.0) } else { z };
            }
        }
    }
    y
}

fn ssm_ref(x: &[f64], [n, h, w, k]: [usize; 4], pos: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; n * 2 * k];
    for b in 0..n {
        for j in 0..k {
            let v: Vec<f64> = (0..h * w).map(|px| x[(b * h * w + px) * k + j]).collect();
            let m = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = v.iter().map(|a| (a - m).exp()).collect();
            let s: f64 = e.iter().sum();
            for (px, ev) in e.iter().enumerate() {
                out[b * 2 * k + 2 * j] += ev / s * pos[2 * px];
                out[b * 2 * k + 2 * j + 1] += ev / s * pos[2 * px + 1];
            }
        }
    }
    out
}

fn dot(a: &[f64], r: &[f32]) -> f64 {
    a.iter().zip(r).map(|(a, &b)| a * b as f64).sum()
}

// ---- burn references (NCHW) ----

fn nchw(x: &[f32], [n, h, w, c]: [usize; 4]) -> Vec<f32> {
    let mut out = vec![0.0; x.len()];
    for b in 0..n {
        for px in 0..h * w {
            for ch in 0..c {
                out[(b * c + ch) * h * w + px] = x[(b * h * w + px) * c + ch];
            }
        }
    }
    out
}

fn t4(v: Vec<f32>, s: [usize; 4], d: &Device) -> Tensor<4> {
    Tensor::<4>::from_data(TensorData::new(v, s), d).require_grad()
}

fn t1(v: Vec<f32>, d: &Device) -> Tensor<1> {
    let n = v.len();
    Tensor::<1>::from_data(TensorData::new(v, [n]), d).require_grad()
}

fn vec_of<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().try_to_vec::<f32>().unwrap()
}

/// Max |a − b| relative to max(1, max |b|).
fn rel(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    let s = b.iter().fold(1.0f32, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
        / s
}

/// Burn's GroupNorm on NCHW (ε = 1e-5).
fn burn_gn(x: Tensor<4>, g: usize, gamma: Tensor<1>, beta: Tensor<1>) -> Tensor<4> {
    let [n, c, h, w] = x.dims();
    let xg = x.reshape([n, g, c / g * h * w]);
    let xc = xg.clone() - xg.mean_dim(2);
    let var = (xc.clone() * xc.clone()).mean_dim(2);
    let xh = (xc / (var + 1e-5).sqrt()).reshape([n, c, h, w]);
    xh * gamma.reshape([1, c, 1, 1]) + beta.reshape([1, c, 1, 1])
}

struct ConvCase {
    xs: [usize; 4],
    co: usize,
    k: usize,
    s: usize,
    p: usize,
}

#[test]
fn conv2d_backward_matches_central_differences_and_burn() {
    let cases = [
        ConvCase {
            xs: [2, 7, 6, 3],
            co: 5,
            k: 3,
            s: 1,
            p: 1,
        },
        ConvCase {
            xs: [2, 7, 8, 4],
            co: 3,
            k: 3,
            s: 2,
            p: 1,
        },
        ConvCase {
            xs: [1, 9, 9, 3],
            co: 4,
            k: 7,
            s: 2,
            p: 3,
        },
        ConvCase {
            xs: [2, 5, 5, 6],
            co: 4,
            k: 1,
            s: 2,
            p: 0,
        },
        ConvCase {
            xs: [2, 3, 3, 20],
            co: 17,
            k: 1,
            s: 1,
            p: 0,
        },
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    for (ci, c) in cases.iter().enumerate() {
        let ws = [c.co, c.xs[3], c.k, c.k];
        let x = draw(&mut rng, c.xs.iter().product());
        let w = draw(&mut rng, ws.iter().product());
        let b = draw(&mut rng, c.co);
        let (y, ys) = ops::conv2d(&x, c.xs, &w, ws, Some(&b), c.s, c.p).unwrap();
        let (yr, ysr) = conv_ref(&f64s(&x), c.xs, &f64s(&w), ws, &f64s(&b), c.s, c.p);
        assert_eq!(ys, ysr);
        let ferr = excess(&y, &yr);
        assert!(ferr <= 1.0, "case {ci}: forward off ({ferr})");
        let r = draw(&mut rng, y.len());
        let (dx, dw, db) = ops::conv2d_backward(&x, c.xs, &w, ws, c.s, c.p, &r).unwrap();
        let (xf, wf, bf) = (f64s(&x), f64s(&w), f64s(&b));
        let nx = numeric(
            |v| dot(&conv_ref(v, c.xs, &wf, ws, &bf, c.s, c.p).0, &r),
            &xf,
            1e-5,
        );
        let nw = numeric(
            |v| dot(&conv_ref(&xf, c.xs, v, ws, &bf, c.s, c.p).0, &r),
            &wf,
            1e-5,
        );
        let nb = numeric(
            |v| dot(&conv_ref(&xf, c.xs, &wf, ws, v, c.s, c.p).0, &r),
            &bf,
            1e-5,
        );
        assert_checked(&format!("conv case {ci} dx"), &dx, &nx);
        assert_checked(&format!("conv case {ci} dW"), &dw, &nw);
        assert_checked(&format!("conv case {ci} db"), &db, &nb);

        // burn autodiff, NCHW.
        let d = Device::flex().autodiff();
        let [n, h, wd, cin] = c.xs;
        let bx = t4(nchw(&x, c.xs), [n, cin, h, wd], &d);
        let bw = t4(w.clone(), ws, &d);
        let bb = t1(b.clone(), &d);
        let opts = ConvOptions::new([c.s, c.s], [c.p, c.p], [1, 1], 1);
        let by = conv2d(bx.clone(), bw.clone(), Some(bb.clone()), opts);
        let br = Tensor::<4>::from_data(
            TensorData::new(nchw(&r, ys), [ys[0], ys[3], ys[1], ys[2]]),
            &d,
        );
        let grads = (by * br).sum().backward();
        let gx = vec_of(bx.grad(&grads).unwrap());
        let gw = vec_of(bw.grad(&grads).unwrap());
        let gb = vec_of(bb.grad(&grads).unwrap());
        let e = [rel(&nchw(&dx, c.xs), &gx), rel(&dw, &gw), rel(&db, &gb)];
        println!("conv case {ci}: vs burn dx/dW/db {e:?}");
        assert!(
            e.iter().all(|&v| v < 1e-4),
            "case {ci}: burn disagrees {e:?}"
        );
    }
}

#[test]
fn group_norm_backward_matches_central_differences_and_burn() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for (ci, (xs, g, act)) in [
        ([2, 4, 5, 32], 2, false),
        ([2, 3, 3, 48], 3, true),
        ([1, 5, 4, 16], 1, true),
    ]
    .into_iter()
    .enumerate()
    {
        let c = xs[3];
        let x: Vec<f32> = draw(&mut rng, xs.iter().product())
            .iter()
            .map(|v| 2.0 * v + 0.3)
            .collect();
        let gamma: Vec<f32> = draw(&mut rng, c).iter().map(|v| 1.0 + 0.5 * v).collect();
        let beta = draw(&mut rng, c);
        let y = ops::group_norm(&x, xs, g, &gamma, &beta, act).unwrap();
        let (xf, gf, bf) = (f64s(&x), f64s(&gamma), f64s(&beta));
        let yr = gn_ref(&xf, xs, g, &gf, &bf, act);
        assert!(excess(&y, &yr) <= 1.0, "case {ci}: forward off");
        let r = draw(&mut rng, y.len());
        let (dx, dg, db) = ops::group_norm_backward(&x, xs, g, &gamma, &beta, act, &r).unwrap();
        let nx = numeric(|v| dot(&gn_ref(v, xs, g, &gf, &bf, act), &r), &xf, 1e-6);
        let ng = numeric(|v| dot(&gn_ref(&xf, xs, g, v, &bf, act), &r), &gf, 1e-6);
        let nb = numeric(|v| dot(&gn_ref(&xf, xs, g, &gf, v, act), &r), &bf, 1e-6);
        assert_checked(&format!("gn case {ci} dx"), &dx, &nx);
        assert_checked(&format!("gn case {ci} dgamma"), &dg, &ng);
        assert_checked(&format!("gn case {ci} dbeta"), &db, &nb);

        let d = Device::flex().autodiff();
        let [n, h, w, _] = xs;
        let bx = t4(nchw(&x, xs), [n, c, h, w], &d);
        let (bg, bb) = (t1(gamma.clone(), &d), t1(beta.clone(), &d));
        let mut by = burn_gn(bx.clone(), g, bg.clone(), bb.clone());
        if act {
            by = relu(by);
        }
        let br = Tensor::<4>::from_data(TensorData::new(nchw(&r, xs), [n, c, h, w]), &d);
        let grads = (by * br).sum().backward();
        let e = [
            rel(&nchw(&dx, xs), &vec_of(bx.grad(&grads).unwrap())),
            rel(&dg, &vec_of(bg.grad(&grads).unwrap())),
            rel(&db, &vec_of(bb.grad(&grads).unwrap())),
        ];
        println!("gn case {ci}: vs burn dx/dgamma/dbeta {e:?}");
        assert!(
            e.iter().all(|&v| v < 1e-4),
            "case {ci}: burn disagrees {e:?}"
        );
    }
}

#[test]
fn spatial_softmax_backward_matches_central_differences_and_burn() {
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    for (ci, xs) in [[2, 3, 3, 5], [1, 4, 6, 3], [3, 2, 2, 32]]
        .into_iter()
        .enumerate()
    {
        let [n, h, w, k] = xs;
        let pos = ops::pos_grid(h, w);
        let x: Vec<f32> = draw(&mut rng, xs.iter().product())
            .iter()
            .map(|v| 3.0 * v)
            .collect();
        let y = ops::spatial_softmax(&x, xs, &pos).unwrap();
        let (xf, pf) = (f64s(&x), f64s(&pos));
        assert!(
            excess(&y, &ssm_ref(&xf, xs, &pf)) <= 1.0,
            "case {ci}: forward off"
        );
        let r = draw(&mut rng, y.len());
        let dx = ops::spatial_softmax_backward(&x, xs, &pos, &r).unwrap();
        let nx = numeric(|v| dot(&ssm_ref(v, xs, &pf), &r), &xf, 1e-6);
        assert_checked(&format!("spatial softmax case {ci} dx"), &dx, &nx);

        // burn: softmax over pixels of (N, K, H·W), expected coordinates by broadcasting.
        let d = Device::flex().autodiff();
        let logits: Vec<f32> = (0..n * k * h * w)
            .map(|i| {
                let (b, j, px) = (i / (k * h * w), i / (h * w) % k, i % (h * w));
                x[(b * h * w + px) * k + j]
            })
            .collect();
        let bx = Tensor::<3>::from_data(TensorData::new(logits, [n, k, h * w]), &d).require_grad();
        let p = softmax(bx.clone(), 2);
        let coord = |axis: usize| {
            let v: Vec<f32> = (0..h * w).map(|px| pos[2 * px + axis]).collect();
            Tensor::<3>::from_data(TensorData::new(v, [1, 1, h * w]), &d)
        };
        let ex = (p.clone() * coord(0)).sum_dim(2);
        let ey = (p * coord(1)).sum_dim(2);
        let out = Tensor::cat(vec![ex, ey], 2).reshape([n, 2 * k]);
        let br = Tensor::<2>::from_data(TensorData::new(r.clone(), [n, 2 * k]), &d);
        let grads = (out * br).sum().backward();
        let g = vec_of(bx.grad(&grads).unwrap());
        let ours: Vec<f32> = (0..n * k * h * w)
            .map(|i| {
                let (b, j, px) = (i / (k * h * w), i / (h * w) % k, i % (h * w));
                dx[(b * h * w + px) * k + j]
            })
            .collect();
        let e = rel(&ours, &g);
        println!("spatial softmax case {ci}: vs burn dx {e:e}");
        assert!(e < 1e-4, "case {ci}: burn disagrees ({e})");
    }
}

#[test]
fn pos_grid_is_lerobots() {
    // np.meshgrid(np.linspace(-1, 1, W), np.linspace(-1, 1, H)): x varies along a row.
    let g = ops::pos_grid(2, 3);
    assert_eq!(
        g,
        vec![
            -1.0, -1.0, 0.0, -1.0, 1.0, -1.0, -1.0, 1.0, 0.0, 1.0, 1.0, 1.0
        ]
    );
}
