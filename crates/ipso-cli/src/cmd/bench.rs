//! `ipso bench …`: timing benchmarks, printed and written as JSON.

use anyhow::Result;
use clap::Subcommand;

/// Which benchmark to run.
#[derive(Subcommand)]
pub enum BenchCommand {
    /// U-Net forward, DDIM sampling and a training step.
    Policy(super::bench_policy::BenchPolicyArgs),
    /// IPSO replans on recorded planning states, by phase (and in PyTorch).
    Ipso(super::bench_ipso::BenchIpsoArgs),
    /// PushT env steps per second, state and image observations.
    Pusht(super::bench_pusht::BenchPushtArgs),
}

/// Run a benchmark.
pub fn run(cmd: BenchCommand) -> Result<()> {
    match cmd {
        BenchCommand::Policy(a) => super::bench_policy::run(a),
        BenchCommand::Ipso(a) => super::bench_ipso::run(a),
        BenchCommand::Pusht(a) => super::bench_pusht::run(a),
    }
}
