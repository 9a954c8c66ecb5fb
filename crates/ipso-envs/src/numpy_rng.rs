//! numpy's legacy `RandomState` (MT19937) for the draws the reference environments make:
//! `randint(low, high)` by masked rejection and `randn()` by polar Box-Muller, bit-exact.

/// Number of 32-bit words in the MT19937 state.
const N: usize = 624;
/// MT19937 middle word offset.
const M: usize = 397;
/// Twist matrix constant.
const MATRIX_A: u32 = 0x9908_b0df;
/// Most significant bit mask.
const UPPER: u32 = 0x8000_0000;
/// Least significant 31 bits mask.
const LOWER: u32 = 0x7fff_ffff;

/// numpy's legacy `np.random.RandomState(seed)` generator, restricted to integer seeds.
#[derive(Clone)]
pub struct RandomState {
    /// Twister state words.
    key: [u32; N],
    /// Next word to temper.
    pos: usize,
    /// Cached second Gaussian from the last Box-Muller pair.
    gauss: Option<f64>,
}

impl std::fmt::Debug for RandomState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RandomState")
            .field("pos", &self.pos)
            .field("gauss", &self.gauss)
            .finish_non_exhaustive()
    }
}

impl RandomState {
    /// Seed as numpy does for an integer seed in `[0, 2^32)` (`init_genrand`).
    pub fn new(seed: u32) -> Self {
        let mut key = [0u32; N];
        let mut s = seed;
        for (i, k) in key.iter_mut().enumerate() {
            *k = s;
            s = 1_812_433_253u32
                .wrapping_mul(s ^ (s >> 30))
                .wrapping_add(i as u32 + 1);
        }
        Self {
            key,
            pos: N,
            gauss: None,
        }
    }

    /// Regenerate the 624 state words.
    fn twist(&mut self) {
        for i in 0..N {
            let y = (self.key[i] & UPPER) | (self.key[(i + 1) % N] & LOWER);
            let mag = if y & 1 == 1 { MATRIX_A } else { 0 };
            self.key[i] = self.key[(i + M) % N] ^ (y >> 1) ^ mag;
        }
        self.pos = 0;
    }

    /// Next raw 32-bit output (tempered), as `genrand_int32`.
    pub fn next_u32(&mut self) -> u32 {
        if self.pos >= N {
            self.twist();
        }
        let mut y = self.key[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^ (y >> 18)
    }

    /// A double in `[0, 1)` with 53 random bits: `((a >> 5) * 2^26 + (b >> 6)) / 2^53`.
    pub fn random_sample(&mut self) -> f64 {
        let a = (self.next_u32() >> 5) as f64;
        let b = (self.next_u32() >> 6) as f64;
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }

    /// `randint(low, high)`: an integer in `[low, high)` by masked rejection sampling on 32-bit
    /// draws (numpy's legacy path for ranges below 2^32). Returns `low` when `high <= low + 1`.
    pub fn randint(&mut self, low: i64, high: i64) -> i64 {
        let range = (high - low - 1).max(0) as u64;
        if range == 0 {
            return low;
        }
        assert!(range <= u32::MAX as u64, "randint range must fit 32 bits");
        let range = range as u32;
        // Smallest all-ones mask covering the range.
        let mut mask = range;
        mask |= mask >> 1;
        mask |= mask >> 2;
        mask |= mask >> 4;
        mask |= mask >> 8;
        mask |= mask >> 16;
        loop {
            let v = self.next_u32() & mask;
            if v <= range {
                return low + v as i64;
            }
        }
    }

    /// `randn()`: a standard normal by the polar Box-Muller method, caching the pair's second
    /// value for the next call exactly as numpy's legacy `gauss` does.
    pub fn randn(&mut self) -> f64 {
        if let Some(g) = self.gauss.take() {
            return g;
        }
        loop {
            let x1 = 2.0 * self.random_sample() - 1.0;
            let x2 = 2.0 * self.random_sample() - 1.0;
            let r2 = x1 * x1 + x2 * x2;
            if r2 < 1.0 && r2 != 0.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.gauss = Some(f * x1);
                return f * x2;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_reference_mt19937_outputs() {
        // The canonical MT19937 check: seed 5489 gives 3499211612 first, and the
        // 10000th output is 4123659995 (C++ std::mt19937 requirement).
        let mut r = RandomState::new(5489);
        assert_eq!(r.next_u32(), 3_499_211_612);
        for _ in 1..9_999 {
            r.next_u32();
        }
        assert_eq!(r.next_u32(), 4_123_659_995);
    }

    #[test]
    fn randint_stays_in_range_and_degenerate_range_returns_low() {
        let mut r = RandomState::new(7);
        for _ in 0..1000 {
            let v = r.randint(50, 450);
            assert!((50..450).contains(&v));
        }
        assert_eq!(r.randint(3, 4), 3);
    }
}
