//! Exact segment-versus-cell-square collision: a step collides with a cell when the segment
//! from its start to its end point touches the cell's closed square — clipping a corner or
//! grazing an edge counts, not only the end points.
//!
//! The agent is a point by default (radius 0): the spec's failure is "entering a wall cell" and
//! a point belongs to the cell of its rounded coordinates, so a point agent is exactly that
//! rule, checked continuously along each step. A positive radius is supported (the segment is
//! tested against the square grown by the radius, a rounded square) and is what the
//! demonstration generator uses to keep a safety margin from walls.

use super::layout::{Cell, MazeLayout, Point};

/// Where a segment first touches a blocked cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Fraction of the segment, in [0, 1], at the first touch.
    pub t: f64,
    /// The cell touched, as signed (row, col) (outside-the-grid cells count as walls).
    pub cell: (i64, i64),
}

/// The closed square of a cell: (lower corner, upper corner) in (row, col).
pub fn cell_square(row: i64, col: i64) -> (Point, Point) {
    let (r, c) = (row as f64, col as f64);
    ([r - 0.5, c - 0.5], [r + 0.5, c + 0.5])
}

/// First fraction t in [0, 1] at which segment a→b lies in the closed box [lo, hi]
/// (Liang–Barsky clipping), or `None` when they do not meet.
pub fn segment_box_entry(a: Point, b: Point, lo: Point, hi: Point) -> Option<f64> {
    let (mut t0, mut t1) = (0.0_f64, 1.0_f64);
    for i in 0..2 {
        let d = b[i] - a[i];
        if d == 0.0 {
            if a[i] < lo[i] || a[i] > hi[i] {
                return None;
            }
        } else {
            let (mut ta, mut tb) = ((lo[i] - a[i]) / d, (hi[i] - a[i]) / d);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            t0 = t0.max(ta);
            t1 = t1.min(tb);
            if t0 > t1 {
                return None;
            }
        }
    }
    Some(t0)
}

/// First fraction t in [0, 1] at which segment a→b is within distance `r` of point `c`.
pub fn segment_disc_entry(a: Point, b: Point, c: Point, r: f64) -> Option<f64> {
    let (fx, fy) = (a[0] - c[0], a[1] - c[1]);
    let cc = fx * fx + fy * fy - r * r;
    if cc <= 0.0 {
        return Some(0.0);
    }
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let aa = dx * dx + dy * dy;
    let bb = 2.0 * (dx * fx + dy * fy);
    let disc = bb * bb - 4.0 * aa * cc;
    if aa == 0.0 || disc < 0.0 {
        return None;
    }
    let t = (-bb - disc.sqrt()) / (2.0 * aa);
    (0.0..=1.0).contains(&t).then_some(t)
}

/// First fraction t at which segment a→b comes within `radius` of the closed box [lo, hi]
/// (exact: the grown box is two stretched boxes and four corner discs).
pub fn segment_rounded_box_entry(
    a: Point,
    b: Point,
    lo: Point,
    hi: Point,
    radius: f64,
) -> Option<f64> {
    if radius <= 0.0 {
        return segment_box_entry(a, b, lo, hi);
    }
    let r = radius;
    let mut best: Option<f64> = None;
    let mut take = |t: Option<f64>| {
        if let Some(t) = t {
            best = Some(best.map_or(t, |b: f64| b.min(t)));
        }
    };
    take(segment_box_entry(
        a,
        b,
        [lo[0] - r, lo[1]],
        [hi[0] + r, hi[1]],
    ));
    take(segment_box_entry(
        a,
        b,
        [lo[0], lo[1] - r],
        [hi[0], hi[1] + r],
    ));
    for corner in [lo, hi, [lo[0], hi[1]], [hi[0], lo[1]]] {
        take(segment_disc_entry(a, b, corner, r));
    }
    best
}

/// Euclidean distance from a point to the closed box [lo, hi] (0 inside).
pub fn point_box_distance(p: Point, lo: Point, hi: Point) -> f64 {
    let dx = (lo[0] - p[0]).max(0.0).max(p[0] - hi[0]);
    let dy = (lo[1] - p[1]).max(0.0).max(p[1] - hi[1]);
    dx.hypot(dy)
}

