//! ResNet's max pool (3 x 3, stride 2, padding 1; padding never wins) over padded
//! channels-last maps, and its backward pass (each output's gradient to its window's first
//! maximum, as PyTorch picks it).

use super::map::Dims;

/// Kernel, stride and padding of the pool.
const K: usize = 3;
const S: usize = 2;
const P: usize = 1;

/// Output (height, width) of the pool for an `h` x `w` input.
pub(crate) fn out_size(h: usize, w: usize) -> (usize, usize) {
    ((h + 2 * P - K) / S + 1, (w + 2 * P - K) / S + 1)
}

/// Input pixels (rows, then columns) of output index `o` along an axis of length `n`.
fn window(o: usize, n: usize) -> std::ops::Range<usize> {
    let lo = (o * S).saturating_sub(P);
    lo..(o * S + K - P).min(n)
}

/// `y = maxpool(x)` into the interior of `y`; with `argmax`, records for every output value
/// the offset in `x` of the input it came from.
pub(crate) fn forward(
    x: &[f32],
    xd: Dims,
    y: &mut [f32],
    yd: Dims,
    mut argmax: Option<&mut [u32]>,
) {
    let c = xd.c;
    let mut best = vec![f32::NEG_INFINITY; c];
    let mut from = vec![0usize; c];
    let mut k = 0;
    for b in 0..yd.n {
        for oy in 0..yd.h {
            for ox in 0..yd.w {
                best.fill(f32::NEG_INFINITY);
                for iy in window(oy, xd.h) {
                    for ix in window(ox, xd.w) {
                        let o = xd.at(b, iy, ix);
                        let src = &x[o..o + c];
                        if argmax.is_some() {
                            let it = best.iter_mut().zip(from.iter_mut()).zip(src);
                            for (ch, ((m, f), &v)) in it.enumerate() {
                                if v > *m {
                                    *m = v;
                                    *f = o + ch;
                                }
                            }
                        } else {
                            best.iter_mut().zip(src).for_each(|(m, &v)| *m = m.max(v));
                        }
                    }
                }
                let o = yd.at(b, oy, ox);
                y[o..o + c].copy_from_slice(&best);
                if let Some(am) = argmax.as_deref_mut() {
                    for (slot, &f) in am[k..k + c].iter_mut().zip(&from) {
                        *slot = f as u32;
                    }
                    k += c;
                }
            }
        }
    }
}

/// Backward of [`forward`]: adds each output's gradient `dy` (dims `yd`) to the input value
/// `argmax` recorded for it, in `dx` (laid out like the pool's input).
pub(crate) fn backward(dy: &[f32], yd: Dims, argmax: &[u32], dx: &mut [f32]) {
    let c = yd.c;
    let mut k = 0;
    for b in 0..yd.n {
        for oy in 0..yd.h {
            for ox in 0..yd.w {
                let o = yd.at(b, oy, ox);
                for (&g, &f) in dy[o..o + c].iter().zip(&argmax[k..k + c]) {
                    dx[f as usize] += g;
                }
                k += c;
            }
        }
    }
}
