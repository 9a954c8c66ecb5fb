//! Single layers of the encoder on plain (N, H, W, C) channels-last arrays, forward and
//! backward: the same code the encoder runs, behind copies into and out of padded maps. For
//! gradient checks and tests, not for speed.

use super::conv2d::{Conv2d, ConvGrad};
use super::map::Dims;
use super::norm2d::{GroupNorm2d, Post};
use super::resnet::rows_of;
use super::{VisionError, softmax};
use crate::fast::grad_conv::GradScratch;

/// A (N, H, W, C) shape.
pub type Nhwc = [usize; 4];

/// Gradients of a layer: (∂input, ∂weight or ∂γ, ∂bias or ∂β).
pub type LayerGrads = (Vec<f32>, Vec<f32>, Vec<f32>);

fn check_len(what: &'static str, len: usize, need: usize) -> Result<(), VisionError> {
    if len == need {
        return Ok(());
    }
    Err(VisionError::Input {
        what,
        msg: format!("{len} values, expected {need}"),
    })
}

/// Copy a plain (N, H, W, C) array into a padded map with border `p`.
fn pad(x: &[f32], [n, h, w, c]: Nhwc, p: usize) -> (Vec<f32>, Dims) {
    let d = Dims::new(n, h, w, c, p);
    let mut out = d.zeros();
    for b in 0..n {
        for y in 0..h {
            let src = &x[((b * h + y) * w) * c..][..w * c];
            let o = d.at(b, y, 0);
            out[o..o + w * c].copy_from_slice(src);
        }
    }
    (out, d)
}

/// The interior of a padded map as a plain array.
fn unpad(x: &[f32], d: Dims) -> Vec<f32> {
    let mut out = Vec::with_capacity(d.n * d.h * d.w * d.c);
    for b in 0..d.n {
        for o in d.rows(b) {
            out.extend_from_slice(&x[o..o + d.w * d.c]);
        }
    }
    out
}

/// A Conv2d from a torch weight (C_out, C_in, k, k), checked against the input shape.
fn conv(
    xs: Nhwc,
    weight: &[f32],
    [co, ci, k, k2]: [usize; 4],
    bias: Option<&[f32]>,
    stride: usize,
    padding: usize,
) -> Result<Conv2d, VisionError> {
    let bad = |m: String| {
        Err(VisionError::Input {
            what: "conv2d",
            msg: m,
        })
    };
    if k != k2 || ci != xs[3] || stride == 0 || k == 0 {
        return bad(format!(
            "weight ({co}, {ci}, {k}, {k2}) with stride {stride} for input {xs:?}"
        ));
    }
    if xs[1] + 2 * padding < k || xs[2] + 2 * padding < k {
        return bad(format!("kernel {k} larger than the padded input {xs:?}"));
    }
    check_len("weight", weight.len(), co * ci * k * k)?;
    if let Some(b) = bias {
        check_len("bias", b.len(), co)?;
    }
    Ok(Conv2d::new(weight, bias, [co, ci, k], stride, padding))
}

/// `y = conv2d(x)`; returns y and its (N, H', W', C_out) shape.
pub fn conv2d(
    x: &[f32],
    xs: Nhwc,
    weight: &[f32],
    ws: [usize; 4],
    bias: Option<&[f32]>,
    stride: usize,
    padding: usize,
) -> Result<(Vec<f32>, Nhwc), VisionError> {
    check_len("x", x.len(), xs.iter().product())?;
    let cv = conv(xs, weight, ws, bias, stride, padding)?;
    let (xp, xd) = pad(x, xs, padding);
    let yd = cv.out_dims(xd, 0);
    let mut y = yd.zeros();
    cv.forward(&xp, xd, &mut y, yd, false);
    Ok((y, [yd.n, yd.h, yd.w, yd.c]))
}

/// Backward of [`conv2d`] (bias or not) for ∂L/∂y `dy`: (∂x, ∂W torch layout, ∂b).
pub fn conv2d_backward(
    x: &[f32],
    xs: Nhwc,
    weight: &[f32],
    ws: [usize; 4],
    stride: usize,
    padding: usize,
    dy: &[f32],
) -> Result<LayerGrads, VisionError> {
    check_len("x", x.len(), xs.iter().product())?;
    let cv = conv(xs, weight, ws, None, stride, padding)?;
    let (xp, xd) = pad(x, xs, padding);
    let yd = cv.out_dims(xd, 0);
    check_len("dy", dy.len(), yd.len())?;
    let mut g = ConvGrad::zeros(&cv);
    let mut dx = xd.zeros();
    cv.backward(
        &xp,
        xd,
        dy,
        yd,
        &mut g,
        Some(&mut dx),
        &mut GradScratch::default(),
    );
    Ok((unpad(&dx, xd), g.weight(&cv), g.bias()))
}

