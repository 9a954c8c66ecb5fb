//! The conditioning path: sinusoidal step embedding → step MLP → concat(global_cond) → Mish →
//! every block's FiLM (scale, shift), computed once per distinct (timestep, condition).

use super::act::mish_slice;
use super::unet::FastUnet;

/// Sinusoidal embedding of width `d` (sin half first), in f32 as PyTorch computes it.
pub(crate) fn sinusoidal(t: f32, d: usize, out: &mut [f32]) {
    let half = d / 2;
    let step = (10000f64.ln() / (half - 1) as f64) as f32;
    for i in 0..half {
        let freq = ((i as f32) * -step).exp();
        let arg = t * freq;
        out[i] = (arg as f64).sin() as f32;
        out[half + i] = (arg as f64).cos() as f32;
    }
}

/// Distinct (timestep, condition) pairs of a batch and which one each element uses.
pub(crate) struct Keys {
    /// Index of the first batch element with each distinct pair.
    pub(crate) first: Vec<usize>,
    /// For each batch element, its pair's index in `first`.
    pub(crate) of: Vec<usize>,
}

impl Keys {
    /// Group batch elements with bit-identical timestep and condition.
    pub(crate) fn new(timesteps: &[f32], cond: &[f32], cond_dim: usize) -> Self {
        let row = |b: usize| &cond[b * cond_dim..(b + 1) * cond_dim];
        let same = |a: usize, b: usize| {
            timesteps[a].to_bits() == timesteps[b].to_bits()
                && row(a)
                    .iter()
                    .zip(row(b))
                    .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        let mut first: Vec<usize> = Vec::new();
        let mut of = Vec::with_capacity(timesteps.len());
        let mut last = usize::MAX;
        for b in 0..timesteps.len() {
            // Fast path: the same pair as the previous element; otherwise a short search.
            let hit = if last != usize::MAX && same(first[last], b) {
                Some(last)
            } else {
                first
                    .iter()
                    .rev()
                    .take(32)
                    .position(|&f| same(f, b))
                    .map(|i| first.len() - 1 - i)
            };
            let u = hit.unwrap_or_else(|| {
                first.push(b);
                first.len() - 1
            });
            of.push(u);
            last = u;
        }
        Self { first, of }
    }
}

impl FastUnet {
    /// FiLM rows (one per distinct pair, width = the combined FiLM output) for the pairs
    /// `(timesteps[i], cond[i·cond_dim ..])`.
    pub(crate) fn film_rows(&self, timesteps: &[f32], cond: &[f32]) -> Vec<f32> {
        let n = timesteps.len();
        let d = self.cfg.step_embed_dim;
        let cd = self.cfg.cond_dim;
        let fd = d + cd;
        let mut emb = vec![0.0f32; n * d];
        for (i, &t) in timesteps.iter().enumerate() {
            sinusoidal(t, d, &mut emb[i * d..(i + 1) * d]);
        }
        let offs = |w: usize| (0..n).map(|i| i * w).collect::<Vec<_>>();
        let mut hidden = vec![0.0f32; n * 4 * d];
        self.step1
            .run(&emb, &offs(d), &mut hidden, &offs(4 * d), true);
        mish_slice(&mut hidden);
        let mut full = vec![0.0f32; n * fd];
        let mut fo = offs(fd);
        self.step2.run(&hidden, &offs(4 * d), &mut full, &fo, true);
        for i in 0..n {
            full[i * fd + d..(i + 1) * fd].copy_from_slice(&cond[i * cd..(i + 1) * cd]);
        }
        mish_slice(&mut full);
        let w = self.film.n();
        let mut film = vec![0.0f32; n * w];
        let co = offs(w);
        fo.truncate(n);
        self.film.run(&full, &fo, &mut film, &co, true);
        film
    }
}
