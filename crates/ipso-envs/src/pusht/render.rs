//! Rendering like the reference: a 512 x 512 canvas painted as pygame paints it (goal T,
//! block with its 4 px outline, agent disc, walls), sampled on pixel indices, and the 96 x 96
//! policy image by OpenCV's bilinear `resize` (11-bit fixed-point weights) of that canvas.
//!
//! Only the canvas pixels the bilinear filter reads are painted for the policy image (two per
//! output pixel and axis), so an image observation costs a few tens of microseconds.

use super::obstacle::Obstacle;
use super::params::PushTParams;
use super::shape::{P2, Pose};

/// Background (white).
pub const WHITE: [u8; 3] = [255, 255, 255];
/// Goal T (pygame "LightGreen").
pub const GOAL: [u8; 3] = [144, 238, 144];
/// Block fill (1.2 x "LightSlateGray").
pub const BLOCK_FILL: [u8; 3] = [143, 163, 184];
/// Block outline ("LightSlateGray").
pub const BLOCK_EDGE: [u8; 3] = [119, 136, 153];
/// Agent disc ("RoyalBlue").
pub const AGENT: [u8; 3] = [65, 105, 225];
/// Agent inner disc (1.2 x "RoyalBlue").
pub const AGENT_INNER: [u8; 3] = [78, 126, 255];
/// Walls ("LightGray").
pub const WALL: [u8; 3] = [211, 211, 211];
/// Obstacles in visualisation frames.
pub const OBSTACLE: [u8; 3] = [220, 30, 30];
/// Action marker in visualisation frames.
pub const MARKER: [u8; 3] = [255, 0, 0];
/// Half width of the block outline and radius of the walls' stroke, px.
const STROKE: f64 = 2.0;
/// Radius of the agent's inner disc below its radius, px.
const INNER_INSET: f64 = 4.0;

/// What a renderer needs of a PushT state.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// Task parameters (world size, radii, walls).
    pub params: &'a PushTParams,
    /// Agent position.
    pub agent: P2,
    /// Block pose.
    pub block: Pose,
    /// Goal pose.
    pub goal: Pose,
    /// Obstacles (drawn only in visualisation frames).
    pub obstacles: &'a [Obstacle],
    /// Last action (drawn only in visualisation frames).
    pub action: Option<P2>,
}

/// Pixel samples on a sorted grid of canvas coordinates, painted shape by shape.
struct Canvas {
    /// Sample x coordinates (sorted).
    xs: Vec<f64>,
    /// Sample y coordinates (sorted).
    ys: Vec<f64>,
    /// Colours, row-major over (ys, xs).
    pix: Vec<[u8; 3]>,
}

/// Round as pygame's `to_pygame` does (Python's round, half to even).
fn pg_round(v: f64) -> f64 {
    v.round_ties_even()
}

impl Canvas {
    /// A white canvas sampling the given coordinates.
    fn new(xs: Vec<f64>, ys: Vec<f64>) -> Self {
        let pix = vec![WHITE; xs.len() * ys.len()];
        Self { xs, ys, pix }
    }

    /// Index range of samples within [lo, hi].
    fn range(v: &[f64], lo: f64, hi: f64) -> std::ops::Range<usize> {
        let a = v.partition_point(|&x| x < lo);
        let b = v.partition_point(|&x| x <= hi);
        a..b.max(a)
    }

    /// Paint every sample in the bounding box where `inside` holds.
    fn paint(&mut self, bb: [f64; 4], color: [u8; 3], inside: impl Fn(f64, f64) -> bool) {
        let xr = Self::range(&self.xs, bb[0], bb[2]);
        let yr = Self::range(&self.ys, bb[1], bb[3]);
        let w = self.xs.len();
        for j in yr {
            let y = self.ys[j];
            for i in xr.clone() {
                if inside(self.xs[i], y) {
                    self.pix[j * w + i] = color;
                }
            }
        }
    }

