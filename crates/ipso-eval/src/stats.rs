//! Statistics of success counts: the 95 % Wilson score interval of a count, and the exact
//! McNemar test of two methods run on the same trials.

use serde::{Deserialize, Serialize};

/// z of a two-sided 95 % interval.
const Z95: f64 = 1.959_963_984_540_054;

/// A success count with its 95 % Wilson score interval (as fractions of the trials).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Count {
    /// Successes.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// Lower end of the 95 % interval of the success rate.
    pub low: f64,
    /// Upper end of the 95 % interval of the success rate.
    pub high: f64,
}

impl Count {
    /// `successes` of `trials` with its Wilson interval (0 trials: the whole of [0, 1]).
    pub fn new(successes: usize, trials: usize) -> Self {
        let (low, high) = wilson(successes, trials);
        Self {
            successes,
            trials,
            low,
            high,
        }
    }

    /// `k/n [lo, hi]` with the interval in counts of the trials (one decimal).
    pub fn label(&self) -> String {
        if self.trials == 0 {
            return "0/0".to_string();
        }
        let n = self.trials as f64;
        format!(
            "{}/{} [{:.1}, {:.1}]",
            self.successes,
            self.trials,
            self.low * n,
            self.high * n
        )
    }
}

/// The 95 % Wilson score interval of the success rate `k / n`.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k.min(n) as f64, n as f64);
    let p = k / n;
    let z2 = Z95 * Z95;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z95 / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// The paired comparison of method A against method B on the same trials.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Paired {
    /// Trials both methods ran.
    pub trials: usize,
    /// Trials A solved and B did not.
    pub only_a: usize,
    /// Trials B solved and A did not.
    pub only_b: usize,
    /// Exact two-sided McNemar p-value (the binomial test of `only_a` among the discordant
    /// trials at one half).
    pub p_value: f64,
}

/// Compare paired outcomes (`a[i]`, `b[i]` on trial i).
pub fn mcnemar(a: &[bool], b: &[bool]) -> Paired {
    assert_eq!(a.len(), b.len(), "paired outcomes need the same trials");
    let only_a = a.iter().zip(b).filter(|&(&x, &y)| x && !y).count();
    let only_b = a.iter().zip(b).filter(|&(&x, &y)| !x && y).count();
    Paired {
        trials: a.len(),
        only_a,
        only_b,
        p_value: exact_binomial_two_sided(only_a.min(only_b), only_a + only_b),
    }
}

/// P(X ≤ k) · 2 for X ~ Binomial(n, 1/2), capped at 1 (1 when n is 0).
fn exact_binomial_two_sided(k: usize, n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    // Σ_{i ≤ k} C(n, i) / 2^n, summed in log space so that large n stays exact enough.
    let ln_half_n = n as f64 * 0.5f64.ln();
    let mut ln_c = 0.0; // ln C(n, 0)
    let mut tail = 0.0;
    for i in 0..=k {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        tail += (ln_c + ln_half_n).exp();
    }
    (2.0 * tail).min(1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_hand_computed_intervals() {
        // 25/33: p = 0.7576; by hand (z = 1.96): centre 0.7307, half 0.1410.
        let (lo, hi) = wilson(25, 33);
        assert!(
            (lo - 0.5898).abs() < 5e-4 && (hi - 0.8717).abs() < 5e-4,
            "{lo} {hi}"
        );
        // 0/10: [0, z²/(n + z²)] = [0, 0.2775].
        let (lo, hi) = wilson(0, 10);
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 5e-4, "{lo} {hi}");
        // Symmetry: k/n and (n-k)/n mirror each other.
        let (a, b) = wilson(7, 60);
        let (c, d) = wilson(53, 60);
        assert!((a - (1.0 - d)).abs() < 1e-12 && (b - (1.0 - c)).abs() < 1e-12);
        assert_eq!(wilson(3, 0), (0.0, 1.0));
        assert_eq!(Count::new(25, 33).label(), "25/33 [19.5, 28.8]");
        assert_eq!(Count::new(0, 0).label(), "0/0");
    }

    #[test]
    fn mcnemar_is_the_exact_binomial_test_of_the_discordant_trials() {
        // 6 discordant trials all for A: p = 2 / 2^6 = 0.03125.
        let a = [true; 6]
            .iter()
            .chain(&[true, false])
            .copied()
            .collect::<Vec<_>>();
        let b = [false; 6]
            .iter()
            .chain(&[true, false])
            .copied()
            .collect::<Vec<_>>();
        let t = mcnemar(&a, &b);
        assert_eq!((t.trials, t.only_a, t.only_b), (8, 6, 0));
        assert!((t.p_value - 0.03125).abs() < 1e-12, "{}", t.p_value);
        // 8 for A, 2 for B: 2 · (1 + 10 + 45) / 1024 = 0.109375; symmetric in A and B.
        let a: Vec<bool> = (0..10).map(|i| i < 8).collect();
        let b: Vec<bool> = (0..10).map(|i| i >= 8).collect();
        assert!((mcnemar(&a, &b).p_value - 0.109375).abs() < 1e-12);
        assert!((mcnemar(&b, &a).p_value - 0.109375).abs() < 1e-12);
        // No discordant trial: nothing to tell apart.
        assert_eq!(mcnemar(&[true, false], &[true, false]).p_value, 1.0);
    }
}
