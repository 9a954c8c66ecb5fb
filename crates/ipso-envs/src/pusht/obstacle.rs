//! Run-time obstacles of PushT: a disc the agent and the block must not touch, its signed
//! distance to the T, and the seeded placement sampler of the IPSO protocol.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::shape::{P2, Pose};

/// A disc obstacle, pixels.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Obstacle {
    /// Centre (x, y).
    pub center: P2,
    /// Radius.
    pub radius: f64,
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: P2, a: P2, b: P2) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    (qx * qx + qy * qy).sqrt()
}

/// Signed distance from `p` to a convex polygon (negative inside).
pub fn convex_signed_distance(p: P2, poly: &[P2]) -> f64 {
    let n = poly.len();
    let mut min_d = f64::INFINITY;
    let mut inside = true;
    // Orientation-independent inside test: all edge cross products share a sign.
    let mut sign = 0.0;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        min_d = min_d.min(segment_distance(p, a, b));
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        if cross != 0.0 {
            if sign == 0.0 {
                sign = cross.signum();
            } else if cross.signum() != sign {
                inside = false;
            }
        }
    }
    if inside { -min_d } else { min_d }
}

/// Signed distance from `p` to a T block at `pose` (the min over its two boxes).
pub fn t_signed_distance(p: P2, pose: &Pose) -> f64 {
    let [a, b] = pose.t_boxes();
    convex_signed_distance(p, &a).min(convex_signed_distance(p, &b))
}

impl Obstacle {
    /// Signed distance from the obstacle's rim to a point (negative inside the disc).
    pub fn signed_distance(&self, p: P2) -> f64 {
        let (dx, dy) = (p[0] - self.center[0], p[1] - self.center[1]);
        (dx * dx + dy * dy).sqrt() - self.radius
    }

    /// Signed distance from the obstacle's rim to the nearest point of segment `a`–`b`
    /// (negative when the segment enters the disc): a moving point's clearance over one step.
    pub fn segment_signed_distance(&self, a: P2, b: P2) -> f64 {
        segment_distance(self.center, a, b) - self.radius
    }

    /// True when the agent disc (centre, radius) or the block overlaps the obstacle.
    pub fn touches(&self, agent: P2, agent_radius: f64, block: &Pose) -> bool {
        self.contact(agent, agent_radius, block).is_some()
    }

    /// Which of the agent disc (centre, radius) and the block overlap the obstacle.
    pub fn contact(&self, agent: P2, agent_radius: f64, block: &Pose) -> Option<Contact> {
        Contact::of(
            self.signed_distance(agent) < agent_radius,
            t_signed_distance(self.center, block) < self.radius,
        )
    }
}

/// The bodies touching an obstacle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Contact {
    /// The agent disc only.
    Agent,
    /// The T block only.
    Block,
    /// Both.
    Both,
}

impl Contact {
    /// From whether the agent and the block touch; None when neither does.
    pub fn of(agent: bool, block: bool) -> Option<Self> {
        match (agent, block) {
            (true, true) => Some(Self::Both),
            (true, false) => Some(Self::Agent),
            (false, true) => Some(Self::Block),
            (false, false) => None,
        }
    }

    /// Whether the agent touches.
    pub fn agent(self) -> bool {
        self != Self::Block
    }

    /// Whether the block touches.
    pub fn block(self) -> bool {
        self != Self::Agent
    }

    /// `agent`, `block` or `both`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Agent => "agent",
            Self::Block => "block",
            Self::Both => "both",
        }
    }
}

/// The placement protocol: a disc not overlapping the initial block, agent or goal T, and
/// within `max_distance` of both the initial block and the goal (centres of gravity).
#[derive(Debug, Clone, PartialEq)]
pub struct ObstacleSampler {
    /// Obstacle radius, px.
    pub radius: f64,
    /// Maximum distance from the obstacle centre to the block's and the goal's centre of
    /// gravity, px.
    pub max_distance: f64,
    /// Extra clearance from the initial agent, block and goal, px.
    pub clearance: f64,
    /// Centre of gravity in the block frame.
    pub cog: P2,
    /// Obstacle centres stay this far inside the world edges, px.
    pub world_margin: f64,
    /// World side, px.
    pub world_size: f64,
    /// Rejection-sampling attempts before giving up.
    pub max_tries: usize,
}

impl Default for ObstacleSampler {
    fn default() -> Self {
        Self {
            radius: 20.0,
            max_distance: 150.0,
            clearance: 2.0,
            cog: [0.0, 45.0],
            world_margin: 10.0,
            world_size: 512.0,
            max_tries: 10_000,
        }
    }
}

/// Why no obstacle could be placed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ObstacleError {
    /// Rejection sampling found no valid spot.
    #[error(
        "no obstacle placement found in {tries} tries (radius {radius} px, within {max_distance} px of block and goal)"
    )]
    NoPlacement {
        /// Attempts made.
        tries: usize,
        /// Obstacle radius.
        radius: f64,
        /// Distance bound.
        max_distance: f64,
    },
    /// A parameter is not a positive finite number.
    #[error("obstacle sampler parameter {name} must be positive and finite, got {value}")]
    BadParam {
        /// Parameter name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
}

impl ObstacleSampler {
    /// True when an obstacle at `c` satisfies the protocol for this start.
    pub fn is_valid(&self, c: P2, agent: P2, agent_radius: f64, block: &Pose, goal: &Pose) -> bool {
        let o = Obstacle {
            center: c,
            radius: self.radius + self.clearance,
        };
        let dist = |p: P2| ((p[0] - c[0]).powi(2) + (p[1] - c[1]).powi(2)).sqrt();
        let m = self.world_margin + self.radius;
        let inside =
            (m..=self.world_size - m).contains(&c[0]) && (m..=self.world_size - m).contains(&c[1]);
        inside
            && !o.touches(agent, agent_radius, block)
            && t_signed_distance(c, goal) >= o.radius
            && dist(block.apply(self.cog)) <= self.max_distance
            && dist(goal.apply(self.cog)) <= self.max_distance
    }

    /// Sample a placement for this start; the same seed gives the same obstacle.
    pub fn sample(
        &self,
        seed: u64,
        agent: P2,
        agent_radius: f64,
        block: &Pose,
        goal: &Pose,
    ) -> Result<Obstacle, ObstacleError> {
        for (name, value) in [
            ("radius", self.radius),
            ("max_distance", self.max_distance),
            ("world_size", self.world_size),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ObstacleError::BadParam { name, value });
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let g = goal.apply(self.cog);
        for _ in 0..self.max_tries {
            // Uniform in the disc of radius max_distance around the goal's centre of gravity.
            let r = self.max_distance * rng.random::<f64>().sqrt();
            let th = rng.random::<f64>() * std::f64::consts::TAU;
            let c = [g[0] + r * th.cos(), g[1] + r * th.sin()];
            if self.is_valid(c, agent, agent_radius, block, goal) {
                return Ok(Obstacle {
                    center: c,
                    radius: self.radius,
                });
            }
        }
        Err(ObstacleError::NoPlacement {
            tries: self.max_tries,
            radius: self.radius,
            max_distance: self.max_distance,
        })
    }
}