    /// Filled convex polygon with vertices rounded to pixels (edges inclusive).
    fn polygon(&mut self, pts: &[P2; 4], color: [u8; 3]) {
        let p = pts.map(|q| [pg_round(q[0]), pg_round(q[1])]);
        let bb = bbox(&p, 0.0);
        let area2: f64 = (0..4)
            .map(|i| p[i][0] * p[(i + 1) % 4][1] - p[(i + 1) % 4][0] * p[i][1])
            .sum();
        let s = if area2 >= 0.0 { 1.0 } else { -1.0 };
        self.paint(bb, color, |x, y| {
            (0..4).all(|i| {
                let a = p[i];
                let b = p[(i + 1) % 4];
                s * ((b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0])) >= -1e-9
            })
        });
    }

    /// Segment of half width `r` with round caps (pygame's fat segment), endpoints rounded.
    fn capsule(&mut self, a: P2, b: P2, r: f64, color: [u8; 3]) {
        let a = [pg_round(a[0]), pg_round(a[1])];
        let b = [pg_round(b[0]), pg_round(b[1])];
        let bb = bbox(&[a, b], r);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len2 = dx * dx + dy * dy;
        self.paint(bb, color, |x, y| {
            let t = if len2 > 0.0 {
                (((x - a[0]) * dx + (y - a[1]) * dy) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (qx, qy) = (a[0] + t * dx - x, a[1] + t * dy - y);
            qx * qx + qy * qy <= r * r
        });
    }

    /// Filled disc, centre and radius rounded to pixels as pygame's `draw.circle`.
    fn disc(&mut self, c: P2, r: f64, color: [u8; 3]) {
        let c = [pg_round(c[0]), pg_round(c[1])];
        let r = pg_round(r);
        self.paint([c[0] - r, c[1] - r, c[0] + r, c[1] + r], color, |x, y| {
            (x - c[0]).powi(2) + (y - c[1]).powi(2) <= r * r
        });
    }

    /// A T: each box filled, then outlined, box by box (the reference's paint order).
    fn tee(&mut self, pose: &Pose) {
        for b in pose.t_boxes() {
            self.polygon(&b, BLOCK_FILL);
            for i in 0..4 {
                self.capsule(b[i], b[(i + 1) % 4], STROKE, BLOCK_EDGE);
            }
        }
    }

    /// Paint the scene in the reference's order: goal, agent, block, walls.
    fn scene(&mut self, s: &Scene<'_>) {
        for b in s.goal.t_boxes() {
            self.polygon(&b, GOAL);
        }
        let r = s.params.agent_radius;
        self.disc(s.agent, r, AGENT);
        self.disc(s.agent, r - INNER_INSET, AGENT_INNER);
        self.tee(&s.block);
        for w in &s.params.walls {
            self.capsule([w[0], w[1]], [w[2], w[3]], s.params.wall_radius, WALL);
        }
    }
}

/// Bounding box [x0, y0, x1, y1] of points, grown by `pad`.
fn bbox(p: &[P2], pad: f64) -> [f64; 4] {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for q in p {
        b[0] = b[0].min(q[0]);
        b[1] = b[1].min(q[1]);
        b[2] = b[2].max(q[0]);
        b[3] = b[3].max(q[1]);
    }
    [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad]
}

/// OpenCV INTER_LINEAR taps for one axis: source index and 11-bit weight of the left tap.
fn linear_taps(src: usize, dst: usize) -> Vec<(usize, i32)> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|d| {
            let f = ((d as f64 + 0.5) * scale - 0.5) as f32;
            let mut s = f.floor() as i64;
            let mut frac = f - s as f32;
            if s < 0 {
                s = 0;
                frac = 0.0;
            }
            if s >= src as i64 - 1 {
                s = src as i64 - 2;
                frac = 1.0;
            }
            let w1 = (frac * 2048.0).round() as i32;
            (s as usize, 2048 - w1)
        })
        .collect()
}

/// The `size` x `size` RGB image (row-major HWC) the policy sees: the canvas resized as
/// `cv2.resize(img, (size, size))` does. Obstacles and the action marker are not drawn.
pub fn render_image(s: &Scene<'_>, size: usize) -> Vec<u8> {
    let src = s.params.world_size as usize;
    let taps = linear_taps(src, size);
    // The canvas coordinates the filter reads, and where each tap lands in them.
    let mut coords: Vec<usize> = taps.iter().flat_map(|&(i, _)| [i, i + 1]).collect();
    coords.sort_unstable();
    coords.dedup();
    let pos = |i: usize| coords.binary_search(&i).unwrap_or(0);
    // Per output index: grid positions of the two taps and the left tap's weight.
    let idx: Vec<(usize, usize, i32)> =
        taps.iter().map(|&(i, w)| (pos(i), pos(i + 1), w)).collect();
    let grid: Vec<f64> = coords.iter().map(|&c| c as f64).collect();
    let mut canvas = Canvas::new(grid.clone(), grid);
    canvas.scene(s);
    let n = coords.len();
    let pix = &canvas.pix;
    let mut out = vec![0u8; size * size * 3];
    for (dy, &(y0, y1, wy0)) in idx.iter().enumerate() {
        let (r0, r1) = (y0 * n, y1 * n);
        let wy1 = 2048 - wy0;
        for (dx, &(c0, c1, wx0)) in idx.iter().enumerate() {
            let wx1 = 2048 - wx0;
            let o = &mut out[(dy * size + dx) * 3..(dy * size + dx) * 3 + 3];
            for (ch, v) in o.iter_mut().enumerate() {
                let h0 = pix[r0 + c0][ch] as i32 * wx0 + pix[r0 + c1][ch] as i32 * wx1;
                let h1 = pix[r1 + c0][ch] as i32 * wx0 + pix[r1 + c1][ch] as i32 * wx1;
                let acc = (h0 as i64 * wy0 as i64 + h1 as i64 * wy1 as i64 + (1 << 21)) >> 22;
                *v = acc.clamp(0, 255) as u8;
            }
        }
    }
    out
}

/// The policy image as CHW floats in [0, 1].
pub fn render_image_chw(s: &Scene<'_>, size: usize) -> Vec<f32> {
    let hwc = render_image(s, size);
    let mut out = vec![0f32; hwc.len()];
    let plane = size * size;
    for (i, px) in hwc.chunks_exact(3).enumerate() {
        for ch in 0..3 {
            out[ch * plane + i] = px[ch] as f32 / 255.0;
        }
    }
    out
}

/// The full-size visualisation frame (RGB, row-major HWC): the scene plus obstacles (red,
/// on top) and the last action as a cross.
pub fn render_frame(s: &Scene<'_>) -> Vec<u8> {
    let n = s.params.world_size as usize;
    let grid: Vec<f64> = (0..n).map(|i| i as f64).collect();
    let mut c = Canvas::new(grid.clone(), grid);
    c.scene(s);
    for o in s.obstacles {
        c.disc(o.center, o.radius, OBSTACLE);
    }
    if let Some(a) = s.action {
        let k = 8.0 / 96.0 * n as f64 / 2.0;
        c.capsule([a[0] - k, a[1]], [a[0] + k, a[1]], 1.0, MARKER);
        c.capsule([a[0], a[1] - k], [a[0], a[1] + k], 1.0, MARKER);
    }
    c.pix.iter().flat_map(|p| p.iter().copied()).collect()
}
