//! CEM's sampling noise: white, or moving-averaged along time so candidates stay
//! trajectory-like (`CemConfig::smooth`), at unit variance either way.

use rand::Rng;
use rand_distr::StandardNormal;

/// Unit-variance noise for one candidate of `d` values laid out as (d / width) time steps of
/// `width` values: white noise, moving-averaged over ±`r` steps along time and rescaled so each
/// value keeps variance 1.
pub(super) fn candidate_noise(d: usize, width: usize, r: usize, rng: &mut impl Rng) -> Vec<f64> {
    let white: Vec<f64> = (0..d).map(|_| rng.sample(StandardNormal)).collect();
    if r == 0 || width == 0 || !d.is_multiple_of(width) {
        return white;
    }
    let steps = d / width;
    let mut out = vec![0.0; d];
    for t in 0..steps {
        let (lo, hi) = (t.saturating_sub(r), (t + r).min(steps - 1));
        let n = (hi - lo + 1) as f64;
        for j in 0..width {
            let sum: f64 = (lo..=hi).map(|k| white[k * width + j]).sum();
            out[t * width + j] = sum / n.sqrt();
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn smoothed_noise_keeps_unit_variance_and_correlates_neighbouring_steps() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (width, steps, r) = (2, 32, 2);
        let (mut var, mut cov, mut far, mut n) = (0.0, 0.0, 0.0, 0.0);
        for _ in 0..4000 {
            let z = candidate_noise(width * steps, width, r, &mut rng);
            // Interior steps only (the edges average fewer values).
            for t in r..steps - r - 5 {
                for j in 0..width {
                    let x = z[t * width + j];
                    var += x * x;
                    cov += x * z[(t + 1) * width + j];
                    far += x * z[(t + 5) * width + j];
                    n += 1.0;
                }
            }
        }
        let (var, cov, far) = (var / n, cov / n, far / n);
        // A 5-step moving average: variance 1, lag-1 correlation 4/5, none beyond 4 steps.
        assert!((var - 1.0).abs() < 0.03, "variance {var}");
        assert!((cov - 0.8).abs() < 0.03, "lag-1 covariance {cov}");
        assert!(far.abs() < 0.03, "lag-5 covariance {far}");
        // r = 0 is white noise.
        let z = candidate_noise(8, 2, 0, &mut ChaCha8Rng::seed_from_u64(3));
        let w: Vec<f64> = {
            let mut g = ChaCha8Rng::seed_from_u64(3);
            (0..8).map(|_| g.sample(StandardNormal)).collect()
        };
        assert_eq!(z, w);
    }
}
