//! The Adam optimiser (Kingma & Ba, 2015) over an [`Mlp`]'s parameters.

use super::mlp::{Grads, Mlp};

/// Adam (Kingma & Ba) with bias correction, no weight decay.
#[derive(Debug, Clone)]
pub struct Adam {
    /// First-moment estimates.
    m: Grads,
    /// Second-moment estimates.
    v: Grads,
    /// Steps taken.
    t: u32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub eps: f32,
}

impl Adam {
    /// Fresh moments for `mlp`, standard betas.
    pub fn new(mlp: &Mlp) -> Self {
        Self {
            m: Grads::zeros(mlp),
            v: Grads::zeros(mlp),
            t: 0,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }

    /// One update of `mlp` with gradient `g` and learning rate `lr`.
    pub fn step(&mut self, mlp: &mut Mlp, g: &Grads, lr: f32) {
        self.t += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let c1 = 1.0 - b1.powi(self.t as i32);
        let c2 = 1.0 - b2.powi(self.t as i32);
        let eps = self.eps;
        let update = |p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32]| {
            for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
            }
        };
        for l in 0..mlp.weights.len() {
            update(
                &mut mlp.weights[l],
                &g.weights[l],
                &mut self.m.weights[l],
                &mut self.v.weights[l],
            );
            update(
                &mut mlp.biases[l],
                &g.biases[l],
                &mut self.m.biases[l],
                &mut self.v.biases[l],
            );
        }
    }
}
