//! Datasets: Zarr stores of recorded demonstrations, the maze demonstration generator,
//! episode buffers, the windowed sampler with edge padding, and the min-max normaliser.

pub use ipso_envs::atomic;
pub mod episodes;
pub mod maze_demos;
pub mod normalizer;
pub mod pusht;
pub mod windows;
pub mod zarr;
mod zarr_check;
mod zarr_write;