/// A GroupNorm checked against the input shape.
fn norm(xs: Nhwc, groups: usize, gamma: &[f32], beta: &[f32]) -> Result<GroupNorm2d, VisionError> {
    let c = xs[3];
    if groups == 0 || !c.is_multiple_of(groups) {
        return Err(VisionError::Input {
            what: "groups",
            msg: format!("{groups} groups do not divide {c} channels"),
        });
    }
    check_len("gamma", gamma.len(), c)?;
    check_len("beta", beta.len(), c)?;
    Ok(GroupNorm2d {
        groups,
        gamma: gamma.to_vec(),
        beta: beta.to_vec(),
    })
}

/// `y = gn(x)` per map (ε = 1e-5), then ReLU when `relu`.
pub fn group_norm(
    x: &[f32],
    xs: Nhwc,
    groups: usize,
    gamma: &[f32],
    beta: &[f32],
    relu: bool,
) -> Result<Vec<f32>, VisionError> {
    check_len("x", x.len(), xs.iter().product())?;
    let gn = norm(xs, groups, gamma, beta)?;
    let (mut xp, d) = pad(x, xs, 0);
    for b in 0..d.n {
        let (rows, len) = rows_of(d, b);
        let post = Post {
            residual: None,
            relu,
        };
        gn.apply(&mut xp, &rows, len, post);
    }
    Ok(xp)
}

/// Backward of [`group_norm`] for ∂L/∂y `dy`: (∂x, ∂γ, ∂β).
pub fn group_norm_backward(
    x: &[f32],
    xs: Nhwc,
    groups: usize,
    gamma: &[f32],
    beta: &[f32],
    relu: bool,
    dy: &[f32],
) -> Result<LayerGrads, VisionError> {
    let y = group_norm(x, xs, groups, gamma, beta, relu)?;
    check_len("dy", dy.len(), y.len())?;
    let gn = norm(xs, groups, gamma, beta)?;
    let d = Dims::new(xs[0], xs[1], xs[2], xs[3], 0);
    let (mut dx, mut dg, mut db) = (vec![0.0; x.len()], vec![0.0; xs[3]], vec![0.0; xs[3]]);
    let mut st = vec![0.0; gn.stats_len()];
    for b in 0..d.n {
        let (rows, len) = rows_of(d, b);
        gn.stats(x, &rows, len, &mut st);
        let io = (x, &y[..], dy);
        gn.backward(io, &rows, len, &st, relu, (&mut dg, &mut db), &mut dx, None);
    }
    Ok((dx, dg, db))
}

/// SpatialSoftmax keypoints of (N, H, W, K) logits on `pos` (H · W, 2): (N, 2K).
pub fn spatial_softmax(x: &[f32], xs: Nhwc, pos: &[f32]) -> Result<Vec<f32>, VisionError> {
    let [n, h, w, k] = xs;
    check_len("x", x.len(), n * h * w * k)?;
    check_len("pos", pos.len(), 2 * h * w)?;
    let mut out = vec![0.0; n * 2 * k];
    for (lg, o) in x.chunks_exact(h * w * k).zip(out.chunks_exact_mut(2 * k)) {
        softmax::forward(lg, k, pos, o, None);
    }
    Ok(out)
}

/// Backward of [`spatial_softmax`] for ∂L/∂y `dy` (N, 2K): ∂x.
pub fn spatial_softmax_backward(
    x: &[f32],
    xs: Nhwc,
    pos: &[f32],
    dy: &[f32],
) -> Result<Vec<f32>, VisionError> {
    let [n, h, w, k] = xs;
    check_len("x", x.len(), n * h * w * k)?;
    check_len("pos", pos.len(), 2 * h * w)?;
    check_len("dy", dy.len(), n * 2 * k)?;
    let (hw, mut dx) = (h * w, vec![0.0; x.len()]);
    let mut p = vec![0.0; hw * k];
    let mut kp = vec![0.0; 2 * k];
    for ((lg, d), g) in x
        .chunks_exact(hw * k)
        .zip(dx.chunks_exact_mut(hw * k))
        .zip(dy.chunks_exact(2 * k))
    {
        softmax::forward(lg, k, pos, &mut kp, Some(&mut p));
        softmax::backward(&p, k, pos, g, d);
    }
    Ok(dx)
}

/// LeRobot's `pos_grid` for an `h` x `w` map: (h · w, 2) rows (x, y).
pub fn pos_grid(h: usize, w: usize) -> Vec<f32> {
    softmax::pos_grid(h, w)
}
