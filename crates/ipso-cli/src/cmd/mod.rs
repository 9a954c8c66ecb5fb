//! Subcommand implementations, one module each.

pub mod bench;
pub mod bench_pusht;
pub mod collect;
pub mod replay;
pub mod train;