/// Euclidean distance from point p to segment a→b.
pub fn point_segment_distance(p: Point, a: Point, b: Point) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// Distance between segment a→b and the closed box [lo, hi] (0 when they meet). For disjoint
/// convex sets the minimum is attained at an end point of the segment or a corner of the box.
pub fn segment_box_distance(a: Point, b: Point, lo: Point, hi: Point) -> f64 {
    if segment_box_entry(a, b, lo, hi).is_some() {
        return 0.0;
    }
    let corners = [lo, hi, [lo[0], hi[1]], [hi[0], lo[1]]];
    let mut d = point_box_distance(a, lo, hi).min(point_box_distance(b, lo, hi));
    for c in corners {
        d = d.min(point_segment_distance(c, a, b));
    }
    d
}

/// First contact of segment a→b (agent of `radius`) with any of the given cells.
pub fn first_contact_cells(
    cells: impl IntoIterator<Item = (i64, i64)>,
    a: Point,
    b: Point,
    radius: f64,
) -> Option<Contact> {
    let mut best: Option<Contact> = None;
    for (r, c) in cells {
        let (lo, hi) = cell_square(r, c);
        if let Some(t) = segment_rounded_box_entry(a, b, lo, hi, radius)
            && best.is_none_or(|bc| t < bc.t)
        {
            best = Some(Contact { t, cell: (r, c) });
        }
    }
    best
}

/// The cells whose squares can come within `radius` of segment a→b (its bounding box).
pub fn candidate_cells(a: Point, b: Point, radius: f64) -> impl Iterator<Item = (i64, i64)> {
    let r0 = (a[0].min(b[0]) - radius - 0.5).ceil() as i64;
    let r1 = (a[0].max(b[0]) + radius + 0.5).floor() as i64;
    let c0 = (a[1].min(b[1]) - radius - 0.5).ceil() as i64;
    let c1 = (a[1].max(b[1]) + radius + 0.5).floor() as i64;
    (r0..=r1).flat_map(move |r| (c0..=c1).map(move |c| (r, c)))
}

/// First contact of segment a→b (agent of `radius` cells) with a wall of the layout.
///
/// A start point that is not finite or lies outside the grid touches at t = 0. Layouts have a
/// closed wall border, so a segment that starts inside cannot leave without touching a wall.
pub fn first_wall_contact(layout: &MazeLayout, a: Point, b: Point, radius: f64) -> Option<Contact> {
    let (rows, cols) = (layout.rows() as f64, layout.cols() as f64);
    let inside =
        |p: Point| p[0] >= -0.5 && p[1] >= -0.5 && p[0] <= rows - 0.5 && p[1] <= cols - 0.5;
    if !inside(a) || !b[0].is_finite() || !b[1].is_finite() {
        let cell = if a[0].is_finite() && a[1].is_finite() {
            (a[0].round() as i64, a[1].round() as i64)
        } else {
            (-1, -1)
        };
        return Some(Contact { t: 0.0, cell });
    }
    let (rmax, cmax) = (layout.rows() as i64 - 1, layout.cols() as i64 - 1);
    let walls = candidate_cells(a, b, radius).filter(|&(r, c)| {
        (0..=rmax).contains(&r) && (0..=cmax).contains(&c) && layout.is_wall(r, c)
    });
    first_contact_cells(walls, a, b, radius)
}

/// True when segment a→b (agent of `radius` cells) touches any wall.
pub fn segment_hits_wall(layout: &MazeLayout, a: Point, b: Point, radius: f64) -> bool {
    first_wall_contact(layout, a, b, radius).is_some()
}

/// Distance from a point to the nearest wall square (0 inside a wall), searched within
/// `reach` cells; returns `reach` when no wall is that close.
pub fn wall_clearance(layout: &MazeLayout, p: Point, reach: f64) -> f64 {
    let mut d = reach;
    for (r, c) in candidate_cells(p, p, reach) {
        if layout.is_wall(r, c) {
            let (lo, hi) = cell_square(r, c);
            d = d.min(point_box_distance(p, lo, hi));
        }
    }
    d
}

/// The cell of a point as signed (row, col), for points that may lie outside the grid.
pub fn signed_cell(p: Point) -> (i64, i64) {
    (p[0].round() as i64, p[1].round() as i64)
}

