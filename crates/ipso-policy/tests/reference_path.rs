//! The reference switch: a policy routed through the burn module predicts the same noise as
//! the fast path (to 1e-5 relative), for per-sample and shared-condition batches.

use ipso_policy::DiffusionPolicy;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[test]
fn reference_path_predicts_what_the_fast_path_predicts() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/maze");
    let fast = DiffusionPolicy::load(std::path::Path::new(dir)).unwrap();
    let slow = fast.clone().with_reference_path(true);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (b, per) = (5, fast.horizon() * fast.action_dim());
    let x: Vec<f32> = (0..b * per).map(|_| rng.random_range(-1.0..1.0)).collect();
    let cond: Vec<f32> = (0..fast.cond_dim())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let conds: Vec<f32> = (0..b).flat_map(|_| cond.iter().copied()).collect();
    let ts = [3.0f32, 50.0, 99.0, 0.0, 10.0];
    let close = |a: &[f32], r: &[f32]| {
        let scale = r.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1.0);
        a.iter().zip(r).all(|(u, v)| (u - v).abs() <= 1e-5 * scale)
    };
    let (a, r) = (
        fast.predict_noise(&x, &ts, &conds),
        slow.predict_noise(&x, &ts, &conds),
    );
    assert!(close(&a, &r));
    let (a, r) = (
        fast.predict_noise_shared(&x, 7.0, &cond),
        slow.predict_noise_shared(&x, 7.0, &cond),
    );
    assert!(close(&a, &r));
    // And the switch really changes the path: the burn module reproduces its own reference.
    assert_eq!(r, fast.predict_noise_reference(&x, &[7.0; 5], &conds));
}
