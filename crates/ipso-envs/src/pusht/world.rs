//! The rapier2d world of PushT: kinematic agent, T block, walls, and the contact settings that
//! make rapier behave like the Chipmunk (pymunk) reference.
//!
//! # Matching Chipmunk's contacts
//! Chipmunk steps in this order: integrate positions (the kinematic agent moves by its new
//! velocity), detect contacts on the moved shapes (no speculative contacts: only overlaps),
//! damp velocities (`space.damping = 0`, so the block's velocity becomes exactly 0), warm-start
//! with the previous impulses, then run 10 solver iterations. Penetration beyond a 0.1 px slop
//! is removed through a separate bias velocity at `1 - 0.0017970074^dt` ≈ 6.13 % of the overlap
//! per 0.01 s step; the block moves by velocity + bias velocity at the start of the next step.
//!
//! Rapier detects contacts at the start of its step on the current poses and solves a soft
//! contact whose bias moves the bodies in the same step. So per substep we:
//! 1. advance the agent ourselves (PD law) and teleport it to its new position, with its
//!    velocity set so the solver sees the same relative velocity as Chipmunk;
//! 2. zero the block's velocity (damping 0);
//! 3. run one rapier step with one substep (`num_solver_iterations = 1`) of 10 PGS iterations
//!    (`num_internal_pgs_iterations`), prediction distance 0 (contacts only when overlapping),
//!    no contact recycling (manifolds recomputed every step), no speed caps
//!    (`normalized_max_linear_velocity`, `normalized_max_corrective_velocity` = MAX; the block
//!    exceeds rapier's default 400 px/s), and a contact spring whose error-reduction parameter
//!    equals Chipmunk's 6.13 % with a huge damping ratio, so the constraint-force mixing is
//!    ~1e-8 (near-rigid, like Chipmunk's hard contacts);
//! 4. in a contact-modification hook, replace each overlap d < 0 by min(d + 0.1, 0): the bias
//!    acts only on the penetration beyond Chipmunk's 0.1 px slop, and shallower overlaps are
//!    held rigidly (no approach allowed), as Chipmunk's are.
//!
//! The biased solve of rapier then moves the block by (rigid velocity + bias velocity) · dt,
//! which is what Chipmunk's split velocity/bias solve moves it by.

use rapier2d_f64::prelude::*;

use super::params::{ContactParams, PushTParams};
use super::shape::{CROSSBAR, P2, Pose, STEM};

/// Applies Chipmunk's collision slop to every solver contact's distance.
struct SlopHook {
    /// The slop, px.
    slop: f64,
}

impl PhysicsHooks for SlopHook {
    fn modify_solver_contacts(&self, ctx: &mut ContactModificationContext) {
        if let ModifiableContacts::Rigid(m) = &mut ctx.contacts {
            for c in m.solver_contacts.iter_mut() {
                // Overlaps within the slop are solved rigidly with no bias; deeper ones are
                // corrected only beyond the slop. Separated points are left as they are.
                if c.dist <= 0.0 {
                    c.dist = (c.dist + self.slop).min(0.0);
                }
            }
        }
    }
}

/// The physics state: rapier sets plus the handles of the agent and the block.
pub struct World {
    /// Rapier's pipeline.
    pipeline: PhysicsPipeline,
    /// Solver settings derived from [`ContactParams`].
    integration: IntegrationParameters,
    /// Island bookkeeping.
    islands: IslandManager,
    /// Broad phase.
    broad_phase: BroadPhaseBvh,
    /// Narrow phase (contact manifolds, warm-start impulses).
    narrow_phase: NarrowPhase,
    /// All bodies.
    bodies: RigidBodySet,
    /// All colliders.
    colliders: ColliderSet,
    /// Unused joint sets (required by the pipeline).
    impulse_joints: ImpulseJointSet,
    /// Unused multibody joints.
    multibody_joints: MultibodyJointSet,
    /// Unused soft bodies.
    soft_bodies: SoftBodySet,
    /// CCD (disabled on every body).
    ccd: CCDSolver,
    /// Contact slop hook.
    hook: SlopHook,
    /// The kinematic agent.
    agent: RigidBodyHandle,
    /// The T block.
    block: RigidBodyHandle,
    /// The block's angle in rapier, unwrapped (rapier stores only the rotation).
    block_angle: f64,
    /// The block pose Chipmunk would report: rapier's pose before the last step (see
    /// [`World::substep`]).
    shown: Pose,
}

/// Rapier integration parameters reproducing Chipmunk's contact behaviour (see module docs).
pub fn integration_parameters(dt: f64, c: &ContactParams) -> IntegrationParameters {
    let mut p = IntegrationParameters {
        dt,
        ..IntegrationParameters::default()
    };
    // Pixel units: every length-normalised setting is given in px.
    p.length_unit = 1.0;
    p.num_solver_iterations = 1;
    p.num_internal_pgs_iterations = c.iterations.max(1);
    p.num_internal_stabilization_iterations = c.stabilization_iterations;
    p.normalized_prediction_distance = c.prediction_distance;
    p.normalized_max_linear_velocity = f64::MAX;
    p.normalized_max_corrective_velocity = f64::MAX;
    p.contact_recycling = false;
    p.warmstart_coefficient = 1.0;
    // erp = dt·ω / (dt·ω + 2ζ)  ⇒  ω = 2ζ·erp / ((1 − erp)·dt).
    let erp = c.correction_per_step.clamp(1e-9, 0.999_999);
    let omega = 2.0 * c.damping_ratio * erp / ((1.0 - erp) * dt);
    let spring = SpringCoefficients::new(omega / std::f64::consts::TAU, c.damping_ratio);
    p.contact_softness = spring;
    p.static_contact_softness = spring;
    p
}

