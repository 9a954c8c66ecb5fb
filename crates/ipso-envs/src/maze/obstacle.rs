//! Run-time obstacles: free cells blocked after training (the new constraint IPSO steers
//! around), with membership, segment contact, and the signed distance to them together with
//! its analytic gradient (for the guided baseline and the planners).

use super::collision::{Contact, cell_square, first_contact_cells, point_box_distance, to_signed};
use super::layout::{Cell, Point};

/// A set of obstacle cells (each fills its whole closed cell square).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ObstacleSet {
    /// Sorted, without duplicates.
    cells: Vec<Cell>,
}

impl ObstacleSet {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// A set from cells (duplicates dropped).
    pub fn from_cells(cells: impl IntoIterator<Item = Cell>) -> Self {
        let mut s = Self::new();
        for c in cells {
            s.insert(c);
        }
        s
    }

    /// Add a cell; returns false when it was already there.
    pub fn insert(&mut self, cell: Cell) -> bool {
        match self.cells.binary_search(&cell) {
            Ok(_) => false,
            Err(i) => {
                self.cells.insert(i, cell);
                true
            }
        }
    }

    /// Remove a cell; returns false when it was not there.
    pub fn remove(&mut self, cell: Cell) -> bool {
        match self.cells.binary_search(&cell) {
            Ok(i) => {
                self.cells.remove(i);
                true
            }
            Err(_) => false,
        }
    }

    /// Remove every obstacle.
    pub fn clear(&mut self) {
        self.cells.clear();
    }

    /// The obstacle cells, sorted.
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// True when there is no obstacle.
    pub fn is_empty(&self) -> bool {
        self.cells.is_empty()
    }

    /// True when the cell is an obstacle.
    pub fn contains_cell(&self, cell: Cell) -> bool {
        self.cells.binary_search(&cell).is_ok()
    }

    /// True when the point's cell (rounded coordinates) is an obstacle: the indicator
    /// 1(o ∈ Obstacle) of the environment cost G.
    pub fn contains_point(&self, p: Point) -> bool {
        let (r, c) = (p[0].round(), p[1].round());
        r >= 0.0 && c >= 0.0 && self.contains_cell((r as usize, c as usize))
    }

    fn contains_signed(&self, (r, c): (i64, i64)) -> bool {
        r >= 0 && c >= 0 && self.contains_cell((r as usize, c as usize))
    }

    /// First contact of segment a→b (agent of `radius` cells) with an obstacle square.
    pub fn first_contact(&self, a: Point, b: Point, radius: f64) -> Option<Contact> {
        first_contact_cells(self.cells.iter().map(|&c| to_signed(c)), a, b, radius)
    }

    /// Signed distance (cells) from `p` to the obstacles: positive outside, 0 on the boundary,
    /// negative inside (minus the distance to the nearest non-obstacle point, exact also for
    /// adjacent obstacle cells). `f64::INFINITY` when there is no obstacle.
    pub fn signed_distance(&self, p: Point) -> f64 {
        self.signed_distance_grad(p).0
    }

    /// Signed distance and its gradient with respect to `p` (unit length away from the
    /// boundary; zero when there is no obstacle). On a boundary or a medial line, where the
    /// distance is not differentiable, one of the one-sided gradients is returned.
    pub fn signed_distance_grad(&self, p: Point) -> (f64, [f64; 2]) {
        // Nearest obstacle square.
        let mut best = (f64::INFINITY, [0.0, 0.0]);
        for &cell in &self.cells {
            let (lo, hi) = cell_square(cell.0 as i64, cell.1 as i64);
            let q = nearest_in_box(p, lo, hi);
            let d = (p[0] - q[0]).hypot(p[1] - q[1]);
            if d < best.0 {
                best = (d, direction(q, p));
            }
            if d == 0.0 {
                break;
            }
        }
        if best.0 > 0.0 {
            return best;
        }
        // Inside: minus the distance to the nearest square that is not an obstacle, searched
        // in growing rings around p's cell (a finite set cannot fill ring n + 1).
        let (pr, pc) = (p[0].round() as i64, p[1].round() as i64);
        let mut inside = (f64::INFINITY, [0.0, 0.0]);
        for k in 0..=(self.cells.len() as i64 + 1) {
            for r in pr - k..=pr + k {
                for c in pc - k..=pc + k {
                    let ring = (r - pr).abs() == k || (c - pc).abs() == k;
                    if !ring || self.contains_signed((r, c)) {
                        continue;
                    }
                    let (lo, hi) = cell_square(r, c);
                    let d = point_box_distance(p, lo, hi);
                    if d < inside.0 {
                        let q = nearest_in_box(p, lo, hi);
                        inside = (d, direction(p, q));
                    }
                }
            }
            // p lies within half a cell of its cell's centre, so the squares of ring k + 1
            // are at least k away: stop once none of them can be nearer.
            if inside.0 <= k as f64 {
                break;
            }
        }
        if inside.0 == 0.0 {
            // On the boundary of the union: the outward normal is the free side's direction.
            return (0.0, inside.1);
        }
        (-inside.0, inside.1)
    }
}

