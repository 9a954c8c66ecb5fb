//! Coverage: the exact area of goal T ∩ block T over the goal's area, by convex clipping.

use super::shape::{P2, Pose, T_AREA};

/// Signed area of a polygon (shoelace; positive for counter-clockwise in y-up axes).
pub fn signed_area(poly: &[P2]) -> f64 {
    let n = poly.len();
    let mut a = 0.0;
    for i in 0..n {
        let p = poly[i];
        let q = poly[(i + 1) % n];
        a += p[0] * q[1] - q[0] * p[1];
    }
    0.5 * a
}

/// Area of the intersection of two convex polygons (Sutherland–Hodgman clipping of `subject`
/// by each edge of `clip`). Either winding works.
pub fn convex_intersection_area(subject: &[P2], clip: &[P2]) -> f64 {
    let orient = signed_area(clip).signum();
    if orient == 0.0 {
        return 0.0;
    }
    // Two fixed buffers: a convex quad clipped by a quad has at most 8 vertices.
    let mut cur: Vec<P2> = subject.to_vec();
    let mut next: Vec<P2> = Vec::with_capacity(16);
    let m = clip.len();
    for i in 0..m {
        let a = clip[i];
        let b = clip[(i + 1) % m];
        let side = |p: P2| orient * ((b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]));
        next.clear();
        let n = cur.len();
        for j in 0..n {
            let p = cur[j];
            let q = cur[(j + 1) % n];
            let sp = side(p);
            let sq = side(q);
            if sp >= 0.0 {
                next.push(p);
            }
            if (sp >= 0.0) != (sq >= 0.0) {
                let t = sp / (sp - sq);
                next.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
        std::mem::swap(&mut cur, &mut next);
        if cur.len() < 3 {
            return 0.0;
        }
    }
    signed_area(&cur).abs()
}

/// Area of the intersection of two T poses (sum over the 4 box pairs; boxes of one T do not
/// overlap, so the sum is exact).
pub fn t_intersection_area(a: &Pose, b: &Pose) -> f64 {
    let ba = a.t_boxes();
    let bb = b.t_boxes();
    let mut area = 0.0;
    for p in &ba {
        for q in &bb {
            area += convex_intersection_area(p, q);
        }
    }
    area
}

/// Coverage of the goal by the block: area(goal ∩ block) / area(goal), in [0, 1].
pub fn coverage(block: &Pose, goal: &Pose) -> f64 {
    (t_intersection_area(goal, block) / T_AREA).clamp(0.0, 1.0)
}

/// Reward of the reference: clip(coverage / threshold, 0, 1).
pub fn reward(coverage: f64, success_threshold: f64) -> f64 {
    (coverage / success_threshold).clamp(0.0, 1.0)
}
