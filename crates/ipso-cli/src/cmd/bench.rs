//! `ipso bench …`: timing benchmarks, printed and written as JSON.

use anyhow::Result;
use clap::Subcommand;

/// Which benchmark to run.
#[derive(Subcommand)]
pub enum BenchCommand {}

/// Run a benchmark.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {}
}
