//! The Cross-Entropy Method over flat action sequences: sample a population around a mean,
//! score it, refit the per-dimension Gaussian to the elites (with a floor on the spread),
//! repeat; the first population may include given elite sequences.

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// CEM settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CemConfig {
    /// Candidates per iteration.
    pub population: usize,
    /// Elites refitted per iteration.
    pub elites: usize,
    /// Iterations.
    pub iterations: usize,
    /// Lower bound on the per-dimension standard deviation.
    pub min_std: f64,
    /// Action bounds (every dimension), applied to every candidate.
    pub lower: f64,
    /// Upper action bound.
    pub upper: f64,
}

impl Default for CemConfig {
    fn default() -> Self {
        Self {
            population: 256,
            elites: 32,
            iterations: 5,
            min_std: 0.05,
            lower: -1.0,
            upper: 1.0,
        }
    }
}

impl CemConfig {
    /// Check the settings; the message names the bad one.
    pub fn validate(&self) -> Result<(), String> {
        use crate::check;
        check(self.population >= 1, "cem.population", "must be >= 1")?;
        check(
            (1..=self.population).contains(&self.elites),
            "cem.elites",
            "must be in 1..=population",
        )?;
        check(self.iterations >= 1, "cem.iterations", "must be >= 1")?;
        check(
            self.min_std.is_finite() && self.min_std >= 0.0,
            "cem.min_std",
            "must be finite and >= 0",
        )?;
        check(
            self.lower.is_finite() && self.upper.is_finite() && self.lower < self.upper,
            "cem.lower/upper",
            "need finite lower < upper",
        )
    }
}

/// The outcome of one optimisation.
#[derive(Debug, Clone, PartialEq)]
pub struct CemResult {
    /// Lowest-cost candidate seen.
    pub best: Vec<f32>,
    /// Its cost.
    pub best_cost: f64,
    /// Best cost after each iteration.
    pub history: Vec<f64>,
    /// Iteration in which the best candidate was drawn (0: the first population, seeds
    /// included).
    pub best_iteration: usize,
    /// True when the best candidate is one of the given seeds.
    pub best_is_seed: bool,
    /// The last iteration's elites, lowest cost first (what the last Gaussian was fitted to).
    pub elites: Vec<Vec<f32>>,
}

/// Per-dimension mean and standard deviation (floored at `min_std`) of equal-width vectors.
pub fn fit_gaussian<S: AsRef<[f32]>>(elites: &[S], min_std: f64) -> (Vec<f64>, Vec<f64>) {
    let d = elites.first().map_or(0, |e| e.as_ref().len());
    let n = elites.len().max(1) as f64;
    let mut mean = vec![0.0f64; d];
    let mut std = vec![0.0f64; d];
    for j in 0..d {
        mean[j] = elites.iter().map(|e| e.as_ref()[j] as f64).sum::<f64>() / n;
        let var = elites
            .iter()
            .map(|e| (e.as_ref()[j] as f64 - mean[j]).powi(2))
            .sum::<f64>()
            / n;
        std[j] = var.sqrt().max(min_std);
    }
    (mean, std)
}

