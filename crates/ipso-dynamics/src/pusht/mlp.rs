//! A plain multilayer perceptron in f32: SiLU hidden layers, linear output, hand-written
//! forward and backward passes over row-major minibatches (kernels in [`super::kernels`];
//! the optimiser in [`super::adam`]).
//!
//! Weights of layer l are stored input-major, `(in, out)` row-major, so the forward pass is a
//! sequence of contiguous row updates. Gradients are computed over fixed 64-row chunks in
//! parallel and summed in chunk order, so results do not depend on the thread count.

use super::kernels::{affine, mat_acc, outer_acc, sigmoid};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// Rows per parallel gradient chunk (fixed, for reproducibility).
const CHUNK: usize = 64;

/// A multilayer perceptron: `sizes[0]` inputs, `sizes[last]` outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Layer widths, input first.
    pub sizes: Vec<usize>,
    /// Per layer, `(in, out)` row-major weights.
    pub weights: Vec<Vec<f32>>,
    /// Per layer, `out` biases.
    pub biases: Vec<Vec<f32>>,
}

/// Gradients with the same layout as an [`Mlp`]'s parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Grads {
    /// Weight gradients per layer.
    pub weights: Vec<Vec<f32>>,
    /// Bias gradients per layer.
    pub biases: Vec<Vec<f32>>,
}

impl Grads {
    /// Zero gradients shaped like `mlp`.
    pub fn zeros(mlp: &Mlp) -> Self {
        Self {
            weights: mlp.weights.iter().map(|w| vec![0.0; w.len()]).collect(),
            biases: mlp.biases.iter().map(|b| vec![0.0; b.len()]).collect(),
        }
    }

    /// Add `other` into `self`.
    pub fn add(&mut self, other: &Grads) {
        for (a, b) in self.weights.iter_mut().zip(&other.weights) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
        for (a, b) in self.biases.iter_mut().zip(&other.biases) {
            a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        }
    }

    /// Multiply every gradient by `s`.
    pub fn scale(&mut self, s: f32) {
        for v in self.weights.iter_mut().chain(self.biases.iter_mut()) {
            v.iter_mut().for_each(|x| *x *= s);
        }
    }
}

impl Mlp {
    /// Seeded initialisation: weights ~ N(0, 1/in) (LeCun), biases 0.
    pub fn new(sizes: &[usize], seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut weights = Vec::new();
        let mut biases = Vec::new();
        for w in sizes.windows(2) {
            let n = Normal::new(0.0f32, (1.0 / w[0] as f32).sqrt()).expect("positive std");
            weights.push((0..w[0] * w[1]).map(|_| n.sample(&mut rng)).collect());
            biases.push(vec![0.0; w[1]]);
        }
        Self {
            sizes: sizes.to_vec(),
            weights,
            biases,
        }
    }

    /// Input width.
    pub fn input_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn output_dim(&self) -> usize {
        *self.sizes.last().expect("at least one layer")
    }

    /// Number of parameters.
    pub fn num_params(&self) -> usize {
        self.weights.iter().chain(&self.biases).map(Vec::len).sum()
    }