impl World {
    /// Build the world: walls, agent at `agent`, block at `block` (body-origin pose).
    pub fn new(params: &PushTParams, agent: P2, block: Pose) -> Self {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let hooks = ActiveHooks::MODIFY_SOLVER_CONTACTS;

        let walls = bodies.insert(RigidBodyBuilder::fixed());
        for w in &params.walls {
            let c = ColliderBuilder::capsule_from_endpoints(
                Vector::new(w[0], w[1]),
                Vector::new(w[2], w[3]),
                params.wall_radius,
            )
            .friction(0.0)
            .restitution(0.0)
            .active_hooks(hooks);
            colliders.insert_with_parent(c, walls, &mut bodies);
        }

        let agent_body = RigidBodyBuilder::kinematic_velocity_based()
            .translation(Vector::new(agent[0], agent[1]))
            .ccd_enabled(false);
        let agent_h = bodies.insert(agent_body);
        let ball = ColliderBuilder::ball(params.agent_radius)
            .friction(0.0)
            .restitution(0.0)
            .active_hooks(hooks);
        colliders.insert_with_parent(ball, agent_h, &mut bodies);

        let mprops = MassProperties::new(
            Vector::new(params.block_cog[0], params.block_cog[1]),
            params.block_mass,
            params.block_moment,
        );
        let block_body = RigidBodyBuilder::dynamic()
            .pose(Pose2::new(Vector::new(block.x, block.y), block.angle))
            .additional_mass_properties(mprops)
            .can_sleep(false)
            .ccd_enabled(false);
        let block_h = bodies.insert(block_body);
        for part in [CROSSBAR, STEM] {
            let pts: Vec<Vector> = part.iter().map(|p| Vector::new(p[0], p[1])).collect();
            let c = ColliderBuilder::convex_hull(&pts)
                .expect("the T boxes are convex")
                .density(0.0)
                .friction(0.0)
                .restitution(0.0)
                .active_hooks(hooks);
            colliders.insert_with_parent(c, block_h, &mut bodies);
        }

        Self {
            pipeline: PhysicsPipeline::new(),
            integration: integration_parameters(params.dt, &params.contact),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            hook: SlopHook {
                slop: params.contact.slop,
            },
            agent: agent_h,
            block: block_h,
            block_angle: block.angle,
            shown: block,
        }
    }

    /// The block's body-origin pose as the reference reports it (angle unwrapped).
    pub fn block_pose(&self) -> Pose {
        self.shown
    }

    /// The block's velocity after the last substep: centre-of-gravity linear (px/s), angular
    /// (rad/s).
    pub fn block_velocity(&self) -> (P2, f64) {
        let b = &self.bodies[self.block];
        let v = b.linvel();
        ([v.x, v.y], b.angvel())
    }

    /// Place the block (body origin and angle), clearing its velocity.
    pub fn set_block_pose(&mut self, pose: Pose) {
        let b = &mut self.bodies[self.block];
        b.set_position(Pose2::new(Vector::new(pose.x, pose.y), pose.angle), true);
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(0.0, true);
        self.block_angle = pose.angle;
        self.shown = pose;
    }

    /// One physics substep: the agent has already moved to `agent_pos` with velocity
    /// `agent_vel` (Chipmunk integrates positions before solving contacts); the block starts
    /// from rest (damping 0) and is pushed out of any overlap.
    ///
    /// Chipmunk moves the block by the velocity solved in substep k at the start of substep
    /// k + 1, while rapier moves it at the end of substep k. The physics is the same sequence
    /// of poses, one substep apart: the pose Chipmunk reports after substep k is rapier's pose
    /// before it, which is what [`World::block_pose`] returns.
    pub fn substep(&mut self, agent_pos: P2, agent_vel: P2) {
        let a = &mut self.bodies[self.agent];
        a.set_translation(Vector::new(agent_pos[0], agent_pos[1]), true);
        a.set_linvel(Vector::new(agent_vel[0], agent_vel[1]), true);
        let b = &mut self.bodies[self.block];
        b.set_linvel(Vector::ZERO, true);
        b.set_angvel(0.0, true);
        let before = b.rotation().angle();
        let t = b.translation();
        self.shown = Pose::new(t.x, t.y, self.block_angle);
        self.pipeline.step(
            Vector::ZERO,
            &self.integration,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &self.hook,
            &(),
        );
        let after = self.bodies[self.block].rotation().angle();
        let mut d = after - before;
        if d > std::f64::consts::PI {
            d -= std::f64::consts::TAU;
        } else if d < -std::f64::consts::PI {
            d += std::f64::consts::TAU;
        }
        self.block_angle += d;
    }
}