/// Minimise `score` (a batch of N flat candidates of width `mean.len()` → N costs) starting
/// from `mean`/`std`; `seeds` are scored as part of the first population.
pub fn cem_optimize(
    cfg: &CemConfig,
    mut mean: Vec<f64>,
    mut std: Vec<f64>,
    seeds: &[Vec<f32>],
    mut score: impl FnMut(&[f32]) -> Vec<f64>,
    rng: &mut impl Rng,
) -> CemResult {
    let d = mean.len();
    let n_elite = cfg.elites.clamp(1, cfg.population.max(1));
    let mut best = (f64::INFINITY, vec![0.0f32; d]);
    let (mut best_iteration, mut best_is_seed) = (0, false);
    let mut history = Vec::with_capacity(cfg.iterations);
    let mut last_elites = Vec::new();
    let clamp = |v: f64| v.clamp(cfg.lower, cfg.upper) as f32;
    for it in 0..cfg.iterations.max(1) {
        let mut pop: Vec<f32> = Vec::with_capacity(cfg.population * d);
        let mut is_seed = Vec::with_capacity(cfg.population);
        if it == 0 {
            for s in seeds.iter().take(cfg.population) {
                pop.extend(s.iter().map(|&v| clamp(v as f64)));
                is_seed.push(true);
            }
        }
        while pop.len() < cfg.population * d {
            // One candidate, its dimensions drawn in order, straight into the population.
            for j in 0..d {
                let z: f64 = rng.sample(StandardNormal);
                pop.push(clamp(mean[j] + std[j] * z));
            }
            is_seed.push(false);
        }
        let costs = score(&pop);
        let mut order: Vec<usize> = (0..costs.len()).collect();
        // Ties keep the candidates' order (as a stable sort would), without a sort buffer.
        order.sort_unstable_by(|&a, &b| costs[a].total_cmp(&costs[b]).then(a.cmp(&b)));
        if costs[order[0]] < best.0 {
            best = (
                costs[order[0]],
                pop[order[0] * d..(order[0] + 1) * d].to_vec(),
            );
            best_iteration = it;
            best_is_seed = is_seed[order[0]];
        }
        history.push(best.0);
        let elites: Vec<&[f32]> = order[..n_elite.min(order.len())]
            .iter()
            .map(|&e| &pop[e * d..(e + 1) * d])
            .collect();
        (mean, std) = fit_gaussian(&elites, cfg.min_std);
        if it + 1 == cfg.iterations.max(1) {
            last_elites = elites.iter().map(|e| e.to_vec()).collect();
        }
    }
    CemResult {
        best: best.1,
        best_cost: best.0,
        history,
        best_iteration,
        best_is_seed,
        elites: last_elites,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn finds_the_minimum_of_a_shifted_quadratic() {
        let target = [0.3f32, -0.7, 0.55, 0.0];
        let cfg = CemConfig {
            population: 128,
            elites: 16,
            iterations: 15,
            min_std: 1e-3,
            ..CemConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let r = cem_optimize(
            &cfg,
            vec![0.0; 4],
            vec![0.5; 4],
            &[],
            |pop| {
                pop.chunks_exact(4)
                    .map(|c| {
                        c.iter()
                            .zip(target)
                            .map(|(x, t)| ((x - t) as f64).powi(2))
                            .sum()
                    })
                    .collect()
            },
            &mut rng,
        );
        for (x, t) in r.best.iter().zip(target) {
            assert!((x - t).abs() < 0.02, "{x} vs {t}");
        }
        assert!(r.history.windows(2).all(|w| w[1] <= w[0]));
        // The last iteration's elites: as many as asked, lowest cost first, near the target.
        assert_eq!(r.elites.len(), 16);
        let cost = |c: &[f32]| -> f64 {
            c.iter()
                .zip(target)
                .map(|(x, t)| ((x - t) as f64).powi(2))
                .sum()
        };
        assert!(r.elites.windows(2).all(|w| cost(&w[0]) <= cost(&w[1])));
        assert!(r.elites.iter().all(|e| cost(e) < 0.01));
    }

    #[test]
    fn respects_bounds_and_uses_seeds() {
        let cfg = CemConfig {
            population: 8,
            elites: 2,
            iterations: 1,
            ..CemConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        // The only good candidate is the seed; the score also checks the bounds.
        let r = cem_optimize(
            &cfg,
            vec![0.0; 2],
            vec![5.0; 2],
            &[vec![0.9, -0.9]],
            |pop| {
                assert!(pop.iter().all(|v| (-1.0..=1.0).contains(v)));
                pop.chunks_exact(2)
                    .map(|c| if c == [0.9, -0.9] { 0.0 } else { 1.0 })
                    .collect()
            },
            &mut rng,
        );
        assert_eq!(r.best, vec![0.9, -0.9]);
        assert_eq!(r.best_cost, 0.0);
        assert!(r.best_is_seed);
        assert_eq!(r.best_iteration, 0);
    }
}
