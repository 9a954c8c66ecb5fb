//! The `ipso` binary: one subcommand per stage (demo, collect, train, eval, table, replay,
//! dynamics, bench).

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cmd;

/// Implicit Policy-Steered Optimization: train diffusion policies and steer them at run time.
#[derive(Parser)]
#[command(name = "ipso", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The subcommands. Each lives in its own module under `cmd/`.
#[derive(Subcommand)]
enum Command {
    /// Generate demonstration datasets (maze expert) into Zarr stores.
    #[command(subcommand)]
    Collect(cmd::collect::CollectCommand),
    /// Run one maze episode with the shipped policy and write its picture (demo.png).
    Demo(cmd::demo::DemoArgs),
    /// Evaluate a method on seeded trials.
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Table 1 rows: every method on the same trials.
    #[command(subcommand)]
    Table(TableCommand),
    /// Train a diffusion policy from a TOML config.
    Train(cmd::train::TrainArgs),
    /// Replay recorded demonstrations in the simulator and report the drift.
    #[command(subcommand)]
    Replay(cmd::replay::ReplayCommand),
    /// PushT keypoint dynamics models: train, evaluate.
    #[command(subcommand)]
    Dynamics(cmd::dynamics::DynamicsCommand),
    /// Benchmarks (policy, pusht).
    #[command(subcommand)]
    Bench(cmd::bench::BenchCommand),
    /// Write a policy in another layout (LeRobot 0.4).
    #[command(subcommand)]
    Export(cmd::lerobot::ExportCommand),
    /// Read a policy from another layout (LeRobot) into a native policy directory.
    #[command(subcommand)]
    Import(cmd::lerobot::ImportCommand),
}

/// Tasks of `ipso eval`.
#[derive(Subcommand)]
enum EvalCommand {
    /// The 2-D maze.
    Maze(cmd::eval_maze::EvalMazeArgs),
    /// PushT with keypoint observations.
    Pusht(cmd::eval_pusht::EvalPushTArgs),
}

/// Tasks of `ipso table`.
#[derive(Subcommand)]
enum TableCommand {
    /// The maze row.
    Maze(cmd::table::TableMazeArgs),
    /// The PushT row, with the model-error and oracle rows.
    Pusht(cmd::table_pusht::TablePushTArgs),
}

fn main() {
    let cli = Cli::parse();
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Collect(c) => cmd::collect::run(c),
        Command::Demo(a) => cmd::demo::run(a),
        Command::Eval(EvalCommand::Maze(a)) => cmd::eval_maze::run(a),
        Command::Eval(EvalCommand::Pusht(a)) => cmd::eval_pusht::run(a),
        Command::Table(TableCommand::Maze(a)) => cmd::table::run(a),
        Command::Table(TableCommand::Pusht(a)) => cmd::table_pusht::run(a),
        Command::Train(a) => cmd::train::run(a),
        Command::Replay(r) => cmd::replay::run(r),
        Command::Bench(b) => cmd::bench::run(b),
        Command::Dynamics(d) => cmd::dynamics::run(d),
        Command::Export(c) => cmd::lerobot::run_export(c),
        Command::Import(c) => cmd::lerobot::run_import(c),
    }
}
