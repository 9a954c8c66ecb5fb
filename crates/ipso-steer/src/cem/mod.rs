//! The Cross-Entropy Method over flat action sequences: sample a population around a mean,
//! score it, refit the per-dimension Gaussian to the elites (with a floor on the spread),
//! repeat; the first population may include given elite sequences. The sampling noise may be
//! smoothed in time (`smooth`), so that candidates stay trajectory-like. Optionally
//! (`local_std`) the later populations are drawn around each elite instead of around one
//! mean: the elites are carried over and perturbed, so modes of a multi-modal cost are
//! refined apart rather than averaged.

use rand::Rng;
use serde::{Deserialize, Serialize};

mod noise;

use noise::candidate_noise;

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
    /// Half-width r (in time steps) of the moving average applied to each candidate's sampling
    /// noise along time, rescaled to unit variance; 0 (default): white noise, the standard CEM.
    /// Not written when 0, so records of runs made before the option existed still match.
    #[serde(skip_serializing_if = "crate::is_zero")]
    pub smooth: usize,
    /// Elite-centred refinement: after the first population, every iteration re-scores the
    /// elites and fills the rest of the population with copies of them perturbed by noise of
    /// this standard deviation (smoothed like the Gaussian's, `smooth`); the next elites are
    /// the best of both. 0 (default): off, every population is drawn from the refitted
    /// Gaussian. Not written when 0.
    #[serde(skip_serializing_if = "crate::is_zero_f64")]
    pub local_std: f64,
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
            smooth: 0,
            local_std: 0.0,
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
            self.local_std.is_finite() && self.local_std >= 0.0,
            "cem.local_std",
            "must be finite and >= 0 (0: off)",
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
/// from `mean`/`std`; `seeds` are scored as part of the first population. `step_width` is the
/// number of values per time step (the action dimension), used by `cfg.smooth`.
pub fn cem_optimize(
    cfg: &CemConfig,
    step_width: usize,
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
    let clamp = |v: f64| v.clamp(cfg.lower, cfg.upper) as f32;
    // The last iteration's elites (and which are seeds): the Gaussian is fitted to them, and
    // the elite-centred mode carries them into the next population.
    let mut parents: Vec<(Vec<f32>, bool)> = Vec::new();
    for it in 0..cfg.iterations.max(1) {
        let mut pop: Vec<f32> = Vec::with_capacity(cfg.population * d);
        let mut is_seed = Vec::with_capacity(cfg.population);
        if it == 0 {
            for s in seeds.iter().take(cfg.population) {
                pop.extend(s.iter().map(|&v| clamp(v as f64)));
                is_seed.push(true);
            }
        }
        let local = it > 0 && cfg.local_std > 0.0;
        if local {
            for (p, seed) in &parents {
                pop.extend_from_slice(p);
                is_seed.push(*seed);
            }
        }
        let mut child = 0;
        while pop.len() < cfg.population * d {
            let z = candidate_noise(d, step_width, cfg.smooth, rng);
            if local {
                let parent = &parents[child % parents.len()].0;
                pop.extend((0..d).map(|j| clamp(parent[j] as f64 + cfg.local_std * z[j])));
            } else {
                pop.extend((0..d).map(|j| clamp(mean[j] + std[j] * z[j])));
            }
            is_seed.push(false);
            child += 1;
        }
        let costs = score(&pop);
        let mut order: Vec<usize> = (0..costs.len()).collect();
        order.sort_by(|&a, &b| costs[a].total_cmp(&costs[b]));
        if costs[order[0]] < best.0 {
            best = (
                costs[order[0]],
                pop[order[0] * d..(order[0] + 1) * d].to_vec(),
            );
            best_iteration = it;
            best_is_seed = is_seed[order[0]];
        }
        history.push(best.0);
        parents = order[..n_elite.min(order.len())]
            .iter()
            .map(|&e| (pop[e * d..(e + 1) * d].to_vec(), is_seed[e]))
            .collect();
        let elites: Vec<&[f32]> = parents.iter().map(|(p, _)| p.as_slice()).collect();
        (mean, std) = fit_gaussian(&elites, cfg.min_std);
    }
    CemResult {
        best: best.1,
        best_cost: best.0,
        history,
        best_iteration,
        best_is_seed,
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
            1,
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
            2,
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

    /// Two equal wells at ±(0.6, 0.6): the cost of a 2-vector is its squared distance to the
    /// nearer well.
    fn two_wells(pop: &[f32]) -> Vec<f64> {
        pop.chunks_exact(2)
            .map(|c| {
                let d = |w: f32| ((c[0] - w).powi(2) + (c[1] - w).powi(2)) as f64;
                d(0.6).min(d(-0.6))
            })
            .collect()
    }

    #[test]
    fn elite_centred_refinement_stays_in_a_well_where_one_gaussian_sits_between_them() {
        let cfg = CemConfig {
            population: 64,
            elites: 8,
            iterations: 6,
            min_std: 1e-3,
            ..CemConfig::default()
        };
        // Seeds in both wells (slightly off their centres) start the search; the Gaussian is
        // fitted to them, so it straddles both.
        let seeds: Vec<Vec<f32>> = (0..8)
            .map(|k| {
                let w = if k % 2 == 0 { 0.5 } else { -0.5 };
                vec![w + 0.01 * k as f32, w - 0.01 * k as f32]
            })
            .collect();
        let (mean, std) = fit_gaussian(&seeds, cfg.min_std);
        assert!(mean.iter().all(|m| m.abs() < 0.05), "{mean:?}");
        let run = |cfg: &CemConfig| {
            let mut rng = ChaCha8Rng::seed_from_u64(4);
            cem_optimize(
                cfg,
                2,
                mean.clone(),
                std.clone(),
                &seeds,
                two_wells,
                &mut rng,
            )
        };
        let local = run(&CemConfig {
            local_std: 0.05,
            ..cfg.clone()
        });
        // Refining around the elites gets well inside a well (the seeds start 0.1+ away).
        assert!(local.best_cost < 2e-3, "elite-centred: {}", local.best_cost);
        assert!(!local.best_is_seed && local.best_iteration > 0);
        assert!(local.history.windows(2).all(|w| w[1] <= w[0]));
        // The plain Gaussian's later populations are drawn around the mean of both wells.
        let plain = run(&cfg);
        assert!(
            local.best_cost < plain.best_cost,
            "{} vs {}",
            local.best_cost,
            plain.best_cost
        );
    }

    #[test]
    fn elite_centred_refinement_keeps_a_seed_that_cannot_be_improved() {
        // The seed is the exact minimum; perturbed copies are all worse, and the carried-over
        // seed stays the best and is still known to be a seed.
        let cfg = CemConfig {
            population: 16,
            elites: 2,
            iterations: 4,
            local_std: 0.1,
            ..CemConfig::default()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let r = cem_optimize(
            &cfg,
            2,
            vec![0.0; 2],
            vec![0.5; 2],
            &[vec![0.6, 0.6]],
            two_wells,
            &mut rng,
        );
        assert_eq!(r.best, vec![0.6, 0.6]);
        assert!(r.best_is_seed && r.best_iteration == 0);
        let bad = CemConfig {
            local_std: f64::NAN,
            ..cfg
        };
        assert!(bad.validate().unwrap_err().contains("cem.local_std"));
    }
}
