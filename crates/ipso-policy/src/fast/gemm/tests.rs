//! The packed GEMM against a naive triple loop, and its rate (an ignored measurement).

use super::PackedLinear;

fn naive(m: usize, k: usize, n: usize, a: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    let mut c = vec![0.0f32; m * n];
    for i in 0..m {
        for j in 0..n {
            let s: f64 = (0..k)
                .map(|p| a[i * k + p] as f64 * w[p * n + j] as f64)
                .sum();
            c[i * n + j] = s as f32 + b[j];
        }
    }
    c
}

#[test]
fn matches_naive_on_ragged_shapes() {
    for &(m, k, n) in &[
        (1, 1, 1),
        (7, 300, 33),
        (13, 257, 16),
        (6, 512, 2),
        (200, 40, 70),
    ] {
        let a: Vec<f32> = (0..m * k)
            .map(|i| ((i * 7 % 13) as f32 - 6.0) / 7.0)
            .collect();
        let w: Vec<f32> = (0..k * n)
            .map(|i| ((i * 5 % 11) as f32 - 5.0) / 9.0)
            .collect();
        let b: Vec<f32> = (0..n).map(|j| j as f32 * 0.1).collect();
        let lin = PackedLinear::new(k, n, |p, j| w[p * n + j], &b);
        let want = naive(m, k, n, &a, &w, &b);
        for split in [false, true] {
            let mut c = vec![f32::NAN; m * n];
            let ao: Vec<usize> = (0..m).map(|i| i * k).collect();
            let co: Vec<usize> = (0..m).map(|i| i * n).collect();
            lin.run(&a, &ao, &mut c, &co, split);
            for (x, y) in c.iter().zip(&want) {
                assert!(
                    (x - y).abs() <= 1e-4 * (1.0 + y.abs()),
                    "{m}x{k}x{n}: {x} vs {y}"
                );
            }
        }
    }
}

/// Median seconds of `f` over `reps` runs.
fn median_s(reps: usize, mut f: impl FnMut()) -> f64 {
    f();
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let s = std::time::Instant::now();
            f();
            s.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

/// GFLOP/s on the small U-Net's shapes (64-sample chunk, one thread), next to the FMA peak.
/// `(m, c_in, taps, n)`: rows of a `taps`-tap convolution over `c_in` channels (overlapping
/// A rows, as in `conv.rs`); taps = 1 with c_in = K models the backward's distinct rows.
///
/// `cargo test --release -p ipso-policy --lib gemm_rate -- --ignored --nocapture`
#[test]
#[ignore]
fn gemm_rate() {
    let peak = super::super::kernel::fma_peak_gflops();
    println!("FMA peak (12 independent ymm FMA chains): {peak:.1} GFLOP/s");
    let shapes: [(&str, usize, usize, usize, usize); 9] = [
        ("conv T16 64->64", 1024, 64, 5, 64),
        ("conv T8 128->128", 512, 128, 5, 128),
        ("conv T4 256->256", 256, 256, 5, 256),
        ("conv T4 512->128", 256, 512, 5, 128),
        ("conv T16 2->64", 1024, 2, 5, 64),
        ("dW T4 (K=1280)", 1280, 256, 1, 256),
        ("dW T16 (K=320)", 320, 1024, 1, 64),
        ("dX T4 (N=1280)", 256, 256, 1, 1280),
        ("dX T16 (N=320)", 1024, 64, 1, 320),
    ];
    for (name, m, c_in, taps, n) in shapes {
        let k = c_in * taps;
        let stride = if taps == 1 { k } else { c_in };
        let a: Vec<f32> = (0..(m + taps) * stride)
            .map(|i| (i % 17) as f32 * 0.01)
            .collect();
        let lin = PackedLinear::new(k, n, |p, j| ((p + j) % 7) as f32, &vec![0.0; n]);
        let ao: Vec<usize> = (0..m).map(|i| i * stride).collect();
        let co: Vec<usize> = (0..m).map(|i| i * n).collect();
        let mut c = vec![0.0f32; m * n];
        let s = median_s(15, || lin.run(&a, &ao, &mut c, &co, false));
        let gf = 2.0 * (m * k * n) as f64 / s / 1e9;
        println!(
            "{name:18} M={m:5} K={k:5} N={n:5}: {:8.3} ms {gf:6.1} GFLOP/s ({:.0}% of peak)",
            s * 1e3,
            100.0 * gf / peak
        );
    }
}
