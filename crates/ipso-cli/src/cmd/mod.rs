//! Subcommand implementations, one module each.

pub mod bench;
pub mod train;
