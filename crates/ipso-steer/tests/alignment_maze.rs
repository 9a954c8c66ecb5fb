//! C_π on the shipped maze policy: its own samples score clearly lower than random sequences
//! and than reversed samples (same speeds, wrong direction and order).

use ipso_policy::DiffusionPolicy;
use ipso_steer::alignment::{AlignmentConfig, alignment_cost};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn policy() -> DiffusionPolicy {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    DiffusionPolicy::load(std::path::Path::new(dir)).expect("the shipped maze policy loads")
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn own_samples_are_more_plausible_than_random_or_reversed() {
    let p = policy();
    let (h, a) = (p.horizon(), p.action_dim());
    // Agent in the top-left corridor of the large maze, goal at the far right.
    let obs = [1.0f32, 1.0, 7.0, 10.0, 1.0, 1.0, 7.0, 10.0];
    let cond = p.normalize_obs(&obs).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let own = p.sample_normalized(&cond, 32, &mut rng);
    let random: Vec<f32> = (0..own.len())
        .map(|_| rng.random_range(-1.0f32..1.0))
        .collect();
    let mut reversed = Vec::with_capacity(own.len());
    for seq in own.chunks_exact(h * a) {
        let mut raw = seq.to_vec();
        p.unnormalize_actions(&mut raw);
        let mut rev: Vec<f32> = raw
            .chunks_exact(a)
            .rev()
            .flat_map(|s| s.iter().map(|v| -v))
            .collect();
        p.normalize_actions(&mut rev);
        reversed.extend(rev);
    }
    // K = 4 draws per candidate; common noise within each evaluation.
    let mut table = Vec::new();
    for level in [0.01, 0.05, 0.1] {
        let cfg = AlignmentConfig {
            noise_level: level,
            draws: 4,
            ..AlignmentConfig::default()
        };
        let mut f = |x: &[f32]| mean(&alignment_cost(&p, &cond, x, &cfg, &mut rng));
        let row = (level, f(&own), f(&reversed), f(&random));
        println!(
            "t={}: own {:.4} reversed {:.4} random {:.4}",
            row.0, row.1, row.2, row.3
        );
        table.push(row);
    }
    for &(level, c_own, c_rev, c_random) in &table {
        assert!(
            c_own * 2.0 < c_random,
            "t={level}: own {c_own} vs random {c_random}"
        );
        assert!(c_own < c_rev, "t={level}: own {c_own} vs reversed {c_rev}");
    }
    // At the default t = 0.01 the reversed sequences score only a few percent worse with this
    // policy (measured: 0.135 vs 0.143); the margin grows with the noise level.
    let (_, c_own, c_rev, _) = table[2];
    assert!(
        c_own * 1.2 < c_rev,
        "t=0.1: own {c_own} vs reversed {c_rev}"
    );
}

#[test]
fn projecting_sequences_through_the_policy_makes_them_plausible() {
    let p = policy();
    let (h, a) = (p.horizon(), p.action_dim());
    let obs = [3.0f32, 4.0, 7.0, 10.0, 3.0, 4.0, 7.0, 10.0];
    let cond = p.normalize_obs(&obs).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let n = 16;
    let random: Vec<f32> = (0..n * h * a)
        .map(|_| rng.random_range(-0.6f32..0.6))
        .collect();
    // A tiny level barely moves a sequence: one small noise draw, one step back.
    let near = p.denoise_from_level(&random, &cond, 0.01, &mut rng);
    let moved = near
        .iter()
        .zip(&random)
        .map(|(x, y)| (x - y).abs() as f64)
        .sum::<f64>()
        / random.len() as f64;
    assert!(
        moved < 0.1,
        "level 0.01 moved entries by {moved} on average"
    );
    // From half the schedule the policy rebuilds the sequences: C_π drops far below the
    // random sequences' and near its own samples'.
    let projected = p.denoise_from_level(&random, &cond, 0.5, &mut rng);
    let cfg = AlignmentConfig {
        draws: 4,
        ..AlignmentConfig::default()
    };
    let own = p.sample_normalized(&cond, n, &mut rng);
    let mut f = |x: &[f32]| mean(&alignment_cost(&p, &cond, x, &cfg, &mut rng));
    let (c_random, c_projected, c_own) = (f(&random), f(&projected), f(&own));
    println!("C_pi: random {c_random:.4} projected {c_projected:.4} own {c_own:.4}");
    assert!(c_projected * 2.0 < c_random, "{c_projected} vs {c_random}");
    assert!(c_projected < c_own * 1.5, "{c_projected} vs own {c_own}");
}
