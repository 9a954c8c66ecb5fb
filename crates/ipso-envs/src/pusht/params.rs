//! `PushTParams`: every number of the PushT task, defaulting to the reference environment's.

use super::shape::Pose;

/// Parameters of the PushT task. `Default` gives the reference (gym-pusht / pymunk) values;
/// units are pixels, seconds and radians, y pointing down.
#[derive(Debug, Clone, PartialEq)]
pub struct PushTParams {
    /// Side of the square world and of the visualisation frame (512 px).
    pub world_size: f64,
    /// Agent disc radius (15 px).
    pub agent_radius: f64,
    /// Proportional gain of the agent's PD law (100 /s²).
    pub k_p: f64,
    /// Velocity gain of the agent's PD law (20 /s).
    pub k_v: f64,
    /// Physics substep length (0.01 s).
    pub dt: f64,
    /// Substeps per control step (10, i.e. control at 10 Hz).
    pub substeps: usize,
    /// Block mass (1).
    pub block_mass: f64,
    /// Block moment of inertia about its centre of gravity (3000: the reference computes both
    /// boxes' moments from the first box's vertices, 1500 + 1500).
    pub block_moment: f64,
    /// Block centre of gravity in the body frame ((0, 45): mean of the two box centroids).
    pub block_cog: [f64; 2],
    /// Goal pose of the block's body origin: x, y, angle ((256, 256, π/4)).
    pub goal_pose: [f64; 3],
    /// Success when coverage is strictly above this (0.95).
    pub success_threshold: f64,
    /// Episode step limit used by evaluations (300).
    pub max_steps: usize,
    /// Wall segments (endpoints), stopping the block only.
    pub walls: [[f64; 4]; 4],
    /// Wall segment radius (2 px).
    pub wall_radius: f64,
    /// Side of the policy image observation (96 px).
    pub image_size: usize,
    /// Contact solver settings that make rapier behave like Chipmunk.
    pub contact: ContactParams,
}

/// Chipmunk's contact behaviour, expressed through rapier's public settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactParams {
    /// Fraction of the penetration (beyond the slop) removed per substep. Chipmunk:
    /// `1 - collision_bias^dt` with collision_bias = 0.9^60 ≈ 0.0017970074, i.e. ≈ 0.06127.
    pub correction_per_step: f64,
    /// Penetration left uncorrected (Chipmunk's collision_slop, 0.1 px).
    pub slop: f64,
    /// Damping ratio of rapier's soft contact; large makes the contact near-rigid (CFM → 0)
    /// while the natural frequency is chosen to give `correction_per_step`.
    pub damping_ratio: f64,
    /// Velocity iterations per substep (Chipmunk's default: 10).
    pub iterations: usize,
    /// Unbiased (stabilisation) iterations after the position update.
    pub stabilization_iterations: usize,
    /// Contact prediction distance in px (0: contacts only when shapes overlap, as Chipmunk).
    pub prediction_distance: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            correction_per_step: 1.0 - 0.001_797_007_4_f64.powf(0.01),
            slop: 0.1,
            damping_ratio: 1.0e4,
            iterations: 10,
            stabilization_iterations: 1,
            prediction_distance: 0.0,
        }
    }
}

impl PushTParams {
    /// The goal pose of the T (`goal_pose` as a [`Pose`]).
    pub fn goal(&self) -> Pose {
        let [x, y, angle] = self.goal_pose;
        Pose::new(x, y, angle)
    }
}

impl Default for PushTParams {
    fn default() -> Self {
        Self {
            world_size: 512.0,
            agent_radius: 15.0,
            k_p: 100.0,
            k_v: 20.0,
            dt: 0.01,
            substeps: 10,
            block_mass: 1.0,
            block_moment: 3000.0,
            block_cog: [0.0, 45.0],
            goal_pose: [256.0, 256.0, std::f64::consts::FRAC_PI_4],
            success_threshold: 0.95,
            max_steps: 300,
            walls: [
                [5.0, 506.0, 5.0, 5.0],
                [5.0, 5.0, 506.0, 5.0],
                [506.0, 5.0, 506.0, 506.0],
                [5.0, 506.0, 506.0, 506.0],
            ],
            wall_radius: 2.0,
            image_size: 96,
            contact: ContactParams::default(),
        }
    }
}
