//! SpatialSoftmax's keypoints (Finn et al., as robomimic and LeRobot define it): per map and
//! keypoint channel, a softmax over the H · W pixels, then the expected pixel coordinate on the
//! `pos_grid` — (x, y) with x = linspace(-1, 1, W)[column], y = linspace(-1, 1, H)[row], pixel
//! index row · W + column — giving (K, 2) values, flattened as [x₀, y₀, x₁, y₁, …]. The 1x1
//! convolution to K channels before it is an ordinary [`super::conv2d::Conv2d`].

/// LeRobot's `pos_grid` buffer for an `h` x `w` map: (h · w, 2) rows (x, y), row-major.
pub(crate) fn pos_grid(h: usize, w: usize) -> Vec<f32> {
    // numpy's linspace: start + i · (stop − start) / (n − 1), the last point exactly `stop`.
    let lin = |n: usize| -> Vec<f64> {
        match n {
            1 => vec![-1.0],
            _ => (0..n)
                .map(|i| {
                    if i == n - 1 {
                        1.0
                    } else {
                        -1.0 + i as f64 * (2.0 / (n - 1) as f64)
                    }
                })
                .collect(),
        }
    };
    let (ys, xs) = (lin(h), lin(w));
    let mut out = Vec::with_capacity(2 * h * w);
    for &y in &ys {
        for &x in &xs {
            out.extend([x as f32, y as f32]);
        }
    }
    out
}

/// Keypoints of one map: `logits` (H · W pixels, K channels, channels-last), `pos` (H · W, 2);
/// writes `out` (2K) and, when given, the softmax `probs` (H · W, K).
pub(crate) fn forward(
    logits: &[f32],
    k: usize,
    pos: &[f32],
    out: &mut [f32],
    probs: Option<&mut [f32]>,
) {
    let hw = logits.len() / k;
    let mut local = Vec::new();
    let p = match probs {
        Some(p) => p,
        None => {
            local.resize(hw * k, 0.0);
            &mut local[..]
        }
    };
    let mut max = vec![f32::NEG_INFINITY; k];
    for px in logits.chunks_exact(k) {
        max.iter_mut().zip(px).for_each(|(m, &v)| *m = m.max(v));
    }
    let mut sum = vec![0.0f32; k];
    for (pp, px) in p.chunks_exact_mut(k).zip(logits.chunks_exact(k)) {
        for ((q, &v), (s, &m)) in pp.iter_mut().zip(px).zip(sum.iter_mut().zip(&max)) {
            *q = (v - m).exp();
            *s += *q;
        }
    }
    out[..2 * k].fill(0.0);
    for (i, pp) in p.chunks_exact_mut(k).enumerate() {
        let (gx, gy) = (pos[2 * i], pos[2 * i + 1]);
        for (j, (q, &s)) in pp.iter_mut().zip(&sum).enumerate() {
            *q /= s;
            out[2 * j] += *q * gx;
            out[2 * j + 1] += *q * gy;
        }
    }
}

/// Backward of [`forward`] for one map: from the softmax `probs` (H · W, K) and ∂L/∂out
/// `dout` (2K), writes ∂L/∂logits into `dlogits` (H · W, K):
/// `p_i (g · pos_i − Σ_j p_j g · pos_j)` with g the keypoint's (∂x, ∂y).
pub(crate) fn backward(probs: &[f32], k: usize, pos: &[f32], dout: &[f32], dlogits: &mut [f32]) {
    // Σ_j p_j g · pos_j = g · (expected position), recomputed from the probabilities.
    let mut mean = vec![0.0f32; k];
    for (i, pp) in probs.chunks_exact(k).enumerate() {
        let (gx, gy) = (pos[2 * i], pos[2 * i + 1]);
        for (j, (m, &q)) in mean.iter_mut().zip(pp).enumerate() {
            *m += q * (dout[2 * j] * gx + dout[2 * j + 1] * gy);
        }
    }
    for (i, (dl, pp)) in dlogits
        .chunks_exact_mut(k)
        .zip(probs.chunks_exact(k))
        .enumerate()
    {
        let (gx, gy) = (pos[2 * i], pos[2 * i + 1]);
        for (j, (d, &q)) in dl.iter_mut().zip(pp).enumerate() {
            *d = q * (dout[2 * j] * gx + dout[2 * j + 1] * gy - mean[j]);
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn grid_matches_lerobot_for_three_by_three() {
        // The fixture's `pool.pos_grid` for a 3 x 3 map.
        let want = [
            -1., -1., 0., -1., 1., -1., -1., 0., 0., 0., 1., 0., -1., 1., 0., 1., 1., 1.,
        ];
        assert_eq!(super::pos_grid(3, 3), want);
    }
}
