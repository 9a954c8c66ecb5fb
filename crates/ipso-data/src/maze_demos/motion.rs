//! Turning a grid route into smooth, speed-limited motion: jittered waypoints, Chaikin corner
//! cutting, arc-length resampling under a speed profile that starts and ends at rest, and a
//! short hold at the goal.

use ipso_envs::maze::{Cell, MazeLayout, Point};
use rand::Rng;

/// Waypoints for a route: the start point, each intermediate cell centre moved by a random
/// offset of at most `lateral` per axis, and the goal (not moved).
pub fn waypoints(
    route: &[Cell],
    start: Point,
    goal: Point,
    lateral: f64,
    rng: &mut impl Rng,
) -> Vec<Point> {
    let mut pts = Vec::with_capacity(route.len());
    pts.push(start);
    for &cell in &route[1..route.len().saturating_sub(1)] {
        let c = MazeLayout::centre(cell);
        let (dr, dc) = if lateral > 0.0 {
            (
                rng.random_range(-lateral..=lateral),
                rng.random_range(-lateral..=lateral),
            )
        } else {
            (0.0, 0.0)
        };
        pts.push([c[0] + dr, c[1] + dc]);
    }
    pts.push(goal);
    pts
}

/// Chaikin corner cutting, `iters` times, keeping the end points: each pass replaces every
/// segment by its 1/4 and 3/4 points. The limit is a quadratic B-spline inside the polygon's
/// local convex hulls, so it never strays farther from the route than the waypoints do.
pub fn chaikin(points: &[Point], iters: usize) -> Vec<Point> {
    let mut pts = points.to_vec();
    for _ in 0..iters {
        if pts.len() < 3 {
            break;
        }
        let mut next = Vec::with_capacity(2 * pts.len());
        next.push(pts[0]);
        for w in pts.windows(2) {
            let (a, b) = (w[0], w[1]);
            next.push([0.75 * a[0] + 0.25 * b[0], 0.75 * a[1] + 0.25 * b[1]]);
            next.push([0.25 * a[0] + 0.75 * b[0], 0.25 * a[1] + 0.75 * b[1]]);
        }
        next.push(pts[pts.len() - 1]);
        pts = next;
    }
    pts
}

/// A polyline with cumulative arc length, for sampling points by distance travelled.
pub struct ArcPath {
    pts: Vec<Point>,
    cum: Vec<f64>,
}

