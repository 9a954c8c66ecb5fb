//! Subcommand implementations, one module each.

pub mod bench;
pub mod bench_policy;
pub mod datasets;
pub mod demo;
pub mod eval_maze;
pub mod train;
