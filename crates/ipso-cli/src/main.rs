//! The `ipso` binary: one subcommand per stage (demo, collect, train, eval, table, replay,
//! dynamics, bench, export, import, serve).

use anyhow::Result;
use clap::{Parser, Subcommand};
use ipso_cli::cmd;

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
    /// Show IPSO: Policy, PHR and IPSO from one maze start whose route a new obstacle blocks
    /// (demo.png), or Policy and IPSO on PushT (`demo pusht`, demo_pusht.gif).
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
    /// A local web page: place obstacles in the maze, watch Policy, PHR, Guided and IPSO run.
    Serve(cmd::serve::ServeArgs),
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
        Command::Serve(a) => cmd::serve::run(a),
    }
}

#[cfg(test)]
mod readme_commands {
    use super::Cli;
    use clap::Parser;

    /// Every `ipso …` (or `cargo run … -p ipso-cli -- …`) command line in the README's and
    /// docs' code blocks, continuation lines joined and comments cut.
    fn commands(text: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut in_code = false;
        let mut pending = String::new();
        for line in text.lines() {
            if line.trim_start().starts_with("```") {
                in_code = !in_code;
                continue;
            }
            if !in_code {
                continue;
            }
            let line = line.split(" #").next().unwrap_or("").trim_end();
            if let Some(head) = line.strip_suffix('\\') {
                pending.push_str(head);
                pending.push(' ');
                continue;
            }
            let full = format!("{pending}{line}");
            pending.clear();
            let full = full.trim();
            let rest = full
                .strip_prefix("ipso ")
                .or_else(|| full.split_once("-p ipso-cli -- ").map(|(_, r)| r))
                .or_else(|| (full == "cargo run --release -p ipso-cli").then_some(""));
            if let Some(rest) = rest {
                out.push(rest.to_string());
            }
        }
        out
    }

    #[test]
    fn every_command_in_the_readme_and_docs_parses() {
        let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
        let mut files = vec![
            format!("{root}/README.md"),
            format!("{root}/models/README.md"),
        ];
        for e in std::fs::read_dir(format!("{root}/docs")).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "md") {
                files.push(p.to_string_lossy().into_owned());
            }
        }
        let mut n = 0;
        for f in &files {
            let text = std::fs::read_to_string(f).unwrap();
            for c in commands(&text) {
                let args = std::iter::once("ipso").chain(c.split_whitespace());
                if let Err(e) = Cli::try_parse_from(args) {
                    panic!("{f}: `ipso {c}` does not parse:\n{e}");
                }
                n += 1;
            }
        }
        assert!(n >= 10, "only {n} commands found");
    }
}
