//! Subcommand implementations, one module each.

pub mod bench;
pub mod bench_pusht;
pub mod replay;
pub mod train;
