//! Rigid motions of the PushT scene (a turn and a shift of every point and block pose). The
//! contact physics has no preferred place or direction (no gravity, no friction with the
//! floor), so moving a whole demonstration rigidly gives another valid demonstration, as long
//! as it stays clear of the walls. [`RigidMotion::carrying`] builds the motion that lays one
//! block pose exactly onto another, e.g. a demonstration's last pose onto the goal.

use super::shape::{P2, Pose, SceneMap, wrap_angle};

/// A rotation by `turn` about `from` followed by the shift that takes `from` to `to`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidMotion {
    /// The point the rotation turns about (it lands on `to`).
    from: P2,
    /// Where `from` lands.
    to: P2,
    /// Rotation angle, in the block angle's sense.
    turn: f64,
}

impl RigidMotion {
    /// The motion that carries the block at pose `from` onto pose `to`: body origin onto body
    /// origin, angle onto angle.
    pub fn carrying(from: &Pose, to: &Pose) -> Self {
        Self {
            from: [from.x, from.y],
            to: [to.x, to.y],
            turn: to.angle - from.angle,
        }
    }

    /// The rotation angle, wrapped into (−π, π].
    pub fn turn(&self) -> f64 {
        wrap_angle(self.turn)
    }

    /// How far the rotation centre moves, in pixels.
    pub fn shift(&self) -> f64 {
        (self.to[0] - self.from[0]).hypot(self.to[1] - self.from[1])
    }
}

impl SceneMap for RigidMotion {
    /// The image of a world point.
    fn point(&self, p: P2) -> P2 {
        let (s, c) = self.turn.sin_cos();
        let (dx, dy) = (p[0] - self.from[0], p[1] - self.from[1]);
        [self.to[0] + c * dx - s * dy, self.to[1] + s * dx + c * dy]
    }

    /// The image of a block pose: its body origin moved, its angle turned (wrapped into
    /// (−π, π]).
    fn pose(&self, pose: &Pose) -> Pose {
        let [x, y] = self.point([pose.x, pose.y]);
        Pose::new(x, y, wrap_angle(pose.angle + self.turn))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pusht::PushTParams;
    use crate::pusht::coverage::coverage;
    use crate::pusht::keypoints::world_keypoints;

    fn close(a: P2, b: P2) -> bool {
        (a[0] - b[0]).hypot(a[1] - b[1]) < 1e-9
    }

    #[test]
    fn carrying_a_pose_onto_the_goal_gives_full_coverage() {
        let goal = PushTParams::default().goal();
        let from = Pose::new(240.0, 270.0, 0.9);
        let m = RigidMotion::carrying(&from, &goal);
        let landed = m.pose(&from);
        assert!(close([landed.x, landed.y], [goal.x, goal.y]));
        assert!((landed.angle - goal.angle).abs() < 1e-12);
        assert!(coverage(&landed, &goal) > 1.0 - 1e-9);
        assert!((m.turn() - (goal.angle - 0.9)).abs() < 1e-12);
        assert!((m.shift() - (16f64).hypot(14.0)).abs() < 1e-12);
    }

    #[test]
    fn the_moved_block_has_the_moved_keypoints_and_distances_are_kept() {
        // A moved pose's keypoints are the moved keypoints: the pose map and the point map
        // agree, for a motion that turns by more than π too.
        let m = RigidMotion::carrying(
            &Pose::new(100.0, 400.0, -2.5),
            &Pose::new(300.0, 120.0, 2.9),
        );
        for pose in [Pose::new(256.0, 256.0, 0.3), Pose::new(80.0, 420.0, -3.0)] {
            let moved = world_keypoints(&m.pose(&pose));
            for (k, mk) in world_keypoints(&pose).iter().zip(moved.iter()) {
                assert!(close(m.point(*k), *mk), "{k:?} -> {mk:?}");
            }
            assert!(m.pose(&pose).angle.abs() <= std::f64::consts::PI);
        }
        let (a, b) = ([10.0, 20.0], [200.0, -50.0]);
        let d = |p: P2, q: P2| (p[0] - q[0]).hypot(p[1] - q[1]);
        assert!((d(m.point(a), m.point(b)) - d(a, b)).abs() < 1e-9);
    }
}