    /// Outputs for a batch of rows `x` (rows × input_dim), row-major.
    pub fn forward(&self, x: &[f32]) -> Vec<f32> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.forward_avx2(x) };
        }
        self.forward_impl(x)
    }

    /// [`Mlp::forward`] compiled for AVX2 (same IEEE operations, wider registers).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn forward_avx2(&self, x: &[f32]) -> Vec<f32> {
        self.forward_impl(x)
    }

    /// The forward pass.
    #[inline(always)]
    fn forward_impl(&self, x: &[f32]) -> Vec<f32> {
        let layers = self.weights.len();
        let mut h = x.to_vec();
        let mut z = Vec::new();
        for l in 0..layers {
            affine(&h, &self.weights[l], &self.biases[l], self.sizes[l], &mut z);
            if l + 1 < layers {
                z.iter_mut().for_each(|v| *v *= sigmoid(*v));
            }
            std::mem::swap(&mut h, &mut z);
        }
        h
    }

    /// Sum of squared errors of one chunk and its (unscaled) gradient; `wt` holds each
    /// layer's weights transposed, (out, in).
    fn chunk_grad(&self, wt: &[Vec<f32>], x: &[f32], y: &[f32]) -> (f64, Grads) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.chunk_grad_avx2(wt, x, y) };
        }
        self.chunk_grad_impl(wt, x, y)
    }

    /// [`Mlp::chunk_grad`] compiled for AVX2 (same IEEE operations, wider registers).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn chunk_grad_avx2(&self, wt: &[Vec<f32>], x: &[f32], y: &[f32]) -> (f64, Grads) {
        self.chunk_grad_impl(wt, x, y)
    }

    /// The forward and backward pass of one chunk.
    #[inline(always)]
    fn chunk_grad_impl(&self, wt: &[Vec<f32>], x: &[f32], y: &[f32]) -> (f64, Grads) {
        let layers = self.weights.len();
        // Forward, keeping each layer's input and pre-activation.
        let mut inputs = vec![x.to_vec()];
        let mut pre = Vec::with_capacity(layers);
        for l in 0..layers {
            let mut z = Vec::new();
            affine(
                &inputs[l],
                &self.weights[l],
                &self.biases[l],
                self.sizes[l],
                &mut z,
            );
            if l + 1 < layers {
                inputs.push(z.iter().map(|v| v * sigmoid(*v)).collect());
            }
            pre.push(z);
        }
        let out = pre.last().expect("one layer");
        let mut sse = 0.0f64;
        // d(SSE)/d(out) = 2 (out − y).
        let mut dz: Vec<f32> = out
            .iter()
            .zip(y)
            .map(|(o, t)| {
                let d = o - t;
                sse += (d * d) as f64;
                2.0 * d
            })
            .collect();
        let mut g = Grads::zeros(self);
        for l in (0..layers).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let xin = &inputs[l];
            outer_acc(&mut g.weights[l], xin, n_in, &dz, n_out);
            for dr in dz.chunks_exact(n_out) {
                for (gb, dv) in g.biases[l].iter_mut().zip(dr) {
                    *gb += dv;
                }
            }
            if l == 0 {
                break;
            }
            // Back through the weights (rows of Wᵀ, contiguous), then through SiLU below.
            let w = &wt[l];
            let zb = &pre[l - 1];
            let mut dprev = vec![0.0f32; zb.len()];
            mat_acc(&dz, n_out, w, n_in, &mut dprev);
            for (dp, zv) in dprev.iter_mut().zip(zb) {
                let sg = sigmoid(*zv);
                *dp *= sg * (1.0 + zv * (1.0 - sg));
            }
            dz = dprev;
        }
        (sse, g)
    }

    /// Mean squared error over a batch (rows × output_dim targets `y`) and its gradient.
    pub fn loss_and_grad(&self, x: &[f32], y: &[f32]) -> (f64, Grads) {
        let (n_in, n_out) = (self.input_dim(), self.output_dim());
        let rows = x.len() / n_in;
        let wt: Vec<Vec<f32>> = self
            .weights
            .iter()
            .enumerate()
            .map(|(l, w)| {
                let (i, o) = (self.sizes[l], self.sizes[l + 1]);
                let mut t = vec![0.0f32; i * o];
                for a in 0..i {
                    for b in 0..o {
                        t[b * i + a] = w[a * o + b];
                    }
                }
                t
            })
            .collect();
        let parts: Vec<(f64, Grads)> = x
            .par_chunks(CHUNK * n_in)
            .zip(y.par_chunks(CHUNK * n_out))
            .map(|(xc, yc)| self.chunk_grad(&wt, xc, yc))
            .collect();
        let mut total = Grads::zeros(self);
        let mut sse = 0.0;
        for (s, g) in &parts {
            sse += s;
            total.add(g);
        }
        let denom = (rows * n_out).max(1) as f64;
        total.scale((1.0 / denom) as f32);
        (sse / denom, total)
    }

    /// True when every parameter is finite.
    pub fn is_finite(&self) -> bool {
        self.weights
            .iter()
            .chain(&self.biases)
            .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::adam::Adam;
    use rand::Rng;

    fn batch(rows: usize, n_in: usize, n_out: usize, seed: u64) -> (Vec<f32>, Vec<f32>) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let x = (0..rows * n_in)
            .map(|_| rng.random_range(-1.5..1.5))
            .collect();
        let y = (0..rows * n_out)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        (x, y)
    }

    fn param_mut(m: &mut Mlp, l: usize, kind: usize, i: usize) -> &mut f32 {
        if kind == 0 {
            &mut m.weights[l][i]
        } else {
            &mut m.biases[l][i]
        }
    }

    /// Central differences in f64 would need an f64 network; instead use a step large enough
    /// for f32 and compare with a relative tolerance that a wrong gradient cannot meet.
    #[test]
    fn backward_matches_central_differences() {
        let mut mlp = Mlp::new(&[5, 7, 6, 3], 1);
        // Non-zero biases so their gradients are exercised away from the init.
        for b in mlp.biases.iter_mut() {
            b.iter_mut()
                .enumerate()
                .for_each(|(i, v)| *v = 0.1 * i as f32 - 0.2);
        }
        // 70 rows: two gradient chunks, the second partial.
        let (x, y) = batch(70, 5, 3, 2);
        let (_, g) = mlp.loss_and_grad(&x, &y);
        let loss = |m: &Mlp| m.loss_and_grad(&x, &y).0;
        let h = 1e-2f32;
        let mut checked = 0;
        let mut worst = 0.0f64;
        for l in 0..mlp.weights.len() {
            for kind in 0..2 {
                let n = if kind == 0 {
                    mlp.weights[l].len()
                } else {
                    mlp.biases[l].len()
                };
                for i in 0..n {
                    let mut plus = mlp.clone();
                    let mut minus = mlp.clone();
                    *param_mut(&mut plus, l, kind, i) += h;
                    *param_mut(&mut minus, l, kind, i) -= h;
                    let num = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
                    let ana = if kind == 0 {
                        g.weights[l][i]
                    } else {
                        g.biases[l][i]
                    } as f64;
                    let err = (num - ana).abs() / (num.abs() + ana.abs()).max(1e-3);
                    worst = worst.max(err);
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, mlp.num_params());
        assert!(worst < 2e-2, "worst relative gradient error {worst}");
        // The check is sensitive: a gradient off by 10% in one entry is caught.
        let mut wrong = g.clone();
        wrong.weights[1][3] *= 1.1;
        let mut plus = mlp.clone();
        let mut minus = mlp.clone();
        plus.weights[1][3] += h;
        minus.weights[1][3] -= h;
        let num = (loss(&plus) - loss(&minus)) / (2.0 * h as f64);
        let ana = wrong.weights[1][3] as f64;
        assert!((num - ana).abs() / (num.abs() + ana.abs()) > 2e-2);
    }

    #[test]
    fn forward_agrees_with_the_training_pass_and_adam_fits() {
        let mut mlp = Mlp::new(&[4, 32, 32, 2], 3);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let x: Vec<f32> = (0..256 * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
        let y: Vec<f32> = x
            .chunks_exact(4)
            .flat_map(|r| [r[0] * r[1] + r[2], (r[3] * 2.0).sin()])
            .collect();
        let out = mlp.forward(&x);
        let mse: f64 = out
            .iter()
            .zip(&y)
            .map(|(a, b)| ((a - b) * (a - b)) as f64)
            .sum::<f64>()
            / y.len() as f64;
        let (l0, _) = mlp.loss_and_grad(&x, &y);
        assert!((mse - l0).abs() < 1e-6 * l0.max(1.0));
        let mut adam = Adam::new(&mlp);
        for _ in 0..500 {
            let (_, g) = mlp.loss_and_grad(&x, &y);
            adam.step(&mut mlp, &g, 3e-3);
        }
        let (l1, _) = mlp.loss_and_grad(&x, &y);
        assert!(l1 < 0.05 * l0, "Adam did not fit: {l0} -> {l1}");
        // Same seed, same network.
        assert_eq!(Mlp::new(&[4, 32, 2], 9), Mlp::new(&[4, 32, 2], 9));
        assert_ne!(Mlp::new(&[4, 32, 2], 9), Mlp::new(&[4, 32, 2], 10));
    }
}
