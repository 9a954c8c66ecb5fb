//! Per-trial generators: trial i of run seed S draws from its own ChaCha8 stream, so a trial
//! never depends on how many trials run or in which order.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator of trial `index` for run seed `seed` (independent of other trials).
pub fn trial_rng(seed: u64, index: usize) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index as u64);
    rng
}
