//! The demonstration generator's settings, their defaults and their range checks.

use super::DemoError;

/// Settings of the demonstration generator (all distances in cells, speeds in cells/step).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct MazeDemoParams {
    /// Cruise speed range, drawn per demonstration. Default [0.10, 0.18]: the reference data
    /// moves at most about 0.2 cells per step.
    pub speed: (f64, f64),
    /// Hard cap on any step's displacement. Default 0.2 (the environment's `max_step`).
    pub max_speed: f64,
    /// Acceleration range (speed change per step), drawn per demonstration. Default
    /// [0.015, 0.03]: about 5–10 steps from rest to cruise.
    pub accel: (f64, f64),
    /// Relative amplitude of a slow sinusoidal speed variation. Default 0.1.
    pub wobble: f64,
    /// Largest offset of an intermediate waypoint from its cell centre, per axis. Default 0.12.
    pub lateral: f64,
    /// Largest offset of the start from its cell centre, per axis. Default 0.2.
    pub start_jitter: f64,
    /// Largest offset of the goal point from its cell centre, per axis. Default 0 (goals at
    /// cell centres). A policy trained on jittered goals is asked for any point of a free cell
    /// more faithfully (IPSO's redirected samples ask it for arbitrary points).
    pub goal_jitter: f64,
    /// Clearance from the walls required near the start (within one cell of it), where
    /// `start_jitter` may then reach up to 0.5 − this; beyond that the path keeps
    /// `wall_margin` as everywhere. 0 (default): off, the start keeps `wall_margin` too. Lower
    /// values teach the policy to leave a wall it has come close to.
    pub start_clearance: f64,
    /// Smallest allowed distance from any wall along every step. Default 0.25: corners are
    /// rounded well inside the corridor, so a policy that imitates them has room to err.
    pub wall_margin: f64,
    /// Extra grid moves allowed for an alternative route. Default 4.
    pub route_slack: usize,
    /// Most alternative routes considered per start/goal pair. Default 32.
    pub max_routes: usize,
    /// Chaikin smoothing passes. Default 4.
    pub smoothing: usize,
    /// Range of the number of near-zero steps appended at the goal. Default [8, 16].
    pub hold_steps: (usize, usize),
    /// Largest per-axis noise of a hold step. Default 0.002.
    pub hold_noise: f64,
    /// Draws per demonstration before giving up (later draws use no jitter). Default 50.
    pub max_attempts: usize,
}

impl Default for MazeDemoParams {
    fn default() -> Self {
        Self {
            speed: (0.10, 0.18),
            max_speed: 0.2,
            accel: (0.015, 0.03),
            wobble: 0.1,
            lateral: 0.12,
            start_jitter: 0.2,
            goal_jitter: 0.0,
            start_clearance: 0.0,
            wall_margin: 0.25,
            route_slack: 4,
            max_routes: 32,
            smoothing: 4,
            hold_steps: (8, 16),
            hold_noise: 0.002,
            max_attempts: 50,
        }
    }
}

impl MazeDemoParams {
    /// The wall clearance required within one cell of the start.
    pub fn near_start_margin(&self) -> f64 {
        if self.start_clearance > 0.0 {
            self.start_clearance
        } else {
            self.wall_margin
        }
    }

    /// Check ranges; every field a user may set in a config is covered.
    pub fn validate(&self) -> Result<(), DemoError> {
        let bad = |name: &'static str, reason: &'static str| Err(DemoError::Param { name, reason });
        let fin = |v: f64| v.is_finite();
        if !(fin(self.speed.0)
            && fin(self.speed.1)
            && 0.0 < self.speed.0
            && self.speed.0 <= self.speed.1)
        {
            return bad("speed", "need 0 < low <= high");
        }
        if !(fin(self.max_speed) && self.max_speed >= self.speed.1) {
            return bad("max_speed", "must be >= the top of the speed range");
        }
        if !(fin(self.accel.0)
            && fin(self.accel.1)
            && 0.0 < self.accel.0
            && self.accel.0 <= self.accel.1)
        {
            return bad("accel", "need 0 < low <= high");
        }
        if !(fin(self.wobble) && (0.0..1.0).contains(&self.wobble)) {
            return bad("wobble", "must be in [0, 1)");
        }
        if !(fin(self.wall_margin) && (0.0..0.45).contains(&self.wall_margin)) {
            return bad("wall_margin", "must be in [0, 0.45)");
        }
        let room = 0.5 - self.wall_margin;
        if !(fin(self.lateral) && (0.0..room).contains(&self.lateral)) {
            return bad("lateral", "must be in [0, 0.5 - wall_margin)");
        }
        if !(fin(self.start_clearance) && (0.0..=self.wall_margin).contains(&self.start_clearance))
        {
            return bad("start_clearance", "must be in [0, wall_margin] (0: off)");
        }
        let start_room = 0.5 - self.near_start_margin();
        if !(fin(self.start_jitter) && (0.0..start_room).contains(&self.start_jitter)) {
            return bad(
                "start_jitter",
                "must be in [0, 0.5 - start_clearance) (0.5 - wall_margin when start_clearance is 0)",
            );
        }
        if !(fin(self.goal_jitter) && (0.0..room).contains(&self.goal_jitter)) {
            return bad("goal_jitter", "must be in [0, 0.5 - wall_margin)");
        }
        if self.max_routes == 0 || self.max_attempts == 0 {
            return bad("max_routes/max_attempts", "must be >= 1");
        }
        if self.hold_steps.0 > self.hold_steps.1 {
            return bad("hold_steps", "need low <= high");
        }
        if !(fin(self.hold_noise) && (0.0..0.05).contains(&self.hold_noise)) {
            return bad("hold_noise", "must be in [0, 0.05)");
        }
        Ok(())
    }
}
