//! Anti-aliased raster drawing for maze pictures: a float RGB canvas in cell coordinates,
//! filled cells, grid lines, polylines drawn as one shape, discs and rings (coverage from
//! signed distances, blended once per shape).

use super::layout::{MazeLayout, Point};
use super::render::{LineStyle, Rgb};

/// A float RGB canvas with anti-aliased shape drawing; coordinates in cells.
pub(crate) struct Canvas {
    w: usize,
    h: usize,
    px: f64,
    rgb: Vec<[f32; 3]>,
    cover: Vec<f32>,
}

impl Canvas {
    pub(crate) fn new(w: usize, h: usize, px: f64) -> Self {
        Self {
            w,
            h,
            px,
            rgb: vec![[1.0; 3]; w * h],
            cover: vec![0.0; w * h],
        }
    }

    /// Pixel coordinates (x, y) of a maze point (row, col).
    pub(crate) fn to_px(&self, p: Point) -> (f64, f64) {
        ((p[1] + 0.5) * self.px, (p[0] + 0.5) * self.px)
    }

    pub(crate) fn fill_cell(&mut self, r: usize, c: usize, color: Rgb) {
        let px = self.px as usize;
        let col = to_f(color);
        for y in r * px..(r + 1) * px {
            self.rgb[y * self.w + c * px..y * self.w + (c + 1) * px].fill(col);
        }
    }

    /// One-pixel lines on the borders between two free cells.
    pub(crate) fn grid_lines(&mut self, layout: &MazeLayout, color: Rgb) {
        let px = self.px as usize;
        let col = to_f(color);
        for r in 0..layout.rows() {
            for c in 0..layout.cols() {
                if layout.is_wall(r as i64, c as i64) {
                    continue;
                }
                if !layout.is_wall(r as i64, c as i64 + 1) {
                    let x = (c + 1) * px;
                    for y in r * px..(r + 1) * px {
                        self.rgb[y * self.w + x] = col;
                    }
                }
                if !layout.is_wall(r as i64 + 1, c as i64) {
                    let y = (r + 1) * px;
                    self.rgb[y * self.w + c * px..y * self.w + (c + 1) * px].fill(col);
                }
            }
        }
    }

    /// Accumulate the coverage of shape `sdf` (pixel units, negative inside) over a pixel box.
    pub(crate) fn cover_with(&mut self, bbox: (f64, f64, f64, f64), sdf: impl Fn(f64, f64) -> f64) {
        let x0 = bbox.0.floor().max(0.0) as usize;
        let y0 = bbox.1.floor().max(0.0) as usize;
        let x1 = (bbox.2.ceil().max(0.0) as usize).min(self.w);
        let y1 = (bbox.3.ceil().max(0.0) as usize).min(self.h);
        for y in y0..y1 {
            for x in x0..x1 {
                let d = sdf(x as f64 + 0.5, y as f64 + 0.5);
                let a = (0.5 - d).clamp(0.0, 1.0) as f32;
                let slot = &mut self.cover[y * self.w + x];
                *slot = slot.max(a);
            }
        }
    }

    /// Blend `color` by the accumulated coverage x `alpha`, then clear the coverage.
    pub(crate) fn flush(&mut self, color: Rgb, alpha: f64) {
        let col = to_f(color);
        let alpha = alpha.clamp(0.0, 1.0) as f32;
        for (px, cov) in self.rgb.iter_mut().zip(self.cover.iter_mut()) {
            if *cov > 0.0 {
                let a = *cov * alpha;
                for k in 0..3 {
                    px[k] = px[k] * (1.0 - a) + col[k] * a;
                }
                *cov = 0.0;
            }
        }
    }

    /// A polyline as one shape (no darker joints when faint).
    pub(crate) fn polyline(&mut self, pts: &[Point], style: LineStyle) {
        let pts: Vec<(f64, f64)> = pts
            .iter()
            .filter(|p| p[0].is_finite() && p[1].is_finite())
            .map(|&p| self.to_px(p))
            .collect();
        let hw = (style.width * self.px / 2.0).max(0.5);
        if pts.len() == 1 {
            let (x, y) = pts[0];
            self.cover_with(
                (x - hw - 1.0, y - hw - 1.0, x + hw + 1.0, y + hw + 1.0),
                |px, py| (px - x).hypot(py - y) - hw,
            );
        }
        for s in pts.windows(2) {
            let ((ax, ay), (bx, by)) = (s[0], s[1]);
            let bbox = (
                ax.min(bx) - hw - 1.0,
                ay.min(by) - hw - 1.0,
                ax.max(bx) + hw + 1.0,
                ay.max(by) + hw + 1.0,
            );
            self.cover_with(bbox, |px, py| seg_dist(px, py, ax, ay, bx, by) - hw);
        }
        self.flush(style.color, style.alpha);
    }

    /// A filled disc of radius `r` cells.
    pub(crate) fn disc(&mut self, p: Point, r: f64, color: Rgb, alpha: f64) {
        let (x, y) = self.to_px(p);
        let rp = r * self.px;
        self.cover_with(
            (x - rp - 1.0, y - rp - 1.0, x + rp + 1.0, y + rp + 1.0),
            |px, py| (px - x).hypot(py - y) - rp,
        );
        self.flush(color, alpha);
    }

    /// A ring of radius `r` and width `w` cells, widened by `extra` cells on both sides.
    pub(crate) fn ring(&mut self, p: Point, r: f64, w: f64, color: Rgb, alpha: f64, extra: f64) {
        let (x, y) = self.to_px(p);
        let (rp, hw) = (r * self.px, (w / 2.0 + extra) * self.px);
        let e = rp + hw + 1.0;
        self.cover_with((x - e, y - e, x + e, y + e), |px, py| {
            ((px - x).hypot(py - y) - rp).abs() - hw
        });
        self.flush(color, alpha);
    }

    pub(crate) fn into_image(self) -> image::RgbImage {
        let mut img = image::RgbImage::new(self.w as u32, self.h as u32);
        for (dst, src) in img.pixels_mut().zip(self.rgb.iter()) {
            *dst = image::Rgb(src.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
        }
        img
    }
}

fn to_f(c: Rgb) -> [f32; 3] {
    c.map(|v| v as f32 / 255.0)
}

/// Distance from pixel (px, py) to segment (ax, ay)-(bx, by).
fn seg_dist(px: f64, py: f64, ax: f64, ay: f64, bx: f64, by: f64) -> f64 {
    let (dx, dy) = (bx - ax, by - ay);
    let l2 = dx * dx + dy * dy;
    let t = if l2 == 0.0 {
        0.0
    } else {
        (((px - ax) * dx + (py - ay) * dy) / l2).clamp(0.0, 1.0)
    };
    (px - ax - t * dx).hypot(py - ay - t * dy)
}
