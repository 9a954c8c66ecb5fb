//! `ipso bench …`: timing benchmarks, printed and written as JSON.

use anyhow::Result;
use clap::Subcommand;

/// Which benchmark to run.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// U-Net forward, DDIM sampling and a training step.
    Policy(super::bench_policy::BenchPolicyArgs),
}

/// Run a benchmark.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Policy(a) => super::bench_policy::run(a),
    }
}