/// Convert a grid cell to signed coordinates.
pub fn to_signed(cell: Cell) -> (i64, i64) {
    (cell.0 as i64, cell.1 as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// (1,2) is a wall; (1,1), (2,1), (2,2), (2,3) are free.
    fn corner_maze() -> MazeLayout {
        MazeLayout::parse("#####\n#O###\n#OOO#\n#####").unwrap()
    }

    #[test]
    fn diagonal_step_clipping_a_wall_corner_collides() {
        let m = corner_maze();
        // Both end points are in free cells: (1.3,1.4) -> cell (1,1), (1.6,1.7) -> cell (2,2).
        let (a, b) = ([1.3, 1.4], [1.6, 1.7]);
        assert!(m.is_free_point(a) && m.is_free_point(b));
        // The segment is inside wall (1,2) = [0.5,1.5]x[1.5,2.5] for t in [1/3, 2/3].
        let c = first_wall_contact(&m, a, b, 0.0).expect("clips the corner");
        assert_eq!(c.cell, (1, 2));
        assert!((c.t - 1.0 / 3.0).abs() < 1e-12, "t = {}", c.t);
        // Passing exactly through the corner point (1.5, 1.5) touches the closed square.
        assert!(segment_hits_wall(&m, [1.3, 1.3], [1.7, 1.7], 0.0));
        // The same diagonal kept below the corner does not.
        assert!(!segment_hits_wall(&m, [1.55, 1.3], [1.9, 1.65], 0.0));
    }

    #[test]
    fn steps_along_a_corridor_do_not_collide() {
        let m = corner_maze();
        assert!(!segment_hits_wall(&m, [2.0, 1.0], [2.0, 1.2], 0.0));
        assert!(!segment_hits_wall(&m, [2.0, 1.0], [2.0, 3.0], 0.0));
        assert!(!segment_hits_wall(&m, [2.45, 1.2], [2.45, 2.9], 0.0));
        // Up the vertical stub (1,1)-(2,1).
        assert!(!segment_hits_wall(&m, [2.0, 1.0], [1.0, 1.0], 0.0));
        // Touching the wall edge row 2.5 exactly is a collision (closed squares).
        assert!(segment_hits_wall(&m, [2.0, 2.0], [2.5, 2.0], 0.0));
        // Running into the end wall of the corridor.
        let c = first_wall_contact(&m, [2.0, 3.0], [2.0, 3.8], 0.0).unwrap();
        assert_eq!(c.cell, (2, 4));
        assert!((c.t - 0.5 / 0.8).abs() < 1e-12);
    }

    #[test]
    fn radius_grows_the_walls() {
        let m = corner_maze();
        // Row 2.35 is 0.15 from the lower wall edge at 2.5.
        assert!(!segment_hits_wall(&m, [2.35, 1.2], [2.35, 2.8], 0.1));
        assert!(segment_hits_wall(&m, [2.35, 1.2], [2.35, 2.8], 0.2));
        // Corner (1.5,1.5) of wall (1,2): a point at distance 0.2 diagonally from it.
        let p = [1.5 + 0.2 / 2f64.sqrt(), 1.5 - 0.2 / 2f64.sqrt()];
        assert!(!segment_hits_wall(&m, p, p, 0.19));
        assert!(segment_hits_wall(&m, p, p, 0.21));
    }

    #[test]
    fn outside_or_nan_start_collides_at_zero() {
        let m = corner_maze();
        assert_eq!(
            first_wall_contact(&m, [-3.0, 1.0], [2.0, 1.0], 0.0)
                .unwrap()
                .t,
            0.0
        );
        assert!(segment_hits_wall(&m, [f64::NAN, 1.0], [2.0, 1.0], 0.0));
        assert!(segment_hits_wall(&m, [2.0, 1.0], [2.0, f64::INFINITY], 0.0));
    }

    #[test]
    fn rounded_entry_agrees_with_segment_box_distance() {
        // Independent check: contact with radius r exists iff distance <= r.
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (lo, hi) = ([0.5, 1.5], [1.5, 2.5]);
        for _ in 0..20_000 {
            let a = [rng.random_range(-1.0..3.0), rng.random_range(0.0..4.0)];
            let b = [
                a[0] + rng.random_range(-0.6..0.6),
                a[1] + rng.random_range(-0.6..0.6),
            ];
            let r: f64 = rng.random_range(0.0..0.3);
            let d = segment_box_distance(a, b, lo, hi);
            if (d - r).abs() < 1e-9 {
                continue;
            }
            let hit = segment_rounded_box_entry(a, b, lo, hi, r);
            assert_eq!(hit.is_some(), d <= r, "a={a:?} b={b:?} r={r} d={d}");
            if let Some(t) = hit {
                // At the entry point the distance equals r (or the start is already inside).
                let p = [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])];
                let dp = point_box_distance(p, lo, hi);
                assert!(
                    dp <= r + 1e-9 && (t == 0.0 || dp >= r - 1e-9),
                    "t={t} dp={dp} r={r}"
                );
            }
        }
    }
}
