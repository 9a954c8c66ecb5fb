//! Seeded resets as the reference draws them: numpy `RandomState(seed)`, agent and block
//! integers, a Gaussian angle, and the legacy (position-before-angle) block placement.

use crate::numpy_rng::RandomState;

/// The five draws of a reference reset.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResetDraws {
    /// Agent x, `randint(50, 450)`.
    pub agent_x: i64,
    /// Agent y, `randint(50, 450)`.
    pub agent_y: i64,
    /// Block x (about the centre of gravity), `randint(100, 400)`.
    pub block_x: i64,
    /// Block y, `randint(100, 400)`.
    pub block_y: i64,
    /// Block angle, `randn() * 2π - π` (radians; not reduced).
    pub angle: f64,
}

impl ResetDraws {
    /// Draw in the reference's order from `RandomState(seed)`.
    pub fn from_seed(seed: u32) -> Self {
        let mut rs = RandomState::new(seed);
        let agent_x = rs.randint(50, 450);
        let agent_y = rs.randint(50, 450);
        let block_x = rs.randint(100, 400);
        let block_y = rs.randint(100, 400);
        let angle = rs.randn() * 2.0 * std::f64::consts::PI - std::f64::consts::PI;
        Self {
            agent_x,
            agent_y,
            block_x,
            block_y,
            angle,
        }
    }

    /// The draws as the reference's list `[ax, ay, bx, by, angle]`.
    pub fn as_array(&self) -> [f64; 5] {
        [
            self.agent_x as f64,
            self.agent_y as f64,
            self.block_x as f64,
            self.block_y as f64,
            self.angle,
        ]
    }
}
