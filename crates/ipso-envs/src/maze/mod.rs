//! The 2-D maze task: layouts, point-agent dynamics s' = s + a, walls, run-time obstacles.
//!
//! - [`layout`]: the grid, the named layouts (`large`, `medium`, `umaze`) and text parsing;
//! - [`collision`]: exact segment-versus-cell-square contact (steps, not only end points);
//! - [`obstacle`]: run-time obstacle cells, their signed distance and its gradient;
//! - [`path`]: BFS shortest routes and alternative near-shortest routes;
//! - [`env`](mod@env): [`MazeEnv`], the [`crate::Env`] of the task;
//! - [`render`]: [`MazeFigure`], PNG pictures in the style of the paper's Figure 1.

pub mod collision;
pub mod env;
pub mod layout;
pub mod obstacle;
pub mod path;
mod raster;
pub mod render;

#[cfg(test)]
mod tests;

pub use env::{
    MazeEnv, MazeError, MazeObs, MazeParams, SLOWEST_EXPERT_SPEED, clip_displacement,
    positions_from_displacements,
};
pub use layout::{Cell, LayoutError, MazeLayout, Point};
pub use obstacle::ObstacleSet;
pub use render::{LineStyle, MazeFigure, PALETTE, RenderError, Rgb, save_image_png, side_by_side};
