//! PushT's mirror symmetry: the reflection across the goal T's own axis of symmetry. The T is
//! mirror-symmetric about its stem (the block-frame y axis), so reflecting the whole scene
//! across the goal's stem line maps the goal onto itself, any block pose onto another block
//! pose with the same coverage, and a demonstration onto a demonstration of the same task (the
//! contact physics has no handedness). With the reference goal (256, 256, π/4) the line is the
//! workspace's anti-diagonal, (x, y) → (512 − y, 512 − x), which maps the 512-px square onto
//! itself (the walls, at 5 and 506 px, are off by 1 px).

use super::shape::{P2, Pose, SceneMap, wrap_angle};

/// The reflection across the symmetry axis of a goal pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mirror {
    /// A point on the axis (the goal's body origin).
    center: P2,
    /// Direction angle of the axis (the goal's block-frame y axis in the world).
    axis: f64,
}

impl Mirror {
    /// The reflection across the stem line of the T at `goal`.
    pub fn about_goal(goal: &Pose) -> Self {
        Self {
            center: [goal.x, goal.y],
            axis: goal.angle + std::f64::consts::FRAC_PI_2,
        }
    }
}

impl SceneMap for Mirror {
    /// The mirror image of a world point.
    fn point(&self, p: P2) -> P2 {
        let (s, c) = (2.0 * self.axis).sin_cos();
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        [
            self.center[0] + c * dx + s * dy,
            self.center[1] + s * dx - c * dy,
        ]
    }

    /// The pose of the block that covers the mirror image of the block at `pose`: its body
    /// origin reflected, its angle 2·axis − π − angle (the reflection of a rotation is the
    /// rotation by that angle composed with the T's own block-frame mirror x → −x), wrapped
    /// into (−π, π].
    fn pose(&self, pose: &Pose) -> Pose {
        let [x, y] = self.point([pose.x, pose.y]);
        let angle = 2.0 * self.axis - std::f64::consts::PI - pose.angle;
        Pose::new(x, y, wrap_angle(angle))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::PushTParams;
    use crate::pusht::coverage::coverage;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn close(a: P2, b: P2) -> bool {
        (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9
    }

    #[test]
    fn the_reference_mirror_is_the_anti_diagonal_and_keeps_the_goal() {
        let goal = PushTParams::default().goal();
        let m = Mirror::about_goal(&goal);
        for p in [[0.0, 0.0], [100.0, 30.0], [512.0, 7.0], [256.0, 256.0]] {
            assert!(close(m.point(p), [512.0 - p[1], 512.0 - p[0]]), "{p:?}");
            assert!(close(m.point(m.point(p)), p), "an involution");
        }
        let g = m.pose(&goal);
        assert!(close([g.x, g.y], [goal.x, goal.y]));
        assert!((g.angle - goal.angle).abs() < 1e-12, "{}", g.angle);
    }

    #[test]
    fn a_mirrored_block_covers_the_mirror_image_with_the_same_coverage() {
        let goal = PushTParams::default().goal();
        let m = Mirror::about_goal(&goal);
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for _ in 0..50 {
            let pose = Pose::new(
                rng.random_range(100.0..400.0),
                rng.random_range(100.0..400.0),
                rng.random_range(-3.1..3.1),
            );
            let image = m.pose(&pose);
            assert!(image.angle > -std::f64::consts::PI && image.angle <= std::f64::consts::PI);
            // Every block-frame point lands where the mirrored block has its mirror twin.
            for k in [[-60.0, 0.0], [60.0, 30.0], [-15.0, 120.0], [7.0, 45.0]] {
                let want = image.apply([-k[0], k[1]]);
                assert!(close(m.point(pose.apply(k)), want), "{k:?}");
            }
            // The T is symmetric, so the overlap with the (self-symmetric) goal is unchanged.
            let (a, b) = (coverage(&pose, &goal), coverage(&image, &goal));
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }
}