impl ArcPath {
    /// Build from points (at least one; consecutive duplicates are harmless).
    pub fn new(pts: Vec<Point>) -> Self {
        let mut cum = Vec::with_capacity(pts.len());
        let mut s = 0.0;
        cum.push(0.0);
        for w in pts.windows(2) {
            s += (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
            cum.push(s);
        }
        Self { pts, cum }
    }

    /// Total length in cells.
    pub fn length(&self) -> f64 {
        *self.cum.last().unwrap_or(&0.0)
    }

    /// The point at distance `s` along the path (clamped to the ends).
    pub fn at(&self, s: f64) -> Point {
        if self.pts.len() < 2 {
            return self.pts[0];
        }
        let s = s.clamp(0.0, self.length());
        let i = self
            .cum
            .partition_point(|&c| c < s)
            .clamp(1, self.pts.len() - 1);
        let (c0, c1) = (self.cum[i - 1], self.cum[i]);
        let t = if c1 > c0 { (s - c0) / (c1 - c0) } else { 1.0 };
        let (a, b) = (self.pts[i - 1], self.pts[i]);
        [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
    }
}

/// How fast one demonstration moves.
#[derive(Debug, Clone, Copy)]
pub struct SpeedProfile {
    /// Cruise speed, cells per step.
    pub cruise: f64,
    /// Hard cap, cells per step.
    pub max: f64,
    /// Acceleration and deceleration, cells per step².
    pub accel: f64,
    /// Relative amplitude of the slow speed variation.
    pub wobble: f64,
    /// Period of the variation, steps.
    pub period: f64,
    /// Phase of the variation, radians.
    pub phase: f64,
}

/// Positions along `path` from rest to rest: each step advances the distance travelled by
/// the profile's speed (ramped up by `accel`, slowed so that it could stop by the end), so
/// every step's displacement is at most `max` (a chord is never longer than its arc).
/// Returns the positions, the first at distance 0 and the last exactly at the path's end.
pub fn traverse(path: &ArcPath, p: &SpeedProfile) -> Vec<Point> {
    const MIN_STEP: f64 = 0.002;
    let len = path.length();
    let mut out = vec![path.at(0.0)];
    let (mut s, mut v) = (0.0_f64, 0.0_f64);
    let mut k = 0.0;
    while s < len {
        let target = (p.cruise
            * (1.0 + p.wobble * (std::f64::consts::TAU * k / p.period + p.phase).sin()))
        .min(p.max);
        let stop = (2.0 * p.accel * (len - s)).sqrt();
        v = target.min(v + p.accel).min(stop).max(MIN_STEP).min(p.max);
        if len - s <= v {
            s = len;
        } else {
            s += v;
        }
        out.push(path.at(s));
        k += 1.0;
    }
    out
}

/// `n` near-stationary steps at `goal` from `from`: each step pulls half-way back to the goal
/// and adds uniform noise of at most `noise` per axis. Returns the new positions.
pub fn hold(from: Point, goal: Point, n: usize, noise: f64, rng: &mut impl Rng) -> Vec<Point> {
    let mut out = Vec::with_capacity(n);
    let mut x = from;
    for _ in 0..n {
        let (e0, e1) = if noise > 0.0 {
            (
                rng.random_range(-noise..=noise),
                rng.random_range(-noise..=noise),
            )
        } else {
            (0.0, 0.0)
        };
        x = [
            x[0] + 0.5 * (goal[0] - x[0]) + e0,
            x[1] + 0.5 * (goal[1] - x[1]) + e1,
        ];
        out.push(x);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chaikin_keeps_ends_and_cuts_corners_by_hand() {
        let p = chaikin(&[[0.0, 0.0], [0.0, 4.0], [4.0, 4.0]], 1);
        assert_eq!(
            p,
            vec![
                [0.0, 0.0],
                [0.0, 1.0],
                [0.0, 3.0],
                [1.0, 4.0],
                [3.0, 4.0],
                [4.0, 4.0]
            ]
        );
        assert_eq!(chaikin(&[[0.0, 0.0], [1.0, 1.0]], 3).len(), 2);
    }

    #[test]
    fn arc_path_interpolates_by_distance() {
        let a = ArcPath::new(vec![[0.0, 0.0], [0.0, 3.0], [4.0, 3.0]]);
        assert_eq!(a.length(), 7.0);
        assert_eq!(a.at(1.5), [0.0, 1.5]);
        assert_eq!(a.at(5.0), [2.0, 3.0]);
        assert_eq!(a.at(99.0), [4.0, 3.0]);
    }

    #[test]
    fn traverse_is_speed_limited_and_ends_at_rest_on_the_end() {
        let a = ArcPath::new(vec![[0.0, 0.0], [0.0, 3.0], [4.0, 3.0]]);
        let prof = SpeedProfile {
            cruise: 0.15,
            max: 0.2,
            accel: 0.02,
            wobble: 0.1,
            period: 30.0,
            phase: 1.0,
        };
        let x = traverse(&a, &prof);
        assert_eq!(*x.last().unwrap(), [4.0, 3.0]);
        let speeds: Vec<f64> = x
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]))
            .collect();
        assert!(speeds.iter().all(|&v| v <= 0.2 + 1e-12));
        assert!(speeds[0] <= 0.02 + 1e-12, "starts from rest");
        assert!(
            *speeds.last().unwrap() < 0.05,
            "slows down at the end: {:?}",
            &speeds[speeds.len() - 3..]
        );
        // Cruise speed somewhere in the middle, and the number of steps about len / cruise.
        assert!(speeds.iter().cloned().fold(0.0, f64::max) > 0.15);
        assert!((45..80).contains(&speeds.len()), "{} steps", speeds.len());
    }
}
