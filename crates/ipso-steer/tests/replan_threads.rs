//! A replan's result does not depend on the thread count: on recorded maze and PushT states,
//! IPSO's decision (the executed actions, the considered sequences, whether it planned) is
//! bit-identical on 1 and 2 threads; and the policy draws made in two batches equal one batch.

mod common;

use common::recorded::{decide, ipso, states};
use ipso_steer::controller::Decision;

fn on_threads(threads: usize, f: impl FnOnce() -> Decision + Send) -> Decision {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn replans_are_bit_identical_on_one_and_two_threads() {
    for task in ["maze", "pusht"] {
        for (i, s) in states(task, 2).iter().enumerate() {
            let run = || decide(ipso(task, s, |_| {}).as_mut(), s, i as u64);
            let one = on_threads(1, run);
            let two = on_threads(2, run);
            assert!(one.planned, "{task} state {i} plans");
            assert_eq!(one.planned, two.planned);
            assert_eq!(bits(&one.actions), bits(&two.actions), "{task} state {i}");
            assert_eq!(one.samples.len(), two.samples.len());
            for (a, b) in one.samples.iter().zip(&two.samples) {
                assert_eq!(bits(a), bits(b), "{task} state {i}");
            }
        }
    }
}

#[test]
fn one_draw_then_the_rest_equals_one_batch_of_draws() {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    // IPSO draws the checked sequence alone and the others only when it plans: the same
    // generator then gives the same sequences, bit for bit, as one batch of all of them.
    for task in ["maze", "pusht"] {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/");
        let policy =
            ipso_policy::DiffusionPolicy::load(&std::path::Path::new(dir).join(task)).unwrap();
        for (i, s) in states(task, 2).iter().enumerate() {
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            let batch = policy.sample(&s.obs_history, 8, &mut rng).unwrap();
            let mut rng = ChaCha8Rng::seed_from_u64(i as u64);
            let mut split = policy.sample(&s.obs_history, 1, &mut rng).unwrap();
            split.extend(policy.sample(&s.obs_history, 7, &mut rng).unwrap());
            assert_eq!(bits(&batch), bits(&split), "{task} state {i}");
            // When IPSO does not plan it skips the other draws' noise: the generator must end
            // where the full batch leaves it, or every later step of the trial changes.
            let mut full = ChaCha8Rng::seed_from_u64(i as u64);
            policy.sample(&s.obs_history, 8, &mut full).unwrap();
            let mut lazy = ChaCha8Rng::seed_from_u64(i as u64);
            policy.sample(&s.obs_history, 1, &mut lazy).unwrap();
            assert!(policy.draws_split());
            policy.skip_draws(7, &mut lazy);
            assert_eq!(
                rand::Rng::random::<u64>(&mut full),
                rand::Rng::random::<u64>(&mut lazy),
                "{task} state {i}: the generator after a skip"
            );
        }
    }
}
