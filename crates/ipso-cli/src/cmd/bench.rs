//! `ipso bench …`: timing benchmarks, printed and written as JSON.

use anyhow::Result;
use clap::Subcommand;

/// Which benchmark to run.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// PushT env steps per second, state and image observations.
    Pusht(super::bench_pusht::BenchPushtArgs),
}

/// Run a benchmark.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Pusht(a) => super::bench_pusht::run(a),
    }
}
