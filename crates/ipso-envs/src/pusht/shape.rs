//! The T block's geometry: its two boxes in the body frame, and poses placing them in the world.

/// A 2-D point or vector, pixels.
pub type P2 = [f64; 2];

/// The crossbar box in the body frame (origin at the top-centre of the crossbar, y down).
pub const CROSSBAR: [P2; 4] = [[-60.0, 0.0], [60.0, 0.0], [60.0, 30.0], [-60.0, 30.0]];
/// The stem box in the body frame.
pub const STEM: [P2; 4] = [[-15.0, 30.0], [15.0, 30.0], [15.0, 120.0], [-15.0, 120.0]];
/// Area of the T: 3600 + 2700 px².
pub const T_AREA: f64 = 6300.0;

/// A rigid pose of the block: body-origin position (pixels) and angle (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Body-origin x.
    pub x: f64,
    /// Body-origin y.
    pub y: f64,
    /// Rotation angle (y down, so positive turns clockwise on screen).
    pub angle: f64,
}

/// An angle wrapped into (−π, π].
pub fn wrap_angle(angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    -(PI - angle).rem_euclid(TAU) + PI
}

/// A map of the whole scene that keeps the physics valid (a mirror, a rigid motion): where
/// it sends a world point, and which block pose covers the image of the block at a pose.
pub trait SceneMap {
    /// The image of a world point.
    fn point(&self, p: P2) -> P2;
    /// The pose of the block that covers the image of the block at `pose`.
    fn pose(&self, pose: &Pose) -> Pose;
}

impl Pose {
    /// A pose from its parts.
    pub const fn new(x: f64, y: f64, angle: f64) -> Self {
        Self { x, y, angle }
    }

    /// Map a body-frame point to the world: `R(angle) p + position`.
    #[inline]
    pub fn apply(&self, p: P2) -> P2 {
        let (s, c) = self.angle.sin_cos();
        [c * p[0] - s * p[1] + self.x, s * p[0] + c * p[1] + self.y]
    }

    /// Both boxes of the T in world coordinates (crossbar, stem), counter-clockwise order kept
    /// from the body frame.
    pub fn t_boxes(&self) -> [[P2; 4]; 2] {
        let (s, c) = self.angle.sin_cos();
        let map = |p: P2| [c * p[0] - s * p[1] + self.x, s * p[0] + c * p[1] + self.y];
        [CROSSBAR.map(map), STEM.map(map)]
    }
}

/// Legacy reset placement: the reference sets the body's position (about the centre of gravity
/// `cog`) before its angle, so the body origin ends at `p + cog - R(angle) cog`.
pub fn legacy_origin(x: f64, y: f64, angle: f64, cog: P2) -> P2 {
    let (s, c) = angle.sin_cos();
    [
        x + cog[0] - (c * cog[0] - s * cog[1]),
        y + cog[1] - (s * cog[0] + c * cog[1]),
    ]
}
