//! A replan's result does not depend on the thread count: on recorded maze and PushT states,
//! IPSO's decision (the executed actions, the considered sequences, whether it planned) is
//! bit-identical on 1 and 2 threads.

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
