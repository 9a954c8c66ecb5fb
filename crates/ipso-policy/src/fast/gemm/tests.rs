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

/// Each short-tile kernel's rows equal the 6-row kernel's bit for bit (both inits), and it
/// leaves the rows past its own untouched; odd K (not a multiple of any unroll) included.
#[test]
fn short_tile_kernels_equal_the_six_row_kernel_bit_for_bit() {
    use super::super::kernel::{Init, MR, NR, select, select_rows};
    let kc = 301;
    let a: Vec<Vec<f32>> = (0..MR)
        .map(|r| {
            (0..kc)
                .map(|p| ((p * 7 + r * 3) % 17) as f32 / 7.0 - 1.1)
                .collect()
        })
        .collect();
    let b: Vec<f32> = (0..kc * NR)
        .map(|i| ((i * 5 % 23) as f32 - 11.0) / 9.3)
        .collect();
    let bias: Vec<f32> = (0..NR).map(|j| j as f32 * 0.37 - 2.0).collect();
    let rows: [*const f32; MR] = std::array::from_fn(|r| a[r].as_ptr());
    #[cfg(target_arch = "x86_64")]
    let short_kernels =
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma");
    #[cfg(not(target_arch = "x86_64"))]
    let short_kernels = false;
    for accumulate in [false, true] {
        let start: Vec<[f32; NR]> = (0..MR)
            .map(|r| std::array::from_fn(|j| (r * NR + j) as f32 * 0.01))
            .collect();
        let run = |kern: unsafe fn(usize, &[*const f32; MR], *const f32, &[*mut f32; MR], Init)| {
            let mut c = start.clone();
            let out: [*mut f32; MR] = std::array::from_fn(|r| c[r].as_mut_ptr());
            let init = if accumulate {
                Init::Accumulate
            } else {
                Init::Bias(bias.as_ptr())
            };
            // SAFETY: every pointer covers kc (A), 16 kc (B) or 16 (C, bias) floats.
            unsafe { kern(kc, &rows, b.as_ptr(), &out, init) };
            c
        };
        let full = run(select());
        for mr in 1..=MR {
            let got = run(select_rows(mr));
            for r in 0..mr {
                let (x, y) = (got[r].map(f32::to_bits), full[r].map(f32::to_bits));
                assert_eq!(x, y, "rows {mr}, row {r}, accumulate {accumulate}");
            }
            if mr <= 4 && short_kernels {
                assert_eq!(&got[mr..], &start[mr..], "rows {mr} wrote past its rows");
            }
        }
    }
}

#[test]
fn matches_naive_on_ragged_shapes() {
    for &(m, k, n) in &[
        (1, 1, 1),
        (7, 300, 33),
        (13, 257, 16),
        (6, 512, 2),
        (4, 640, 48),
        (2, 90, 16),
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