/// The point of box [lo, hi] nearest to `p`.
fn nearest_in_box(p: Point, lo: Point, hi: Point) -> Point {
    [p[0].clamp(lo[0], hi[0]), p[1].clamp(lo[1], hi[1])]
}

/// Unit vector from `from` to `to`, or zero when they coincide.
fn direction(from: Point, to: Point) -> [f64; 2] {
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    let n = dx.hypot(dy);
    if n == 0.0 {
        [0.0, 0.0]
    } else {
        [dx / n, dy / n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn set_operations() {
        let mut s = ObstacleSet::from_cells([(3, 4), (1, 2), (3, 4)]);
        assert_eq!(s.cells(), &[(1, 2), (3, 4)]);
        assert!(!s.insert((1, 2)) && s.insert((2, 2)));
        assert!(s.contains_point([1.4, 2.49]) && !s.contains_point([1.6, 2.6]));
        assert!(!s.contains_point([-0.3, -0.2]));
        assert!(s.remove((2, 2)) && !s.remove((2, 2)));
        s.clear();
        assert!(s.is_empty());
        assert_eq!(s.signed_distance([0.0, 0.0]), f64::INFINITY);
        assert_eq!(s.signed_distance_grad([0.0, 0.0]).1, [0.0, 0.0]);
    }

    #[test]
    fn signed_distance_of_one_cell_by_hand() {
        let s = ObstacleSet::from_cells([(2, 3)]); // square [1.5,2.5] x [2.5,3.5]
        // Straight above the top edge: 0.3 away, gradient points up (-row).
        let (d, g) = s.signed_distance_grad([1.2, 3.0]);
        assert!(close(d, 0.3) && close(g[0], -1.0) && close(g[1], 0.0));
        // Diagonal from corner (2.5, 3.5): offset (0.3, 0.4) -> distance 0.5.
        let (d, g) = s.signed_distance_grad([2.8, 3.9]);
        assert!(close(d, 0.5) && close(g[0], 0.6) && close(g[1], 0.8));
        // Centre: -0.5 (any face is nearest).
        assert!(close(s.signed_distance([2.0, 3.0]), -0.5));
        // Inside near the left face: 0.1 from col 2.5 -> -0.1, gradient -col.
        let (d, g) = s.signed_distance_grad([2.1, 2.6]);
        assert!(close(d, -0.1) && close(g[0], 0.0) && close(g[1], -1.0));
        // On the boundary.
        assert!(close(s.signed_distance([2.5, 3.0]), 0.0));
    }

    #[test]
    fn adjacent_cells_are_one_region_inside() {
        // Two cells side by side: [1.5,2.5] x [1.5,3.5]. The shared edge col 2.5 is deep inside.
        let s = ObstacleSet::from_cells([(2, 2), (2, 3)]);
        let (d, g) = s.signed_distance_grad([2.0, 2.5]);
        assert!(close(d, -0.5), "d = {d}");
        assert!(close(g[0].abs(), 1.0) && close(g[1], 0.0));
        // Near the right end: -0.2 with gradient +col.
        let (d, g) = s.signed_distance_grad([2.1, 3.3]);
        assert!(close(d, -0.2) && close(g[1], 1.0), "d = {d}, g = {g:?}");
    }

    #[test]
    fn gradient_matches_finite_differences() {
        let s = ObstacleSet::from_cells([(2, 2), (2, 3), (4, 1)]);
        let h = 1e-6;
        for p in [
            [1.1, 2.9],
            [3.2, 1.7],
            [2.2, 2.2],
            [2.9, 4.1],
            [4.3, 0.8],
            [3.9, 1.2],
        ] {
            let (_, g) = s.signed_distance_grad(p);
            let fd0 = (s.signed_distance([p[0] + h, p[1]]) - s.signed_distance([p[0] - h, p[1]]))
                / (2.0 * h);
            let fd1 = (s.signed_distance([p[0], p[1] + h]) - s.signed_distance([p[0], p[1] - h]))
                / (2.0 * h);
            assert!(
                (g[0] - fd0).abs() < 1e-5 && (g[1] - fd1).abs() < 1e-5,
                "p={p:?} g={g:?} fd=({fd0},{fd1})"
            );
        }
    }

    #[test]
    fn segment_contact_with_an_obstacle() {
        let s = ObstacleSet::from_cells([(2, 3)]);
        let c = s.first_contact([2.0, 2.0], [2.0, 2.8], 0.0).unwrap();
        assert_eq!(c.cell, (2, 3));
        assert!(close(c.t, 0.5 / 0.8));
        assert!(s.first_contact([1.0, 2.0], [1.0, 4.0], 0.0).is_none());
    }
}
