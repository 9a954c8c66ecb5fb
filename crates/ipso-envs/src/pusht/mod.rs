//! PushT: a port of the pymunk reference environment onto rapier2d (see `spec/pusht.md`).
//!
//! [`PushT`] is the environment; [`PushTParams`] holds every number, defaulting to the
//! reference's. Physics lives in [`world`], resets in [`reset`], coverage in [`coverage`],
//! keypoints in [`keypoints`], pictures in [`render`], run-time obstacles in [`obstacle`], the
//! scene's symmetries in [`mirror`] and [`rigid`] (both [`shape::SceneMap`]s).

pub mod coverage;
pub mod env;
pub mod keypoints;
pub mod mirror;
pub mod obstacle;
pub mod params;
pub mod render;
pub mod replay;
pub mod reset;
pub mod rigid;
pub mod shape;
pub mod world;

pub use env::{PushT, PushTError, PushTObs};
pub use obstacle::{Contact, Obstacle, ObstacleError, ObstacleSampler};
pub use params::{ContactParams, PushTParams};
pub use reset::ResetDraws;
pub use shape::Pose;
